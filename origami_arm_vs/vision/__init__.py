"""What the camera tells: frame capture, ArUco markers, perspective from the markers, the shape estimate,
the tip offset."""
