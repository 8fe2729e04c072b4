"""``cartbench export-urdf``: the predicted digital twin, loaded and driven in PyBullet.

The test drives each exported joint by the predicted motion with PyBullet's own position
control and places the part's points by the link frame PyBullet reports: they must land on the
prediction's manipulated cloud (<= 0.01 D), and for the oracle on the true after-state.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from viz_support import reference_predictions

from cartbench.cli.main import main
from cartbench.data import open_split
from cartbench.viz.scene import load_scene

pb = pytest.importorskip("pybullet")
TOLERANCE_D = 0.01


@pytest.fixture(scope="module")
def preds(tiny_split, tmp_path_factory):
    return reference_predictions(tiny_split, tmp_path_factory.mktemp("twin_preds"))


def _drive(urdf, manifest) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Link frames after driving every joint of ``manifest`` to its motion."""
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        body = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=cid)
        joints = {pb.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
                  for j in range(pb.getNumJoints(body, physicsClientId=cid))}
        for j in manifest["joints"]:
            pb.setJointMotorControl2(body, joints[j["name"]], pb.POSITION_CONTROL,
                                     targetPosition=j["motion"], force=500.0,
                                     physicsClientId=cid)
        for _ in range(1500):
            pb.stepSimulation(physicsClientId=cid)
        out = {}
        for j in manifest["joints"]:
            q = pb.getJointState(body, joints[j["name"]], physicsClientId=cid)[0]
            assert q == pytest.approx(j["motion"], abs=1e-3)
            s = pb.getLinkState(body, joints[j["name"]], computeForwardKinematics=True,
                                physicsClientId=cid)
            rot = np.asarray(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
            out[j["child"]] = (np.asarray(s[4]), rot)
        return out
    finally:
        pb.disconnect(cid)


def _export(pred, data, row, out, capsys) -> dict:
    assert main(["export-urdf", str(pred), "--data", str(data), "--sample", str(row),
                 "--out", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    manifest = json.loads((out / "twin.json").read_text())
    for j in manifest["joints"]:
        line = next(x for x in text.splitlines() if f"PyBullet {j['name']}:" in x)
        assert float(line.split("max ")[1].split(" D")[0]) <= TOLERANCE_D
    return manifest


def _check(tiny_split, pred, tmp_path, capsys, against_truth: bool) -> set[str]:
    types, travel = set(), []
    with open_split(tiny_split["test"]) as f:
        rows = len(f)
    for row in range(rows):
        out = tmp_path / f"twin{row}"
        manifest = _export(pred, tiny_split["test_public"], row, out, capsys)
        urdf = out / manifest["urdf"]
        robot = ET.parse(urdf).getroot()
        assert robot.tag == "robot" and robot.find("link[@name='base']") is not None
        scene = load_scene(tiny_split["test"], row, [pred])
        layer = scene.predictions[0]
        frames = _drive(urdf, manifest)
        assert manifest["joints"], f"row {row}: no joint exported"
        for j in manifest["joints"]:
            types.add(j["type"])
            assert j["lower"] <= j["motion"] <= j["upper"]
            sel = layer.point_part == j["part_id"]
            pos, rot = frames[j["child"]]
            moved = (scene.points[sel] - np.asarray(j["origin_D"])) @ rot.T + pos
            target = scene.truth.manipulated if against_truth else layer.manipulated
            err = np.linalg.norm(moved - target[sel], axis=1).max()
            assert err <= TOLERANCE_D, (row, j["name"], err)
            travel.append(float(np.linalg.norm(moved - scene.points[sel], axis=1).max()))
    assert max(travel) > 5 * TOLERANCE_D  # the check is not passed by parts that stay put
    return types


def test_noisy_oracle_twin_follows_its_predicted_manipulated_cloud(tiny_split, preds, tmp_path,
                                                                   capsys):
    types = _check(tiny_split, preds["noisy-oracle"], tmp_path, capsys, against_truth=False)
    assert types == {"revolute", "prismatic"}


def test_oracle_twin_reaches_the_true_after_state(tiny_split, preds, tmp_path, capsys):
    types = _check(tiny_split, preds["oracle"], tmp_path, capsys, against_truth=True)
    assert types == {"revolute", "prismatic"}


def test_part_meshes_enclose_their_points(tiny_split, preds, tmp_path, capsys):
    import trimesh

    out = tmp_path / "twin"
    manifest = _export(preds["oracle"], tiny_split["test"], 0, out, capsys)
    scene = load_scene(tiny_split["test"], 0, [preds["oracle"]])
    assert manifest["links"][0]["name"] == "base" and len(manifest["links"]) >= 2
    for link in manifest["links"]:
        mesh = trimesh.load(out / link["mesh"], force="mesh")
        assert mesh.is_watertight and mesh.volume > 0
        pts = scene.points[scene.predictions[0].point_part == link["part_id"]]
        # Every point lies inside the hull of the written vertices (OBJ keeps 8 digits).
        from scipy.spatial import ConvexHull

        eq = ConvexHull(mesh.vertices).equations
        assert (pts @ eq[:, :3].T + eq[:, 3]).max() <= 1e-6


def test_export_refuses_a_sample_the_prediction_does_not_answer(tiny_split, preds, tmp_path,
                                                                capsys):
    rc = main(["export-urdf", str(preds["oracle"]), "--data", str(tiny_split["train"]),
               "--sample", "0", "--out", str(tmp_path / "t")])
    assert rc == 2
    assert "expected predictions for" in capsys.readouterr().err
