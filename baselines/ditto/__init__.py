"""Ditto* (Jiang et al., CVPR 2022): its articulation branch on observed points (README.md)."""
