"""Revolute motion error split by whether the predicted axis points against the true one.

    python results/reproduce/scripts/flipped_axes.py DATA_PRIVATE.h5 PREDICTIONS.h5

Over the revolute commands answered as revolute: the share whose predicted axis u has
u . g < 0 (the metric then flips the predicted motion's sign), and the mean sign-aligned motion
error (deg) of all, of the others and of those; ``wrong way`` the share of commands whose
sign-aligned motion turns the part the other way from the true one (true motion over 5 deg).
"""

import sys
from collections import defaultdict

import numpy as np

from cartbench.data import open_split
from cartbench.predictions.reader import open_predictions

data, pred = sys.argv[1], sys.argv[2]
rows: dict[str, list[tuple[bool, float, bool]]] = defaultdict(list)
with open_split(data) as f, open_predictions(pred) as p:
    for i in range(len(f)):
        s = f.sample(i, with_after=False)
        sp = p.sample(s.sample_id)
        for cmd, cp in zip(s.commands, sp.commands, strict=True):
            if cmd.joint_type != "revolute" or cp.joint_type != "revolute":
                continue
            sgn = 1.0 if np.dot(cp.axis, cmd.axis) >= 0 else -1.0
            aligned = sgn * cp.motion
            wrong_way = abs(cmd.motion) > np.radians(5) and aligned * cmd.motion < 0
            rows[s.category].append((sgn < 0, abs(np.degrees(cmd.motion - aligned)), wrong_way))
every = [r for v in rows.values() for r in v]
for cat, v in [*sorted(rows.items()), ("all", every)]:
    a = np.array(v, float)
    flipped = a[:, 0] == 1
    tail = f"{a[flipped, 1].mean():6.2f}" if flipped.any() else "     -"
    print(f"{cat:10s} commands {len(a):3d}  flipped {100 * flipped.mean():5.1f} %  "
          f"mean {a[:, 1].mean():6.2f}  others {a[~flipped, 1].mean():6.2f}  flipped {tail} deg  "
          f"wrong way {100 * a[:, 2].mean():5.1f} %")
