"""Real-object generation on the built-in library's equivalents of a user's PartNet-Mobility copy.

A +x-facing storage unit (its URDF base turned half a turn), a category with one object, a
PartNet-Mobility category outside the nine (``Box``) mapped onto one of them, and an oven with
sliding trays behind its door. Generation must show every object from its front, give samples
for every category, and never pose a tray through the closed door; the last is checked with
the library's exact primitives (``Piece.contains``), independently of generators/collision.py.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cartbench.data import open_split
from generators.articulation import rotation_about_axis
from generators.collision import MARGIN_D, PartCollisionChecker
from generators.config import preset
from generators.front import FRONT_FILE, find_front
from generators.library.build import make_object
from generators.library.parts import drawer
from generators.library.spec import to_articulated
from generators.library.write_pm import write_partnet_mobility
from generators.loaders import load_partnet_mobility
from generators.pipeline import generate, plan_shards, resolve_objects
from generators.render.camera import CameraSettings
from generators.samples import SampleMaker, SampleSettings

BASE_RPY = 'rpy="1.570796326794897 0 -1.570796326794897"'
TURNED_RPY = 'rpy="1.570796326794897 0 1.570796326794897"'


def _write(spec, folder: Path) -> Path:
    folder.mkdir(parents=True)
    write_partnet_mobility(spec, folder, marker_name="mobility.urdf")
    return folder


def _turn_to_plus_x(folder: Path) -> None:
    urdf = folder / "mobility.urdf"
    text = urdf.read_text()
    assert BASE_RPY in text
    urdf.write_text(text.replace(BASE_RPY, TURNED_RPY))


def _relabel(folder: Path, model_cat: str) -> None:
    meta = json.loads((folder / "meta.json").read_text())
    meta["model_cat"] = model_cat
    meta.pop("cartbench_category", None)
    (folder / "meta.json").write_text(json.dumps(meta))


def oven_with_trays(index: int = 0, trays: int = 2):
    """A library oven plus ``trays`` sliding trays in its cavity, right behind the door."""
    spec = make_object("oven", index)
    door = spec.parts[0]
    verts = np.concatenate([p.mesh.vertices for p in door.pieces])
    body = np.concatenate([p.mesh.vertices for p in spec.body])
    x0, x1 = float(verts[:, 0].min()) + 0.04, float(verts[:, 0].max()) - 0.04
    y0, y1 = float(door.origin[1]) + 0.05, float(verts[:, 1].max()) - 0.05
    zf = float(door.origin[2]) - 0.004
    depth = 0.8 * (zf - float(body[:, 2].min()))
    parts = list(spec.parts)
    for k in range(trays):
        ya = y0 + (k + 0.5) * (y1 - y0) / trays
        parts.append(drawer(f"tray_{k}", (x0, x1), (ya - 0.02, ya + 0.02), zf, depth, 0.008,
                            0.6, "none", 0.01, False))
    return replace(spec, parts=tuple(parts), object_id=f"oven_trays_{index}")


def _part_transform(part, q: float) -> np.ndarray:
    """Mesh-frame rigid motion of a library part at joint coordinate ``q``."""
    T = np.eye(4)
    u = np.asarray(part.direction, np.float64)
    if part.kind == "hinge":
        R = rotation_about_axis(u, q)
        o = np.asarray(part.origin, np.float64)
        T[:3, :3], T[:3, 3] = R, o - R @ o
    else:
        T[:3, 3] = q * u
    return T


def trays_through_door(spec, states: dict[str, float], margin: float = 0.003) -> int:
    """Vertices of the trays inside the door's primitives (exact library shapes)."""
    door, trays = spec.parts[0], spec.parts[1:]
    Td = _part_transform(door, states.get("door", 0.0) * door.upper_joint)
    inside = 0
    for k, tray in enumerate(trays, start=1):
        Tt = _part_transform(tray, states.get(f"tray{k}", 0.0) * tray.upper_joint)
        pts = np.concatenate([p.mesh.sample(400, return_index=False) for p in tray.pieces])
        world = pts @ Tt[:3, :3].T + Tt[:3, 3]
        local = (world - Td[:3, 3]) @ Td[:3, :3]  # into the door's rest pose
        for piece in door.pieces:
            inside += int(piece.contains(local, margin).sum())
    return inside


def test_independent_states_put_trays_through_the_door():
    spec = oven_with_trays()
    obj = to_articulated(spec)
    checker = PartCollisionChecker(obj)
    rng = np.random.default_rng(0)
    names = [j.name for j in obj.commandable_joints]
    hits_exact = hits_check = agree = 0
    for _ in range(40):
        s = {n: float(rng.random()) for n in names}
        exact = trays_through_door(spec, {"door": s["joint_0"], "tray1": s["joint_1"],
                                          "tray2": s["joint_2"]}) > 0
        found = bool(checker.interpenetrating(obj.configuration_from_states(s)))
        hits_exact += exact
        hits_check += found
        agree += exact == found
    assert hits_exact >= 10  # the problem is real for independent draws
    assert agree >= 36, (hits_exact, hits_check, agree)
    closed = {n: 0.0 for n in names}
    assert not checker.interpenetrating(obj.configuration_from_states(closed))


