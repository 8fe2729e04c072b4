"""Pictures of samples and predictions: figures (``cartbench show``), the HTML viewer
(``cartbench viewer``), plots of training logs and reports (``cartbench plot-run``,
``cartbench plot-report``). Matplotlib is imported only by the modules that draw."""

#: Samples ``cartbench viewer`` writes when no ``--sample`` is given (0 = all).
VIEWER_DEFAULT_MAX_SAMPLES = 60
