"""Digital twin: a predicted articulation as a URDF with one mesh per predicted part.

``export_urdf(pred, data, sample, out_dir)`` writes, for one sample::

    OUT/<robot>.urdf        base link (the static points) and one link per predicted part
    OUT/meshes/base.obj     meshes in the sample frame, D (one URDF unit = 1 D)
    OUT/meshes/part_<id>.obj
    OUT/twin.json           links, joints (axis, origin, motion, limits) and provenance

Each mesh is the convex hull of the part's points (a part whose points lie in a plane, a door
panel, is given :data:`MIN_THICKNESS_D` of thickness across that plane). The predicted part under
a command's point is joined to the base by that command's predicted joint: ``revolute`` with its
origin at the predicted pivot, ``prismatic`` with its origin at the part's centroid, axis the
predicted unit axis. Joint position 0 is the observed configuration; the commanded motion takes
the part to its target state node, and ``twin.json`` records it as the joint position
to drive to. A prediction file holds motions, not states or ranges, so the joint limits are the
interval between 0 and the commanded motion (rad or D). Predicted parts that no command moves
are fixed to the base. Everything is in the sample frame (``cartbench/data/README.md``).

:func:`drive_in_pybullet` loads such a URDF in PyBullet, drives joints to given positions with
position control (no gravity, fixed base) and returns every link frame, which
:func:`moved_points` applies to a part's points.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.viz.scene import Layer, SampleScene, SceneLoader

TWIN_FORMAT = "cartbench-twin/1"
#: Thickness given to a part whose points are (nearly) coplanar, D.
MIN_THICKNESS_D = 0.01
#: Mass (kg) and inertia (kg m^2, diagonal) of every moving link; the twin is kinematic, these
#: only let a simulator step it.
LINK_MASS = 1.0
LINK_INERTIA = 0.01


@dataclass(frozen=True)
class TwinJoint:
    """One joint of the twin: URDF name, type, the part it moves, the command it answers, unit
    axis (3,), origin (3,) D in the base frame, the commanded motion (rad or D) and limits."""

    name: str
    joint_type: str
    part_id: int
    command_index: int
    target_node: int
    axis: np.ndarray
    origin: np.ndarray
    motion: float
    lower: float
    upper: float

    def to_dict(self) -> dict:
        return {"name": self.name, "type": self.joint_type, "part_id": self.part_id,
                "child": link_name(self.part_id), "parent": "base",
                "command_index": self.command_index, "target_node": self.target_node,
                "axis": self.axis.tolist(), "origin_D": self.origin.tolist(),
                "motion": self.motion, "motion_unit": "rad" if self.joint_type == "revolute"
                else "D", "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class TwinExport:
    """What :func:`write_twin` wrote: the URDF, the manifest, the joints, each link's origin in
    the base frame at joint position 0 (D), and the sample and layer it was made from."""

    urdf: Path
    manifest: Path
    joints: list[TwinJoint]
    link_origins: dict[str, np.ndarray]
    scene: SampleScene
    layer: Layer


def link_name(part_id: int) -> str:
    return "base" if part_id == 0 else f"part_{part_id}"


def part_mesh(points: np.ndarray):
    """A closed convex mesh (trimesh.Trimesh) around ``points`` (M, 3) D."""
    import trimesh

    pts = np.asarray(points, np.float64)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        raise CartbenchError("expected at least one finite point for a part mesh, got none")
    centre = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - centre, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(3 - len(sv))])
    # Thicken every direction in which the points are flatter than the minimum thickness.
    extra = [pts]
    for k in range(3):
        spread = float(np.ptp((pts - centre) @ vt[k]))
        if spread < MIN_THICKNESS_D:
            half = (MIN_THICKNESS_D - spread) / 2
            for base in list(extra):
                extra.append(np.concatenate([base + half * vt[k], base - half * vt[k]]))
    cloud = np.unique(np.concatenate(extra), axis=0)
    return trimesh.convex.convex_hull(cloud)


def _limits(motion: float) -> tuple[float, float]:
    return (min(0.0, motion), max(0.0, motion))


def twin_joints(scene: SampleScene, layer: Layer) -> list[TwinJoint]:
    """One joint per predicted part that a command with a usable joint moves (the first
    command naming a part wins)."""
    joints: list[TwinJoint] = []
    seen: set[int] = set()
    for c, (joint, pid) in enumerate(zip(layer.joints, layer.moved_part, strict=True)):
        if joint is None or pid <= 0 or pid in seen:
            continue
        seen.add(pid)
        if joint.joint_type == "revolute":
            origin = np.asarray(joint.pivot, np.float64)
        else:
            origin = scene.points[layer.point_part == pid].mean(axis=0)
        lower, upper = _limits(joint.motion)
        joints.append(TwinJoint(f"joint_{pid}", joint.joint_type, pid, c,
                                int(scene.target_nodes[c]), joint.axis, origin, joint.motion,
                                lower, upper))
    return joints


def _vec(v) -> str:
    return " ".join(f"{float(x) + 0.0:.9g}" for x in v)  # + 0.0: no "-0"


def _link_xml(name: str, mesh: str | None, offset: np.ndarray, mass: float,
              inertia: float) -> str:
    """A URDF link; ``mesh`` None gives a link without geometry (a base with no static points)."""
    body = ""
    if mesh is not None:
        geometry = f'<geometry><mesh filename={quoteattr(mesh)} scale="1 1 1"/></geometry>'
        origin = f'<origin xyz="{_vec(offset)}" rpy="0 0 0"/>'
        body = (f"    <visual>{origin}{geometry}</visual>\n"
                f"    <collision>{origin}{geometry}</collision>\n")
    return (f"  <link name={quoteattr(name)}>\n"
            f"    <inertial><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/><mass value=\"{mass:g}\"/>"
            f"<inertia ixx=\"{inertia:g}\" ixy=\"0\" ixz=\"0\" iyy=\"{inertia:g}\" iyz=\"0\" "
            f"izz=\"{inertia:g}\"/></inertial>\n" + body + "  </link>\n")


def _robot_name(sample_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", sample_id).strip("_") or "twin"


def write_twin(scene: SampleScene, layer: Layer, out_dir: str | os.PathLike, *,
               provenance: dict | None = None) -> TwinExport:
    """Write the twin of ``layer`` (a prediction, or the truth) of ``scene`` into ``out_dir``."""
    out = Path(out_dir)
    mesh_dir = out / "meshes"
    try:
        mesh_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CartbenchError(f"cannot create {mesh_dir}: {exc}") from exc
    joints = twin_joints(scene, layer)
    by_part = {j.part_id: j for j in joints}
    part_ids = sorted(int(p) for p in np.unique(layer.point_part) if p > 0)
    links: list[str] = []
    link_origins: dict[str, np.ndarray] = {"base": np.zeros(3)}
    manifest_links = []
    for pid in [0, *part_ids]:
        sel = layer.point_part == pid
        name = link_name(pid)
        if not sel.any():
            continue
        mesh = part_mesh(scene.points[sel])
        rel = f"meshes/{name}.obj"
        try:
            mesh.export(out / rel, file_type="obj")
        except OSError as exc:
            raise CartbenchError(f"cannot write {out / rel}: {exc}") from exc
        origin = by_part[pid].origin if pid in by_part else np.zeros(3)
        link_origins[name] = origin
        mass = 0.0 if pid == 0 else LINK_MASS
        links.append(_link_xml(name, rel, -origin, mass, 0.0 if pid == 0 else LINK_INERTIA))
        manifest_links.append({"name": name, "part_id": pid, "mesh": rel,
                               "num_points": int(sel.sum()),
                               "joint": by_part[pid].name if pid in by_part else "fixed"})
    if "base" not in {m["name"] for m in manifest_links}:
        links.insert(0, _link_xml("base", None, np.zeros(3), 0.0, 0.0))
    joint_xml = []
    for m in manifest_links:
        if m["part_id"] == 0:
            continue
        pid = m["part_id"]
        if pid in by_part:
            j = by_part[pid]
            joint_xml.append(
                f"  <joint name={quoteattr(j.name)} type={quoteattr(j.joint_type)}>\n"
                f"    <parent link=\"base\"/><child link={quoteattr(m['name'])}/>\n"
                f"    <origin xyz=\"{_vec(j.origin)}\" rpy=\"0 0 0\"/>\n"
                f"    <axis xyz=\"{_vec(j.axis)}\"/>\n"
                f"    <limit lower=\"{j.lower:.9g}\" upper=\"{j.upper:.9g}\" effort=\"100\" "
                f"velocity=\"1\"/>\n"
                f"  </joint>\n")
        else:
            joint_xml.append(
                f"  <joint name=\"fixed_{pid}\" type=\"fixed\">\n"
                f"    <parent link=\"base\"/><child link={quoteattr(m['name'])}/>\n"
                f"    <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n"
                f"  </joint>\n")
    robot = _robot_name(scene.sample_id)
    urdf = out / f"{robot}.urdf"
    text = (f"<?xml version=\"1.0\"?>\n<!-- {TWIN_FORMAT}: sample {scene.sample_id}, "
            f"{layer.label}; lengths in D, sample frame -->\n"
            f"<robot name={quoteattr(robot)}>\n" + "".join(links) + "".join(joint_xml)
            + "</robot>\n")
    manifest = out / "twin.json"
    doc = {
        "format": TWIN_FORMAT, "sample_id": scene.sample_id, "category": scene.category,
        "track": scene.track, "K": scene.K, "method": layer.label, "urdf": urdf.name,
        "frame": "sample frame; lengths in D; joint position 0 = the observed configuration",
        "links": manifest_links, "joints": [j.to_dict() for j in joints],
        **(provenance or {}),
    }
    try:
        urdf.write_text(text, encoding="utf-8")
        manifest.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    except OSError as exc:
        raise CartbenchError(f"cannot write into {out}: {exc}") from exc
    return TwinExport(urdf, manifest, joints, link_origins, scene, layer)


def export_urdf(pred_path: str | os.PathLike, data_path: str | os.PathLike, sample: str | int,
                out_dir: str | os.PathLike) -> TwinExport:
    """The twin of ``pred_path``'s answer for ``sample`` (id or row) of ``data_path``."""
    with SceneLoader(data_path, [pred_path]) as loader:
        scene = loader.scene(sample)
        fingerprint = loader.info.fingerprint
    layer = scene.predictions[0]
    return write_twin(scene, layer, out_dir, provenance={
        "prediction_file": str(pred_path), "data_file": str(data_path),
        "data_fingerprint": fingerprint})


