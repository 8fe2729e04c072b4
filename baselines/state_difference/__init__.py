"""State Difference (Cart Sec. 5.1), and helpers shared by the issue-8 baselines (README.md)."""
