"""Running the node set: the launcher, the process supervisor and run records."""
