"""``python -m cartbench``: the same entry point as the ``cartbench`` command."""

from cartbench.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main())
