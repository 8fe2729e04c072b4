"""Methods behind the cartbench predictor interface, one sub-package per method."""