def test_drawn_states_never_put_trays_through_the_door():
    """Deeper than twice the checker's contact margin, in the exact primitives (metres)."""
    spec = oven_with_trays()
    obj = to_articulated(spec)
    depth = 2 * MARGIN_D * obj.scale_to_source
    maker = SampleMaker(obj, None, CameraSettings(), SampleSettings(num_points=256))
    rng = np.random.default_rng(1)
    for _ in range(25):
        drawn = maker._draw_states(rng)
        assert drawn is not None
        states, commanded, targets, _, _ = drawn
        after = dict(states)
        for p in commanded:
            after[p.joint.name] = targets[p.part_id] / 2
        for st in (states, after):
            named = {"door": st["joint_0"], "tray1": st["joint_1"], "tray2": st["joint_2"]}
            assert trays_through_door(spec, named, margin=depth) == 0, st
    assert maker.collision_redraws > 0


def test_front_found_from_geometry_and_override(tmp_path):
    folder = _write(make_object("storage", 0), tmp_path / "s0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = load_partnet_mobility(folder)
        _turn_to_plus_x(folder)
        turned = load_partnet_mobility(folder)
    assert plain.metadata["front"]["side"] == "-x"
    assert turned.metadata["front"] == {"side": "+x", "rule": turned.metadata["front"]["rule"],
                                        "turned_deg": 180}
    for a, b in zip(plain.commandable_joints, turned.commandable_joints, strict=True):
        ua = plain.joint_axis_world(a.name)[0]
        ub = turned.joint_axis_world(b.name)[0]
        np.testing.assert_allclose(ua, ub, atol=1e-9)
        assert ub[0] < -0.99  # drawers open towards -x, the camera's side
    assert find_front(turned)[0] == "-x"
    (folder / FRONT_FILE).write_text('{"front": "-x"}')  # the override wins
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        forced = load_partnet_mobility(folder)
    assert forced.metadata["front"]["turned_deg"] == 0
    (folder / FRONT_FILE).write_text('{"front": "up"}')
    with pytest.raises(Exception, match=FRONT_FILE):
        load_partnet_mobility(folder)


@pytest.fixture(scope="module")
def user_copy(tmp_path_factory):
    """3 cabinets, 2 storage units (one facing +x, one a relabelled ``Box``), 1 oven with
    trays: a user's partial PartNet-Mobility copy."""
    root = tmp_path_factory.mktemp("user_copy")
    for i in range(3):
        _write(make_object("cabinet", i), root / f"cab{i}")
    _write(make_object("storage", 0), root / "st_plus_x")
    _turn_to_plus_x(root / "st_plus_x")
    _write(make_object("storage", 1), root / "st_box")
    _write(make_object("storage", 2), root / "st_box2")
    _relabel(root / "st_box", "Box")
    _relabel(root / "st_box2", "Box")
    _write(oven_with_trays(), root / "oven_trays")
    return root


def _config(root: Path, **kw):
    base = preset("demo").replace(
        source="partnet-mobility", source_root=str(root),
        categories=("cabinet", "storage", "oven"), num_points=256, min_part_points=8,
        samples={"train": 1, "val": 1, "test": 2}, samples_per_shard=4,
        camera=CameraSettings(width=96, height=72).to_dict())
    return base.replace(**kw)


def test_category_map_and_few_instances_plan(user_copy, tmp_path):
    plain = _config(user_copy)
    objects, _ = resolve_objects(plain, tmp_path)
    assert sorted(objects) == ["cabinet", "oven", "storage"]
    assert len(objects["storage"]) == 1  # the two Box objects are outside the nine
    mapped = _config(user_copy, category_map={"Box": "storage"})
    objects, _ = resolve_objects(mapped, tmp_path)
    assert len(objects["storage"]) == 3
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tasks = plan_shards(mapped, objects, tmp_path)
    text = " ".join(str(w.message) for w in caught)
    assert "'oven'" in text and "all go to test" in text
    assert {(t.split, t.category) for t in tasks if t.category == "oven"} == {("test", "oven")}
    val = _config(user_copy, category_map={"Box": "storage"}, few_instances_split="val")
    tasks = plan_shards(val, objects, tmp_path)
    assert {t.split for t in tasks if t.category == "oven"} == {"val"}


def test_generate_from_a_user_copy(user_copy, tmp_path):
    config = _config(user_copy, category_map={"box": "storage"})
    report = generate(config, tmp_path / "out", progress=False)
    assert any("'oven'" in w for w in report.warnings)
    assert report.collision_redraws >= 0
    with open_split(report.files["test"]) as f:
        cats = {f.sample(i).category for i in range(len(f))}
        assert cats == {"cabinet", "storage", "oven"}
        for i in range(len(f)):
            s = f.sample(i)
            cam = np.asarray(s.meta["camera_pose"])[:3, 3]
            assert cam[0] < 0, (s.sample_id, cam)  # every view from the front (-x) half
    with open_split(report.files["train"]) as f:
        assert {f.sample(i).category for i in range(len(f))} == {"cabinet", "storage"}
    saved = json.loads((tmp_path / "out" / "report.json").read_text())
    assert saved["warnings"] == report.warnings
    assert saved["collision_redraws"] == report.collision_redraws
    assert math.isfinite(saved["seconds"])
