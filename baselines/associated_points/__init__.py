"""Associated Points (Cart Sec. 5.1): joints voted by points near the joint (README.md)."""
