"""The oracle: ground-truth labels copied into a prediction (see README.md)."""
