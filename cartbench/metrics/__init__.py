"""Pure metric functions (numpy only): axis, motion, segmentation, manipulation, penalties.

Units: angles in radians in and degrees out where a function says so; lengths in D (the rest
bounding-box diagonal). No torch, no file access, no other cartbench layer.
"""
