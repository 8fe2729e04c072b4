"""Backbones shared by the learned baselines: a pure-torch sparse U-Net and PointNet++."""
