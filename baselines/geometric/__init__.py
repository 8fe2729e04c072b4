"""The geometric baseline: no learning, an honest floor (see README.md)."""
