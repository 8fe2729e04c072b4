# ruff: noqa: E501
"""Transfer ratios over the Table 1 columns both test splits have, with and without objects whose URDF disagrees with its annotation."""
import sys

import numpy as np

from cartbench.data import open_split
from cartbench.evaluation.evaluate import evaluate

R = "/work/repro"
def col_means(res, objects, drop=()):
    cmd = res.command_rows
    of = dict(zip(res.sample_rows["sample_id"], objects, strict=True))
    keep = np.array([of[s] not in drop for s in cmd["sample_id"]])
    out = {}
    for key, field in (("axis", "axis_deg"), ("motion", "motion_error")):
        out[key] = {}
        for c in sorted(set(cmd["column"][keep])):
            r = keep & (cmd["column"] == c)
            out[key][c] = float(np.asarray(cmd[field])[r].astype(float).mean())
    smp = res.sample_rows
    keep_s = np.array([o not in drop for o in objects])
    out["map"] = {c: 100 * float(smp["shape_ap"][keep_s & (smp["category"] == c)].mean()) for c in sorted(set(smp["category"][keep_s]))}
    return out

def ids(path):
    with open_split(path) as f:
        return [str(o) for o in f.table("samples")["object_id"]]

bi_ids, re_ids = ids(f"{R}/tables12/data/test_private.h5"), ids(f"{R}/transfer/data/test_private.h5")
for m in sys.argv[1:]:
    b = col_means(evaluate(f"{R}/tables12/predictions/{m}.h5", f"{R}/tables12/data/test_private.h5"), bi_ids)
    for label, drop in (("all objects", ()), ("without 103100 103299 103307 23782", ("103100", "103299", "103307", "23782"))):
        r = col_means(evaluate(f"{R}/transfer/predictions/{m}.h5", f"{R}/transfer/data/test_private.h5"), re_ids, drop)
        cells = []
        for key in ("axis", "motion"):
            shared = [c for c in r[key] if c in b[key] and (key == "axis" or c.startswith("revolute/"))]
            bb, rr = np.mean([b[key][c] for c in shared]), np.mean([r[key][c] for c in shared])
            cells.append(f"{key} {bb:.2f} -> {rr:.2f} (x{rr/bb:.2f}, {len(shared)} columns)")
        shared = [c for c in r["map"] if c in b["map"]]
        bb, rr = np.mean([b["map"][c] for c in shared]), np.mean([r["map"][c] for c in shared])
        cells.append(f"mAP {bb:.1f} -> {rr:.1f} ({rr-bb:+.1f} pt, {len(shared)} categories)")
        print(m, "|", label, "|", "; ".join(cells))
