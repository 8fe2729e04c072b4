"""Generator configurations small enough for a test: the ``demo`` preset cut down."""

from __future__ import annotations

from generators.config import GeneratorConfig, preset

#: Small clouds: N = 256 points, at least 16 on every commanded part.
SMALL_CLOUDS = {"num_points": 256, "min_part_points": 16}


def small_config(categories: tuple[str, ...], train: int, val: int, test: int, /,
                 **changes) -> GeneratorConfig:
    """The demo preset on ``categories`` with ``train`` / ``val`` / ``test`` samples per
    category and three library objects per category; ``changes`` over that."""
    return preset("demo").replace(**{
        "categories": tuple(categories),
        "samples": {"train": train, "val": val, "test": test},
        "library_per_category": 3,
        **changes,
    })
