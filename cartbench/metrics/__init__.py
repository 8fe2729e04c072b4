"""Metric functions on whole arrays: axis, motion, segmentation, manipulation, penalties.

NumPy, plus one Numba-compiled pass over the points (``point_pass``). Units: angles in radians
in and degrees out where a function says so; lengths in D (the rest bounding-box diagonal).
No torch, no file access, no other cartbench layer.
"""
