"""State Difference (Cart Sec. 5.1): the per-point state difference between two observations."""
