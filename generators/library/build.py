"""Generate the built-in objects and write the library to disk.

Each instance's random generator is ``numpy.random.default_rng(SeedSequence([LIBRARY_TAG,
seed, category_index, index]))`` with ``category_index`` the position in :data:`CATEGORIES`, so
an instance depends only on (seed, category, index), never on which other categories or how many
instances are built, and never on ``hash()``.

Layout on disk (``out_dir``)::

    partnet-mobility/cb-<category>-<NNNN>/   every object (NNNN = index, from 0000)
    shape2motion/<s2m category>/<MMMM>/      cabinet, oven, laptop, eyeglasses, fridge
                                             (MMMM = index + 1)
    manifest.json                            written last: its presence marks a complete build

Each object folder is written under a temporary name and renamed into place, and an existing
manifest is removed before anything else is written, so an interrupted build never looks complete.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from cartbench import categories as cartbench_categories
from cartbench.errors import CartbenchError
from generators.library import write_pm, write_s2m
from generators.library.appliances import make_fridge, make_microwave, make_oven
from generators.library.furniture import make_cabinet, make_storage, make_table
from generators.library.small import make_eyeglasses, make_laptop, make_stapler
from generators.library.spec import GENERATOR_VERSION, ObjectSpec
from generators.library.write_pm import write_partnet_mobility
from generators.library.write_s2m import write_shape2motion

#: The paper's nine categories, in Table 1's order.
CATEGORIES: tuple[str, ...] = cartbench_categories.CATEGORIES
LAYOUTS: tuple[str, ...] = ("partnet-mobility", "shape2motion")
#: PartNet-Mobility's ``model_cat`` for each cartbench category.
PM_CATEGORY: dict[str, str] = {
    "cabinet": "StorageFurniture", "oven": "Oven", "laptop": "Laptop", "eyeglasses": "Eyeglasses",
    "microwave": "Microwave", "fridge": "Refrigerator", "stapler": "Stapler", "table": "Table",
    "storage": "StorageFurniture",
}
#: Shape2Motion's folder name for the categories it has.
S2M_CATEGORY: dict[str, str] = {
    "cabinet": "cabinet", "oven": "oven", "laptop": "laptop", "eyeglasses": "eyeglasses",
    "fridge": "fridge",
}
#: (generator, body link name, body semantic label, body joint word) per category.
_GENERATORS: dict[str, tuple[Callable, str, str, str]] = {
    "cabinet": (make_cabinet, "cabinet_frame", "furniture_body", "heavy"),
    "oven": (make_oven, "oven_body", "oven_body", "heavy"),
    "laptop": (make_laptop, "base_body", "base_body", "free"),
    "eyeglasses": (make_eyeglasses, "glasses_body", "glasses_body", "free"),
    "microwave": (make_microwave, "microwave_body", "microwave_body", "heavy"),
    "fridge": (make_fridge, "refrigerator_body", "refrigerator_body", "heavy"),
    "stapler": (make_stapler, "stapler_body", "stapler_body", "free"),
    "table": (make_table, "table_frame", "furniture_body", "heavy"),
    "storage": (make_storage, "cabinet_frame", "furniture_body", "heavy"),
}
#: Separates this library's random streams from any other SeedSequence use of the same seed.
LIBRARY_TAG = 0xCA27
MANIFEST_FORMAT = "cartbench-library-manifest/1"
PARTIAL_SUFFIX = ".part"


def object_id(category: str, index: int) -> str:
    return f"cb-{category}-{index:04d}"


def _check_category(category: str) -> int:
    if category not in CATEGORIES:
        raise CartbenchError(
            f"unknown built-in category {category!r}; expected one of: {', '.join(CATEGORIES)}"
        )
    return CATEGORIES.index(category)


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise CartbenchError(
            f"build_library: expected {name} an integer >= {minimum}, got {value!r}"
        )
    return int(value)


def make_object(category: str, index: int, seed: int = 0) -> ObjectSpec:
    """The built-in object number ``index`` of ``category`` for ``seed`` (in memory, mesh frame)."""
    cat_index = _check_category(category)
    index = _check_int("index", index, 0)
    seed = _check_int("seed", seed, 0)
    rng = np.random.default_rng(np.random.SeedSequence([LIBRARY_TAG, seed, cat_index, index]))
    make, body_name, body_semantic, body_joint = _GENERATORS[category]
    body, parts, features = make(rng)
    return ObjectSpec(
        object_id=object_id(category, index),
        category=category,
        pm_category=PM_CATEGORY[category],
        index=index,
        seed=seed,
        body_name=body_name,
        body_semantic=body_semantic,
        body_joint=body_joint,
        body=tuple(body),
        parts=tuple(parts),
        features=features,
    )


def _write_atomically(folder: Path, write: Callable, spec: ObjectSpec, marker: str) -> None:
    """Write into a temporary sibling folder with the marker file under a ``.part`` name, rename
    the folder into place, then the marker: loaders (which look for the marker) never see a
    partial object, and a rerun replaces whatever an interrupted one left."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".tmp-{folder.name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    write(spec, tmp, marker_name=marker + PARTIAL_SUFFIX)
    if folder.exists():
        shutil.rmtree(folder)
    os.rename(tmp, folder)
    os.rename(folder / (marker + PARTIAL_SUFFIX), folder / marker)


def build_library(
    out_dir: Path,
    per_category: int = 30,
    seed: int = 0,
    categories: Sequence[str] | None = None,
    layouts: tuple[str, ...] = LAYOUTS,
) -> Path:
    """Write ``per_category`` objects of each category under ``out_dir``; return the manifest path.

    ``categories`` defaults to all of :data:`CATEGORIES` (duplicates are dropped, order kept);
    ``layouts`` is any of ``"partnet-mobility"`` and ``"shape2motion"`` (the latter is written
    only for the categories Shape2Motion has). Same arguments, same bytes.
    """
    per_category = _check_int("per_category", per_category, 1)
    seed = _check_int("seed", seed, 0)
    cats = list(dict.fromkeys(CATEGORIES if categories is None else categories))
    if not cats:
        raise CartbenchError("build_library: expected at least one category, got none")
    for c in cats:
        _check_category(c)
    layouts = tuple(dict.fromkeys(layouts))
    bad = [lay for lay in layouts if lay not in LAYOUTS]
    if bad or not layouts:
        raise CartbenchError(
            f"build_library: unknown layout(s) {bad or layouts!r}; expected some of {LAYOUTS}"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    if manifest_path.exists():
        manifest_path.unlink()

    entries = []
    for category in cats:
        for index in range(per_category):
            spec = make_object(category, index, seed)
            written: dict[str, str] = {}
            if "partnet-mobility" in layouts:
                rel = f"partnet-mobility/{spec.object_id}"
                _write_atomically(out / rel, write_partnet_mobility, spec, write_pm.MARKER)
                written["partnet-mobility"] = rel
            if "shape2motion" in layouts and category in S2M_CATEGORY:
                rel = f"shape2motion/{S2M_CATEGORY[category]}/{index + 1:04d}"
                _write_atomically(out / rel, write_shape2motion, spec, write_s2m.MARKER)
                written["shape2motion"] = rel
            entries.append({
                "id": spec.object_id,
                "category": category,
                "pm_category": spec.pm_category,
                "index": index,
                "seed": seed,
                "generator_version": GENERATOR_VERSION,
                "layouts": written,
                "num_parts": spec.counts(),
                "geometry_sha256": spec.geometry_hash(),
                "features": spec.features,
            })
    manifest = {
        "format": MANIFEST_FORMAT,
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "per_category": per_category,
        "categories": cats,
        "layouts": list(layouts),
        "units": "metres (mesh frame: y up, front +z)",
        "objects": entries,
    }
    tmp = out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="ascii")
    os.replace(tmp, manifest_path)
    return manifest_path
