"""What the operator sees: pure drawing of poses, models, measurements and status on a frame."""
