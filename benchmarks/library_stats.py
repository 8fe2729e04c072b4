"""Shape statistics per category of real objects beside the built-in library's.

Usage::

    .venv/bin/python benchmarks/library_stats.py --real ../shared/partnet-mobility-dev \\
        [--per-category 12] [--seed 0] [--json OUT] [--previous PREVIOUS.json]

Every object is loaded as the generator loads it (object frame, rest box diagonal D = 1). Its
*front* is measured, not assumed: the horizontal direction in which its movable parts' centres
move from closed to open (a door's free edge swings out of the front, a drawer slides out of
it). Per category (median over objects, and the range):

- depth / width / height of the rest box (D), depth along the front, width across it;
- revolute and prismatic parts per object; fixed links (inner trays, shelves, knobs carried);
- per movable part: thickness (its smallest rest-box extent, D), the share of the object's
  front face its box covers (%), a revolute hinge's orientation (share vertical, %), and a
  prismatic part's travel (D);
- triangles per object.

Built-in objects are built into a temporary folder (``--per-category`` of each category).
``--previous`` adds a column from the ``--json`` file of an earlier library version (run this
script with that version's checkout first on ``PYTHONPATH``).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np


def _front(obj, parts) -> np.ndarray | None:
    """Unit horizontal direction in which movable parts' centres move when opened."""
    rest = obj.posed_meshes()
    moves = []
    for p in parts:
        if p.joint is None:
            continue
        links = [name for name in p.links if name in rest]
        if not links:
            continue
        opened = obj.posed_meshes(obj.configuration_from_states({p.joint.name: 1.0}))
        c0 = np.mean([rest[n].bounds.mean(0) for n in links], axis=0)
        c1 = np.mean([opened[n].bounds.mean(0) for n in links], axis=0)
        d = c1 - c0
        d[2] = 0.0
        if np.linalg.norm(d) > 1e-6:
            moves.append(d / np.linalg.norm(d))
    if not moves:
        return None
    m = np.mean(moves, axis=0)
    # Snap to the nearest of +-x, +-y: objects stand on their base, axis-aligned.
    k = int(np.argmax(np.abs(m[:2])))
    out = np.zeros(3)
    out[k] = math.copysign(1.0, m[k])
    return out


def object_stats(obj) -> dict:
    """The statistics of one normalised object (units in the module docstring)."""
    parts = obj.parts()
    lo, hi = obj.bounds()
    ext = hi - lo
    front = _front(obj, parts)
    k = 0 if front is None else int(np.argmax(np.abs(front[:2])))
    depth, width, height = float(ext[k]), float(ext[1 - k]), float(ext[2])
    rest = obj.posed_meshes()
    movable = []
    for p in parts:
        if p.joint is None:
            continue
        meshes = [rest[n] for n in p.links if n in rest]
        if not meshes:
            continue
        b = np.array([m.bounds for m in meshes])
        pe = b[:, 1].max(0) - b[:, 0].min(0)
        row = {"type": p.joint.type, "thickness_D": float(pe.min()),
               "front_share_pct": 100.0 * float(pe[1 - k] * pe[2] / max(width * height, 1e-12))}
        if p.joint.type == "revolute":
            u, _ = obj.joint_axis_world(p.joint.name)
            row["vertical"] = bool(abs(u[2]) > 0.9)
        else:
            row["travel_D"] = float(p.joint.q_open - p.joint.q_closed)
        movable.append(row)
    return {
        "category": obj.category,
        "object_id": obj.object_id,
        "front": None if front is None else front.tolist(),
        "depth_D": depth, "width_D": width, "height_D": height,
        "revolute": sum(r["type"] == "revolute" for r in movable),
        "prismatic": sum(r["type"] == "prismatic" for r in movable),
        "fixed_links": sum(j.type == "fixed" for j in obj.joints),
        "parts": movable,
        "triangles": int(sum(len(m.faces) for m in rest.values())),
    }


