"""ANCSH* (Li et al., CVPR 2020) reimplemented for cartbench (README.md)."""
