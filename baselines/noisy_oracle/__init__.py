"""The noisy oracle: ground truth with controlled errors (see README.md)."""
