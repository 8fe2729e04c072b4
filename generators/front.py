"""An object's front from its geometry, and the turn about +z that makes it face -x.

For the categories whose front is where their parts open (:data:`FRONT_CATEGORIES`: cabinet,
storage, table, oven, microwave, fridge), every commandable part votes with the horizontal
displacement of its vertices' centroid when the part opens a little (state 0 to
:data:`PROBE_STATE`): a drawer along its slide, a door's free edge away from its hinge, each
weighted by how far it moves. The votes are summed and the sum snapped to the nearest of +x,
-x, +y, -y (objects come axis aligned). The front is that side when the sum's component along
it is at least :data:`MIN_AGREEMENT` of the summed vote lengths; otherwise it is ambiguous and
the loader's front (-x after the ShapeNet turn) is kept, with a warning.

An override file in the object folder, ``cartbench-front.json`` (``{"front": "+x"}``: the side,
in the loader's object frame, that is the front), decides instead of the votes. Other
categories (laptop, eyeglasses, stapler: their parts open upwards or backwards) keep the
loader's front.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cartbench.errors import DataFormatError
from generators.articulation import ArticulatedObject, make_transform, rotation_about_axis

FRONT_FILE = "cartbench-front.json"
FRONT_CATEGORIES: tuple[str, ...] = ("cabinet", "storage", "table", "oven", "microwave", "fridge")
#: Normalised state each part is opened to for its vote.
PROBE_STATE = 0.1
#: Share of the (unit) votes the snapped direction must carry for the front to be clear.
MIN_AGREEMENT = 0.5
SIDES: dict[str, np.ndarray] = {
    "-x": np.array([-1.0, 0.0]),
    "+x": np.array([1.0, 0.0]),
    "-y": np.array([0.0, -1.0]),
    "+y": np.array([0.0, 1.0]),
}


def opening_votes(obj: ArticulatedObject) -> np.ndarray:
    """(M, 2) horizontal displacement (object units) of each commandable part's centroid when it
    opens to :data:`PROBE_STATE`: a vote weighted by how far the part moves, so a door outvotes
    the push buttons beside it."""
    rest = obj.configuration_from_states({})
    parts = [p for p in obj.parts() if p.joint is not None]
    base = obj.posed_meshes(rest)
    votes = []
    for p in parts:
        probe = obj.configuration_from_states({p.joint.name: PROBE_STATE})
        moved = obj.posed_meshes(probe)
        names = [n for n in p.links if n in base]
        if not names:
            votes.append(np.zeros(2))
            continue
        before = np.concatenate([base[n].vertices for n in names]).mean(axis=0)
        after = np.concatenate([moved[n].vertices for n in names]).mean(axis=0)
        votes.append((after - before)[:2])
    return np.array(votes).reshape(-1, 2)


def find_front(obj: ArticulatedObject) -> tuple[str | None, float]:
    """``(side, agreement)``: the snapped side the parts open towards, or None when ambiguous."""
    votes = opening_votes(obj)
    cast = float(np.linalg.norm(votes, axis=1).sum())
    if not cast > 0:
        return None, 0.0
    total = votes.sum(axis=0)
    side = max(SIDES, key=lambda s: float(SIDES[s] @ total))
    agreement = float(SIDES[side] @ total) / cast
    return (side if agreement >= MIN_AGREEMENT else None), agreement


def read_override(folder: Path) -> str | None:
    """The side named by ``folder/cartbench-front.json``, or None when there is no such file."""
    from generators.loaders.common import read_json  # the loaders import this module

    path = folder / FRONT_FILE
    if not path.is_file():
        return None
    value = read_json(path, "front override")
    side = value.get("front") if isinstance(value, dict) else None
    if side not in SIDES:
        raise DataFormatError(
            f"{path}: expected {{\"front\": one of {sorted(SIDES)}}}, got {value!r}"[:300]
        )
    return side


def face_front(obj: ArticulatedObject, folder: Path) -> ArticulatedObject:
    """Turn ``obj`` (before normalisation) about +z so its front faces -x; records
    ``metadata["front"]`` (side found, rule, degrees turned) and warns through
    ``metadata["warnings"]`` when the front is ambiguous."""
    override = read_override(folder)
    if override is not None:
        side, rule = override, f"{FRONT_FILE}"
    elif obj.category not in FRONT_CATEGORIES:
        side, rule = "-x", f"category {obj.category}: the loader's front"
    else:
        found, agreement = find_front(obj)
        if found is None:
            side, rule = "-x", f"ambiguous ({agreement:.2f} of the parts agree): the loader's front"
            obj.metadata.setdefault("warnings", []).append(
                f"the front is ambiguous from the geometry ({agreement:.2f} of the opening "
                f"parts agree); kept the loader's -x; write {FRONT_FILE} to decide"
            )
        else:
            side, rule = found, f"where the parts open ({agreement:.2f} agree)"
    f = SIDES[side]
    turn = math.pi - math.atan2(f[1], f[0])
    turn = math.remainder(turn, 2.0 * math.pi)
    obj.metadata["front"] = {"side": side, "rule": rule, "turned_deg": round(math.degrees(turn))}
    if abs(turn) > 1e-12:
        R = make_transform(rotation_about_axis(np.array([0.0, 0.0, 1.0]), turn))
        obj.root_pose = R @ np.asarray(obj.root_pose, np.float64)
    return obj