def drive_in_pybullet(urdf: str | os.PathLike, positions: dict[str, float], *,
                      steps: int = 2000) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Load ``urdf`` (fixed base at the origin, no gravity), drive each named joint to its
    position with PyBullet's position control for ``steps`` steps, and return every link's
    frame as ``{link: (position (3,) D, rotation (3, 3))}`` in the base frame."""
    import pybullet as pb

    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, 0, physicsClientId=client)
        body = pb.loadURDF(str(urdf), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                           physicsClientId=client)
        index = {}
        for j in range(pb.getNumJoints(body, physicsClientId=client)):
            info = pb.getJointInfo(body, j, physicsClientId=client)
            index[info[1].decode()] = (j, info[12].decode())
        unknown = sorted(set(positions) - set(index))
        if unknown:
            raise CartbenchError(f"{urdf}: expected joints among {sorted(index)}, got "
                                 f"{unknown}")
        for name, q in positions.items():
            pb.setJointMotorControl2(body, index[name][0], pb.POSITION_CONTROL,
                                     targetPosition=float(q), force=1000.0, maxVelocity=5.0,
                                     physicsClientId=client)
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=client)
        frames = {"base": (np.zeros(3), np.eye(3))}
        for _name, (j, link) in index.items():
            state = pb.getLinkState(body, j, computeForwardKinematics=True,
                                    physicsClientId=client)
            rot = np.asarray(pb.getMatrixFromQuaternion(state[5]), np.float64).reshape(3, 3)
            frames[link] = (np.asarray(state[4], np.float64), rot)
        return frames
    finally:
        pb.disconnect(client)


def check_twin(export: TwinExport, target: np.ndarray | None = None) -> dict[str, float]:
    """Drive ``export``'s joints by their commanded motions in PyBullet and return, per joint,
    the largest distance (D) between the part's points so moved and ``target`` (N, 3) (default:
    the layer's manipulated cloud)."""
    scene, layer = export.scene, export.layer
    target = layer.manipulated if target is None else target
    frames = drive_in_pybullet(export.urdf, {j.name: j.motion for j in export.joints})
    out = {}
    for j in export.joints:
        name = link_name(j.part_id)
        sel = layer.point_part == j.part_id
        got = moved_points(scene.points[sel], export.link_origins[name], frames[name])
        out[j.name] = float(np.linalg.norm(got - target[sel], axis=1).max())
    return out


def moved_points(points: np.ndarray, link_origin: np.ndarray,
                 frame: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``points`` (M, 3) of a link, placed where its driven ``frame`` puts them (D); the link's
    frame sat at ``link_origin`` unrotated at joint position 0."""
    pos, rot = frame
    return (np.asarray(points, np.float64) - link_origin) @ rot.T + pos
