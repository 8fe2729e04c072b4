"""The generator configuration and its named presets.

A :class:`GeneratorConfig` is everything that decides a generated file's bytes; it is stored as
JSON in every file (``generator_config``) so the file can be rebuilt exactly. The generator id
``cartbench-gen/N`` (:data:`GENERATOR_ID`) is bumped whenever the same configuration would give
different bytes; a configuration of another id is refused by ``generate``.

Every preset is on the ``canonical`` track (yaw 0, the paper's setting) unless ``track`` is
changed (``cartbench generate --track rotated``; :mod:`cartbench.tracks`).

Presets (sample counts are per category and split):

- ``demo``: all nine categories, N = 1024, K = 3, 80 / 10 / 6 (train / val / test): the
  README's demo, about a minute on 2 cores.
- ``default``: all nine, N = 2048, K = 3, 300 / 50 / 50: the built-in benchmark, sized for a
  2-core laptop.
- ``paper``: all nine, N = 8192, K = 3, 10,000 / 1,000 / 1,000: the paper's scale (Sec. 5).
- ``unseen``: train/val on cabinet with revolute commands only, test on every oven and fridge
  instance, N = 2048, K = 3, 300 / 50 / 150: Table 3.
- ``default-k5``, ``paper-k5``: ``default`` and ``paper`` with K = 5 state nodes (Fig. 7).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

from cartbench.categories import CATEGORIES, check_categories
from cartbench.errors import CartbenchError
from cartbench.tracks import DEFAULT_TRACK, check_track
from generators.render.camera import CameraSettings

#: Version history: 1, first; 2, points (and after-points) are stored in a seeded random order,
#: not the renderer's pixel order, and public files withhold the yaw; 3, the ``track`` setting
#: replaces ``yaw_range_deg`` and the presets default to the canonical track (yaw 0); 4, joint
#: states are redrawn while parts pass through each other (generators/collision.py) and each
#: object's front is found from its geometry (generators/front.py); 5, the built-in library
#: (cartbench-library/2) draws other objects: real-object proportions and part layouts, bevelled,
#: tapered and extruded pieces.
GENERATOR_ID = "cartbench-gen/5"
SOURCES = ("builtin", "partnet-mobility", "shape2motion")
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class GeneratorConfig:
    """All generator settings. Lengths in D, angles in degrees."""

    preset: str = "default"
    #: ``canonical`` (yaw 0: clouds in the object frame) or ``rotated`` (full-circle yaw).
    track: str = DEFAULT_TRACK
    source: str = "builtin"
    #: Dataset root for partnet-mobility / shape2motion; the built-in library folder otherwise.
    source_root: str = ""
    categories: tuple[str, ...] = CATEGORIES
    K: int = 3
    num_points: int = 2048
    renderer: str = "pybullet"
    #: Camera settings (generators/render/camera.py). The image is sized to give a few times N
    #: foreground points; a view with fewer than N is re-rendered larger (generators/README.md).
    camera: dict = field(default_factory=lambda: CameraSettings().to_dict())
    samples: dict = field(default_factory=lambda: {"train": 300, "val": 50, "test": 50})
    #: Fractions of each category's object instances in train / val / test.
    split_fractions: dict = field(default_factory=lambda: {"train": 0.7, "val": 0.15, "test": 0.15})
    split_seed: int = 0
    seed: int = 0
    commands_per_sample: int = 1
    min_part_points: int = 64
    #: Which joint types are commanded, per split (the unseen split trains on revolute only).
    command_joint_types: dict = field(
        default_factory=lambda: {s: ["revolute", "prismatic"] for s in SPLITS}
    )
    #: Categories per split; empty means ``categories`` (the unseen split differs).
    split_categories: dict = field(default_factory=dict)
    #: Split categories whose every instance goes to test (unseen categories).
    all_instances_to: dict = field(default_factory=dict)
    #: Source category -> cartbench category, for objects of categories outside the nine
    #: (PartNet-Mobility ``model_cat`` lower-cased, e.g. ``box``, ``dishwasher``; Shape2Motion
    #: folder names). Keys are compared lower-cased.
    category_map: dict = field(default_factory=dict)
    #: The split that gets every instance of a category with fewer than 3 objects (a partial
    #: download): ``test`` by default; such a category has no samples in the other splits.
    few_instances_split: str = "test"
    samples_per_shard: int = 100
    library_per_category: int = 30
    library_seed: int = 0
    generator_id: str = GENERATOR_ID

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Refuse a setting out of range, naming it with what was expected and what came."""
        self._check_objects()
        self._check_clouds()
        self._check_splits()

    def _check_objects(self) -> None:
        """Source, track and categories: which objects are drawn."""
        if self.source not in SOURCES:
            raise CartbenchError(f"expected source in {SOURCES}, got {self.source!r}")
        check_track(self.track, where="generator setting track")
        check_categories(self.categories)
        for split, cats in self.split_categories.items():
            check_categories(cats, where=f"split_categories[{split}]")

    def _check_clouds(self) -> None:
        """State nodes, points per cloud and the renderer: what one sample holds."""
        if self.K < 2:
            raise CartbenchError(f"expected K >= 2 state nodes, got K = {self.K}")
        if self.num_points < 16:
            raise CartbenchError(f"expected at least 16 points per cloud, got {self.num_points}")
        if self.min_part_points < 1 or self.min_part_points > self.num_points // 2:
            raise CartbenchError(
                f"expected 1 <= min_part_points <= num_points/2, got {self.min_part_points}"
            )
        from generators.render.base import RENDERERS

        if self.renderer not in RENDERERS:
            raise CartbenchError(f"unknown renderer {self.renderer!r}; expected one of {RENDERERS}")

    def _check_splits(self) -> None:
        """Sample counts, category mapping, shards and instance fractions of the splits."""
        if set(self.samples) != set(SPLITS) or any(int(v) < 0 for v in self.samples.values()):
            raise CartbenchError(f"expected samples for {SPLITS} >= 0, got {self.samples}")
        for src, dst in self.category_map.items():
            if not isinstance(src, str) or not src.strip():
                raise CartbenchError(f"category_map: expected a source category name, got {src!r}")
            check_categories((dst,), where=f"category_map[{src!r}]")
        if self.few_instances_split not in SPLITS:
            raise CartbenchError(
                f"expected few_instances_split in {SPLITS}, got {self.few_instances_split!r}"
            )
        if self.samples_per_shard < 1:
            raise CartbenchError(f"expected samples_per_shard >= 1, got {self.samples_per_shard}")
        total = sum(self.split_fractions.values())
        if set(self.split_fractions) != set(SPLITS) or abs(total - 1.0) > 1e-6:
            raise CartbenchError(
                f"expected split fractions for {SPLITS} summing to 1, got {self.split_fractions}"
            )

    def categories_of(self, split: str) -> tuple[str, ...]:
        return tuple(self.split_categories.get(split, self.categories))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["categories"] = list(self.categories)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> GeneratorConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise CartbenchError(f"unknown generator settings {sorted(unknown)}")
        d = dict(d)
        if "categories" in d:
            d["categories"] = tuple(d["categories"])
        return cls(**d)

    def replace(self, **changes) -> GeneratorConfig:
        return dataclasses.replace(self, **changes)


