"""The click-to-set reference tool's core: gestures, the overlay, the IK preview and the web server."""
