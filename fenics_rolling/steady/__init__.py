"""The quasi-stationary rolling state in the frame of the axle, and its stability."""
