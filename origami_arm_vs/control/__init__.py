"""The model-free controller: the adaptive Jacobian, the servo law, growing references and module sequencing."""
