"""The built-in object library: determinism, variety, on-disk formats, loader round trips."""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from cartbench.errors import CartbenchError
from generators.library import (
    CATEGORIES,
    S2M_CATEGORY,
    build_library,
    make_object,
    to_articulated,
)
from generators.library import build as build_module
from generators.library.write_s2m import dof_names, write_shape2motion
from generators.loaders.partnet_mobility import load_partnet_mobility, storage_furniture_category
from generators.loaders.shape2motion import load_shape2motion

#: Instances written to disk in the shared fixture (kept small: the tests must stay fast).
N_DISK = 3


def _tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lib")
    build_library(out, per_category=N_DISK, seed=0)
    return out


def _load_pm(folder: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a loader warning means our files disagree with the format
        return load_partnet_mobility(folder)


# ---- determinism and variety ------------------------------------------------------------------
def test_same_seed_same_bytes(library, tmp_path):
    again = tmp_path / "again"
    build_library(again, per_category=N_DISK, seed=0)
    first, second = _tree_digest(library), _tree_digest(again)
    assert len(first) > 100
    assert first == second


def test_other_seed_other_objects():
    a = {make_object(c, 0, seed=0).geometry_hash() for c in CATEGORIES}
    b = {make_object(c, 0, seed=1).geometry_hash() for c in CATEGORIES}
    assert not a & b


def test_instance_independent_of_build_contents(tmp_path):
    build_library(tmp_path, per_category=2, seed=5, categories=["stapler"])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["objects"][1]["geometry_sha256"] == make_object("stapler", 1, 5).geometry_hash()


@pytest.mark.parametrize("category", CATEGORIES)
def test_thirty_distinct_instances(category):
    specs = [make_object(category, i, seed=0) for i in range(30)]
    assert len({s.geometry_hash() for s in specs}) == 30
    assert len({s.object_id for s in specs}) == 30
    for s in specs:
        assert s.parts, s.object_id
        for piece in s.all_pieces():
            assert piece.mesh.is_watertight and piece.mesh.is_volume, (s.object_id, piece.node)
            faces = len(piece.mesh.faces)
            if piece.kind == "box":
                assert faces == 12, (s.object_id, piece.node)
            elif piece.kind == "cylinder":
                assert faces == 48, (s.object_id, piece.node)  # 12-sided, capped
            else:  # bevelled slabs, tapered legs, extruded profiles: convex hulls
                assert piece.kind == "convex" and piece.mesh.is_convex, (s.object_id, piece.node)
                assert 12 <= faces <= 48, (s.object_id, piece.node, faces)


def test_part_counts_cover_table_1_columns():
    kinds = {c: {"revolute": 0, "prismatic": 0} for c in CATEGORIES}
    for c in CATEGORIES:
        for i in range(30):
            for k, n in make_object(c, i, 0).counts().items():
                kinds[c][k] += n
    for c in ("cabinet", "table"):  # revolute and prismatic columns
        assert kinds[c]["revolute"] > 0 and kinds[c]["prismatic"] > 0, c
    assert kinds["storage"]["revolute"] == 0 and kinds["storage"]["prismatic"] >= 60
    for c in ("oven", "laptop", "eyeglasses", "microwave", "fridge", "stapler"):
        assert kinds[c]["prismatic"] == 0 and kinds[c]["revolute"] >= 30, c
    assert kinds["eyeglasses"]["revolute"] == 60  # two temples each
    assert kinds["stapler"]["revolute"] == 60  # arm and base plate each


_RANGE_DEG = {
    "cabinet": (90, 120), "oven": (90, 90), "laptop": (110, 135), "eyeglasses": (90, 90),
    "microwave": (90, 120), "fridge": (90, 120), "stapler": (30, 60), "table": (90, 90),
}


@pytest.mark.parametrize("category", CATEGORIES)
def test_motion_ranges_are_realistic(category):
    for i in range(30):
        for part in make_object(category, i, 0).parts:
            if part.kind == "hinge":
                lo, hi = _RANGE_DEG[category]
                assert lo <= part.upper <= hi, (category, i, part.name, part.upper)
            else:
                z = np.concatenate([p.mesh.vertices[:, 2] for p in part.pieces
                                    if p.label != "handle"])
                depth = z.max() - z.min()
                assert 0.6 * depth - 1e-6 <= part.upper <= 0.9 * depth + 1e-6


def test_hinge_sides_and_handle_styles_vary():
    def seen(category, key):
        out = set()
        for i in range(30):
            value = make_object(category, i, 0).features[key]
            out.update(value if isinstance(value, list) else [value])
        return out

    assert {"left", "right"} <= seen("cabinet", "hinges")
    assert seen("cabinet", "hinges") & {"top", "bottom"}
    assert seen("fridge", "hinges") == seen("microwave", "hinges") == {"left", "right"}
    assert seen("cabinet", "handle") == seen("storage", "handle") == {"bar", "flat_bar", "knob",
                                                                      "none"}
    assert seen("fridge", "layout") == {"single", "stacked", "side_by_side"}
    assert seen("table", "layout") == {"drawers", "door", "both", "pedestal"}
    assert seen("table", "legs") == {"box", "round", "tapered"}
    assert seen("cabinet", "layout") == {"doors", "grid", "flap_doors", "drawers_doors", "flap",
                                          "flaps"}
    assert seen("cabinet", "panel") == {"flat", "raised"}


def test_convex_pieces_know_their_inside():
    """A convex piece's plane test agrees with a Delaunay triangulation of its vertices."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(0)
    pieces = [p for c in ("cabinet", "table", "laptop", "stapler") for i in range(6)
              for p in make_object(c, i, 0).all_pieces() if p.kind == "convex"]
    assert len(pieces) > 10
    for piece in pieces:
        lo, hi = piece.mesh.bounds
        pts = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(400, 3))
        inside = Delaunay(piece.mesh.vertices).find_simplex(pts) >= 0
        assert inside.any() and not inside.all(), piece.node
        np.testing.assert_array_equal(piece.contains(pts, 0.0), inside)
        assert not piece.contains(pts, 1.0).any()  # a margin larger than the piece


def test_stapler_arm_and_base_plate_never_meet():
    """The arm lifts about the post's top, the plate swings down about its bottom: at any two
    angles the arm stays above the plate."""
    for i in range(30):
        spec = make_object("stapler", i, 0)
        arm, plate = spec.parts
        assert (arm.semantic, plate.semantic) == ("lid", "base")
        assert arm.origin[1] > plate.origin[1] and arm.origin[2] == plate.origin[2]
        arm_pts, plate_pts = _surface_points(arm.pieces, 40), _surface_points(plate.pieces, 40)
        for qa in np.linspace(0.0, arm.upper_joint, 4):
            lowest = _move(arm, arm_pts, qa)[:, 1].min()
            for qp in np.linspace(0.0, plate.upper_joint, 4):
                assert _move(plate, plate_pts, qp)[:, 1].max() < lowest, (spec.object_id, qa, qp)


def test_handles_belong_to_their_part():
    for c in CATEGORIES:
        for i in range(10):
            s = make_object(c, i, 0)
            assert all(p.label != "handle" for p in s.body), s.object_id


# ---- the files on disk -------------------------------------------------------------------------
def test_manifest_lists_every_object(library):
    manifest = json.loads((library / "manifest.json").read_text())
    assert manifest["generator_version"] == "cartbench-library/2"
    assert manifest["categories"] == list(CATEGORIES)
    assert len(manifest["objects"]) == N_DISK * len(CATEGORIES)
    for entry in manifest["objects"]:
        assert (library / entry["layouts"]["partnet-mobility"] / "mobility.urdf").is_file()
        has_s2m = entry["category"] in S2M_CATEGORY
        assert ("shape2motion" in entry["layouts"]) == has_s2m
        if has_s2m:
            folder = library / entry["layouts"]["shape2motion"]
            assert (folder / "motion_attributes.json").is_file()
            assert (folder / "part_objs" / "none_motion.obj").is_file()
        spec = make_object(entry["category"], entry["index"], 0)
        assert entry["num_parts"] == spec.counts()
    assert not list(library.rglob(".tmp-*"))


def test_pm_files_follow_the_real_encoding(library):
    flipped = 0
    for c in CATEGORIES:
        for i in range(N_DISK):
            spec = make_object(c, i, 0)
            folder = library / "partnet-mobility" / spec.object_id
            urdf = (folder / "mobility.urdf").read_text()
            assert '<link name="base"/>' in urdf
            assert 'rpy="1.570796326794897 0 -1.570796326794897"' in urdf
            meta = json.loads((folder / "meta.json").read_text())
            assert meta["cartbench_category"] == c
            assert meta["model_cat"] == {"cabinet": "StorageFurniture",
                                         "storage": "StorageFurniture",
                                         "fridge": "Refrigerator"}.get(c, c.capitalize())
            mobility = json.loads((folder / "mobility_v2.json").read_text())
            result = json.loads((folder / "result.json").read_text())
            objs_of = {}

            def walk(node, objs_of=objs_of):
                if "objs" in node:
                    objs_of[node["id"]] = node["objs"]
                for child in node.get("children", []):
                    walk(child)

            walk(result[0])
            semantics = (folder / "semantics.txt").read_text().splitlines()
            assert len(semantics) == len(mobility) == len(spec.parts) + 1
            for entry in mobility:
                link = f"link_{entry['id']}"
                assert semantics[entry["id"]].split()[:2] == [link, entry["joint"]]
                files = sorted(f"textured_objs/{o}.obj" for p in entry["parts"]
                               for o in objs_of[p["id"]])
                block = urdf.split(f'<link name="{link}">')[1].split("</link>")[0]
                visuals = sorted(block.split("<collision>")[0].split('filename="')[k].split('"')[0]
                                 for k in range(1, len(files) + 1))
                assert files == visuals, link
                if entry["parent"] == -1:
                    assert entry["jointData"] == {}
                    continue
                limit = entry["jointData"]["limit"]
                if limit["b"] < limit["a"]:
                    flipped += 1
                part = spec.parts[entry["id"]]
                if part.kind == "hinge":
                    assert abs(limit["b"]) == part.upper  # degrees, as annotated
                    assert f'upper="{math.radians(part.upper)!r}"' in urdf  # radians in the URDF
    assert flipped > 0  # the loader's flip path is exercised


@pytest.mark.parametrize("category", CATEGORIES)
def test_pm_round_trip_matches_memory(library, category):
    for i in range(N_DISK):
        spec = make_object(category, i, 0)
        mem = to_articulated(spec)
        disk = _load_pm(library / "partnet-mobility" / spec.object_id)
        assert disk.category == category
        assert disk.metadata["warnings"] == []
        assert len(disk.parts()) == len(mem.parts()) == len(spec.parts) + 1
        assert [j.name for j in disk.commandable_joints] == [j.name for j in mem.commandable_joints]
        for a, b in zip(mem.commandable_joints, disk.commandable_joints, strict=True):
            assert a.type == b.type
            ua, pa = mem.joint_axis_world(a.name)
            ub, pb = disk.joint_axis_world(b.name)
            np.testing.assert_allclose(ub, ua, atol=1e-9)
            np.testing.assert_allclose(pb, pa, atol=1e-9)
            assert b.q_closed == pytest.approx(a.q_closed, abs=1e-9)
            assert b.q_open == pytest.approx(a.q_open, abs=1e-9)
        np.testing.assert_allclose(disk.bounds(), mem.bounds(), atol=1e-9)
        np.testing.assert_allclose(disk.scale_to_source, mem.scale_to_source, rtol=1e-12)


def test_storage_furniture_rule_agrees_without_the_extra_key(library):
    for c in ("cabinet", "storage"):
        for i in range(N_DISK):
            obj = _load_pm(library / "partnet-mobility" / make_object(c, i, 0).object_id)
            assert storage_furniture_category(obj) == c


@pytest.mark.parametrize("category", sorted(S2M_CATEGORY))
def test_s2m_round_trip_matches_memory(library, tmp_path, category):
    indices = list(range(N_DISK))
    if category == "cabinet":  # instance 26 lists drawers before its door; S2M names sort A < B
        indices.append(26)
    for i in indices:
        spec = make_object(category, i, 0)
        mem = to_articulated(spec)
        folder = library / "shape2motion" / S2M_CATEGORY[category] / f"{i + 1:04d}"
        if i >= N_DISK:
            folder = tmp_path / f"{i + 1:04d}"
            folder.mkdir()
            write_shape2motion(spec, folder)
        s2m = load_shape2motion(folder, category=category)
        assert s2m.metadata["warnings"] == []
        assert len(s2m.parts()) == len(mem.parts())
        names = dof_names(spec)  # part k is joint_k in memory and names[k] in Shape2Motion
        assert sorted(j.name for j in s2m.commandable_joints) == sorted(names)
        for k, name in enumerate(names):
            a, b = mem.joint(f"joint_{k}"), s2m.joint(name)
            assert a.type == b.type
            ua, pa = mem.joint_axis_world(a.name)
            ub, pb = s2m.joint_axis_world(b.name)
            np.testing.assert_allclose(ub, ua, atol=1e-9)  # same line AND same opening sign
            if a.type == "revolute":
                np.testing.assert_allclose(pb, pa, atol=1e-9)
        np.testing.assert_allclose(s2m.bounds(), mem.bounds(), atol=1e-9)


# ---- motion consistent with the geometry -------------------------------------------------------
def _open_config(obj, joint):
    return {joint.name: joint.q_open}


@pytest.mark.parametrize("category", CATEGORIES)
def test_parts_move_by_their_geometry(library, category):
    for i in range(N_DISK):
        spec = make_object(category, i, 0)
        obj = _load_pm(library / "partnet-mobility" / spec.object_id)
        scale = 1.0 / obj.scale_to_source  # metres -> D
        parts = obj.parts()
        static_links = parts[0].links
        closed = obj.posed_meshes()
        for part, pspec in zip(parts[1:], spec.parts, strict=True):
            j = part.joint
            moved = obj.posed_meshes(_open_config(obj, j))
            for link in static_links:
                if link in closed:
                    np.testing.assert_allclose(moved[link].vertices, closed[link].vertices)
            (link,) = part.links
            d = moved[link].vertices - closed[link].vertices
            if j.type == "prismatic":
                u, _ = obj.joint_axis_world(j.name)
                expected = u * pspec.upper * scale
                np.testing.assert_allclose(d, np.broadcast_to(expected, d.shape), atol=1e-9)
                assert u @ np.array([-1.0, 0.0, 0.0]) == pytest.approx(1.0)  # out of the front
                continue
            theta = j.q_open - j.q_closed
            # The moving slab (door, lid, temple): its farthest corner from the hinge line, from
            # the box's own dimensions, travels the chord 2 r sin(theta / 2) (r sqrt(2) at 90).
            panel = [p for p in pspec.pieces if p.label not in ("handle", "glass")][0]
            signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            corners = panel.frame[:3, 3] + signs * panel.half - pspec.origin
            across = corners - np.outer(corners @ pspec.direction, pspec.direction)
            far = float(np.linalg.norm(across, axis=1).max()) * scale
            if panel.label == "door_surface":  # hinged at its back edge: r = hypot(width, t)
                ext = 2.0 * panel.half * scale
                w, t = sorted(ext[k] for k in range(3) if abs(pspec.direction[k]) < 0.5)[::-1]
                assert far == pytest.approx(math.hypot(w, t), rel=1e-9)
            expected = 2.0 * far * math.sin(theta / 2.0)
            u, pivot = obj.joint_axis_world(j.name)
            rest = closed[link].vertices - pivot
            radial = np.linalg.norm(rest - np.outer(rest @ u, u), axis=1)
            slab = radial <= far + 1e-9
            assert np.max(np.linalg.norm(d[slab], axis=1)) == pytest.approx(expected, rel=1e-6)
            if category in ("cabinet", "fridge", "microwave", "table") and theta == math.pi / 2:
                assert expected == pytest.approx(far * math.sqrt(2.0))


def _surface_points(pieces, n=150):
    import trimesh

    pts = [np.vstack([p.mesh.vertices, trimesh.sample.sample_surface(p.mesh, n, seed=0)[0]])
           for p in pieces]
    return np.vstack(pts)


def _move(part, points, q):
    from generators.articulation import rotation_about_axis

    if part.kind == "hinge":
        r = rotation_about_axis(part.direction, q)
        return (points - part.origin) @ r.T + part.origin
    return points + part.direction * q


@pytest.mark.parametrize("category", CATEGORIES)
def test_parts_never_cut_through_the_body(category):
    """Sweep each part over its whole range: no surface point goes 0.5 mm deep into the body."""
    for i in range(4):
        spec = make_object(category, i, 0)
        for part in spec.parts:
            pts = _surface_points(part.pieces)
            for q in np.linspace(0.0, part.upper_joint, 6):
                moved = _move(part, pts, q)
                for piece in spec.body:
                    assert not piece.contains(moved, 5e-4).any(), (
                        spec.object_id, part.name, q, piece.node)


@pytest.mark.parametrize("category", CATEGORIES)
def test_parts_do_not_overlap_each_other(category):
    """At rest, and with every part open at once (two folded temples lie in separate layers)."""
    for i in range(4):
        spec = make_object(category, i, 0)
        for state in (0.0, 1.0):
            clouds = [_move(p, _surface_points(p.pieces, 60),
                            state * min(p.upper_joint, math.pi / 2)) for p in spec.parts]
            for a, pa in enumerate(spec.parts):
                for b, pb in enumerate(spec.parts):
                    if a == b:
                        continue
                    # a's points brought back into b's rest pose, against b's primitives
                    local = _move(pb, clouds[a], -state * min(pb.upper_joint, math.pi / 2))
                    for piece in pb.pieces:
                        assert not piece.contains(local, 5e-4).any(), (
                            spec.object_id, state, pa.name, pb.name)


def test_open_drawer_stays_in_its_opening():
    for c in ("cabinet", "storage", "table"):
        for i in range(6):
            spec = make_object(c, i, 0)
            for part in spec.parts:
                if part.kind != "slider":
                    continue
                v = np.concatenate([p.mesh.vertices for p in part.pieces if p.label != "handle"])
                moved = v + part.direction * part.upper
                front = max(p.frame[2, 3] + p.half[2] for p in part.pieces
                            if p.label == "drawer_front")
                assert moved[:, 2].min() < front  # the tray's back is still inside the body
                centre = moved.mean(axis=0)
                assert v[:, 0].min() < centre[0] < v[:, 0].max()
                assert v[:, 1].min() < centre[1] < v[:, 1].max()


# ---- errors and atomicity ----------------------------------------------------------------------
def test_unknown_category_lists_the_known_ones(tmp_path):
    with pytest.raises(CartbenchError, match="unknown built-in category 'sofa'.*cabinet, oven"):
        build_library(tmp_path, per_category=1, categories=["sofa"])
    with pytest.raises(CartbenchError, match="per_category"):
        build_library(tmp_path, per_category=0)
    with pytest.raises(CartbenchError, match="layout"):
        build_library(tmp_path, per_category=1, layouts=("urdf",))
    assert not (tmp_path / "manifest.json").exists()


def test_interrupted_build_is_not_complete(tmp_path, monkeypatch):
    build_library(tmp_path, per_category=1, categories=["laptop"])
    assert (tmp_path / "manifest.json").is_file()
    calls = []

    def failing(spec, folder, marker_name):
        calls.append(spec.object_id)
        real(spec, folder, marker_name)
        if len(calls) == 2:
            raise RuntimeError("disk full")

    real = build_module.write_partnet_mobility
    monkeypatch.setattr(build_module, "write_partnet_mobility", failing)
    with pytest.raises(RuntimeError):
        build_library(tmp_path, per_category=2, categories=["laptop"],
                      layouts=("partnet-mobility",))
    assert not (tmp_path / "manifest.json").exists()
    assert not (tmp_path / "partnet-mobility" / "cb-laptop-0001").exists()
    # the half-done folder holds no marker, so no loader takes it for an object
    assert [p.parent.name for p in tmp_path.rglob("mobility.urdf")] == ["cb-laptop-0000"]
    assert list(tmp_path.rglob("mobility.urdf.part"))
    build_library(tmp_path, per_category=2, categories=["laptop"])
    assert not list(tmp_path.rglob("*.part")) and not list(tmp_path.rglob(".tmp-*"))