def _summary(values: list[float]) -> dict | None:
    if not values:
        return None
    v = np.asarray(values, np.float64)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def category_stats(objects: list[dict]) -> dict[str, dict]:
    by_cat: dict[str, list[dict]] = defaultdict(list)
    for o in objects:
        by_cat[o["category"]].append(o)
    out = {}
    for cat, objs in sorted(by_cat.items()):
        parts = [p for o in objs for p in o["parts"]]
        rev = [p for p in parts if p["type"] == "revolute"]
        out[cat] = {
            "objects": len(objs),
            **{k: _summary([o[k] for o in objs])
               for k in ("depth_D", "width_D", "height_D", "revolute", "prismatic",
                         "fixed_links", "triangles")},
            "thickness_D": _summary([p["thickness_D"] for p in parts]),
            "front_share_pct": _summary([p["front_share_pct"] for p in parts]),
            "vertical_hinges_pct": (100.0 * sum(p["vertical"] for p in rev) / len(rev)
                                    if rev else None),
            "travel_D": _summary([p["travel_D"] for p in parts if "travel_D" in p]),
        }
    return out


def load_folder(root: Path) -> list[dict]:
    from generators.loaders import load_object

    stats = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        try:
            obj = load_object(folder).normalized()
        except Exception as exc:  # noqa: BLE001  (a report: say which object and go on)
            print(f"skipped {folder}: {exc}")
            continue
        stats.append(object_stats(obj))
    return stats


def built_in(per_category: int, seed: int) -> list[dict]:
    from generators.library import build_library

    with tempfile.TemporaryDirectory() as tmp:
        build_library(Path(tmp), per_category=per_category, seed=seed)
        return load_folder(Path(tmp) / "partnet-mobility")


def _fmt(s: dict | None, digits: int) -> str:
    if s is None:
        return "-"
    return f"{s['median']:.{digits}f} ({s['min']:.{digits}f}-{s['max']:.{digits}f})"


ROWS = (("objects", None, 0), ("depth_D", "depth (D)", 2), ("width_D", "width (D)", 2),
        ("height_D", "height (D)", 2), ("revolute", "revolute parts", 0),
        ("prismatic", "prismatic parts", 0), ("fixed_links", "fixed links", 0),
        ("thickness_D", "part thickness (D)", 3), ("front_share_pct", "part front share (%)", 0),
        ("vertical_hinges_pct", "vertical hinges (%)", 0), ("travel_D", "prismatic travel (D)", 2),
        ("triangles", "triangles", 0))


def markdown(real: dict[str, dict], builtin: dict[str, dict],
             previous: tuple[str, dict[str, dict]] | None = None) -> str:
    """One table per category: real, built-in, and optionally (label, summary) of an earlier
    library."""
    tables = [real, builtin] + ([previous[1]] if previous else [])
    head = "| | real | built-in |" + (f" {previous[0]} |" if previous else "")
    lines = []
    for cat in sorted(set(real) | set(builtin)):
        lines += [f"**{cat}** (median (min-max))", "", head, "|---" * len(tables) + "|---|"]
        for key, label, digits in ROWS:
            cells = []
            for table in tables:
                v = table.get(cat, {}).get(key)
                if key == "objects":
                    cells.append("-" if v is None else str(v))
                elif key == "vertical_hinges_pct":
                    cells.append("-" if v is None else f"{v:.0f}")
                else:
                    cells.append(_fmt(v, digits))
            lines.append(f"| {label or 'objects'} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", type=Path, required=True, help="a folder of PartNet-Mobility objects")
    ap.add_argument("--per-category", type=int, default=12, help="built-in objects per category")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write every object's statistics here")
    ap.add_argument("--previous", type=Path,
                    help="a --json file of an earlier library version, shown as a third column")
    args = ap.parse_args()
    from generators.library import GENERATOR_VERSION

    previous = None
    if args.previous:
        old = json.loads(args.previous.read_text())
        previous = (f"built-in {old.get('generator_version', 'previous')}",
                    old["built_in_summary"])
    real_objs = load_folder(args.real)
    lib_objs = built_in(args.per_category, args.seed)
    real, lib = category_stats(real_objs), category_stats(lib_objs)
    print(markdown(real, lib, previous))
    if args.json:
        args.json.write_text(json.dumps({"generator_version": GENERATOR_VERSION,
                                         "real": real_objs, "built_in": lib_objs,
                                         "real_summary": real, "built_in_summary": lib},
                                        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
