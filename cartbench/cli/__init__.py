"""The ``cartbench`` command line. Sub-command modules import heavy libraries only when run."""