def preset(name: str) -> GeneratorConfig:
    """The named preset (see the module docstring)."""
    if name == "default":
        return GeneratorConfig(preset="default")
    if name == "demo":
        return GeneratorConfig(
            preset="demo",
            num_points=1024,
            min_part_points=32,
            samples={"train": 80, "val": 10, "test": 6},
            library_per_category=8,
            samples_per_shard=24,
            camera=CameraSettings(width=160, height=120).to_dict(),
        )
    if name == "paper":
        return GeneratorConfig(
            preset="paper",
            num_points=8192,
            min_part_points=128,
            samples={"train": 10_000, "val": 1_000, "test": 1_000},
            samples_per_shard=250,
            camera=CameraSettings(width=320, height=240).to_dict(),
        )
    if name == "unseen":
        return GeneratorConfig(
            preset="unseen",
            categories=("cabinet", "oven", "fridge"),
            split_categories={"train": ["cabinet"], "val": ["cabinet"], "test": ["oven", "fridge"]},
            command_joint_types={"train": ["revolute"], "val": ["revolute"], "test": ["revolute"]},
            all_instances_to={"test": ["oven", "fridge"]},
            samples={"train": 300, "val": 50, "test": 150},
        )
    if name in ("default-k5", "paper-k5"):
        return preset(name.removesuffix("-k5")).replace(preset=name, K=5)
    raise CartbenchError(f"unknown preset {name!r}; expected one of {PRESETS}")


PRESETS: tuple[str, ...] = ("demo", "default", "paper", "unseen", "default-k5", "paper-k5")
