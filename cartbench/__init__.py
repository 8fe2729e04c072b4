"""cartbench: data, metrics, predictor interface and evaluation for command-driven
articulated-object manipulation (the task of Cart, Chu et al., CVPR 2023)."""

__version__ = "0.1.0"
