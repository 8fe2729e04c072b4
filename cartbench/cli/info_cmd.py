"""``cartbench info``: describe a split file (or every split file in a folder)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "info"
HELP = "track, counts per category and split, K, N, format version, fingerprint, settings"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", help="a split file (.h5) or a generation folder")
    p.add_argument("--json", action="store_true", help="print JSON")


def describe(path: Path) -> dict:
    import numpy as np

    from cartbench.data import open_split

    with open_split(path) as f:
        d = f.info.to_dict()
        cats = f.table("samples")["category"]
        names, counts = np.unique(cats.astype(str), return_counts=True)
        d["samples_per_category"] = {str(n): int(c) for n, c in zip(names, counts, strict=True)}
        d["num_commands"] = int(len(f.table("commands")["sample_row"]))
        if f.has_labels:
            jt = f.table("commands")["joint_type"]
            d["commands_per_joint_type"] = {
                "revolute": int(np.sum(jt == 0)),
                "prismatic": int(np.sum(jt == 1)),
            }
            d["objects"] = int(len(np.unique(f.table("samples")["object_id"].astype(str))))
    return d


def track_line(d: dict) -> str:
    """The track, and why when the file records none."""
    if d["track_recorded"]:
        return {"canonical": "canonical (yaw 0: clouds in the object frame, the paper's setting)",
                "rotated": "rotated (full-circle yaw about +z)"}[d["track"]]
    return (f"{d['track']} (not recorded: the file predates tracks, when every preset drew a "
            "full-circle yaw)")


def run(args: argparse.Namespace) -> int:
    from cartbench.errors import CartbenchError

    path = Path(args.path)
    if path.is_dir():
        files = sorted(path.glob("*.h5"))
        if not files:
            raise CartbenchError(f"{path}: no .h5 split files in this folder")
    else:
        files = [path]
    infos = [describe(p) for p in files]
    if args.json:
        print(json.dumps(infos if path.is_dir() else infos[0], indent=2, sort_keys=True))
        return 0
    for d in infos:
        cfg = d["generator_config"]
        print(f"{d['path']}")
        print(
            f"  {d['format_version'] and 'cartbench-data/' + str(d['format_version'])}, "
            f"kind {d['kind']}, split {d['split']}, {d['num_samples']} samples, "
            f"{d['num_commands']} commands, K = {d['K']}, N = {d['num_points']} points, "
            f"after-observation: {'yes' if d['has_after'] else 'no'}"
        )
        print(f"  track {track_line(d)}")
        print(f"  fingerprint {d['fingerprint']}")
        print(
            f"  generator {d['generator_id']}: preset {cfg.get('preset')}, source "
            f"{cfg.get('source')}, renderer {cfg.get('renderer')}, seed {cfg.get('seed')}"
        )
        per = ", ".join(f"{k} {v}" for k, v in d["samples_per_category"].items())
        print(f"  samples per category: {per}")
        if "commands_per_joint_type" in d:
            c = d["commands_per_joint_type"]
            print(
                f"  commands: {c['revolute']} revolute, {c['prismatic']} prismatic; "
                f"{d['objects']} object instances"
            )
    return 0
