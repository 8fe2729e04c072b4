"""A corpus of malformed data and prediction files, built here, run through the CLI.

Every case is either refused (non-zero exit, one message naming the field, no traceback) or
scored with finite numbers and the documented penalties. The data cases run ``cartbench info``,
``validate``, ``evaluate`` and ``leaderboard init``; the prediction cases ``validate`` and
``evaluate``.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from synthetic_files import N, write_synthetic_files
from synthetic_files import edited_copy as _copy
from synthetic_files import replace_dataset as _replace

from cartbench.cli.main import main
from cartbench.data.schema import TABLES, included
from cartbench.errors import CartbenchError
from cartbench.evaluation import evaluate
from cartbench.evaluation.report import render_text
from cartbench.predictions import CommandPrediction, PredictionWriter
from cartbench.predictions.schema import GROUPS, ROOT_ATTRS


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return write_synthetic_files(tmp_path_factory.mktemp("corpus"))


def _cli(capsys, *argv) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    text = out.out + out.err
    assert "Traceback" not in text
    return rc, text


def _external_missing(f, key):
    grp, name = key.rsplit("/", 1)
    del f[key]
    f[grp][name] = h5py.ExternalLink("does-not-exist.h5", "/x")


def _soft(f, key):
    grp, name = key.rsplit("/", 1)
    del f[key]
    f[grp][name] = h5py.SoftLink("/nowhere")


def _extra_dim(f, key):
    v = f[key][()]
    _replace(f, key, np.repeat(np.asarray(v)[..., None], 2, axis=-1)
             if v.dtype.kind != "O" else np.stack([v, v], axis=-1).astype("S8"))


def _set(key, fn):
    def edit(f):
        v = f[key][()]
        fn(v)
        _replace(f, key, v)

    return edit


def _cell(name, key, index, value, field=None):
    """A case: the dataset ``key`` with ``value`` at ``index``, refused naming ``field`` (the
    dataset itself unless given)."""
    return name, _set(key, lambda v: v.__setitem__(index, value)), field or key


def _attr(name, value):
    def edit(f):
        f.attrs[name] = value

    return edit


def _attr_bytes(name, raw: bytes):
    def edit(f):
        f.attrs.create(name, raw, dtype=h5py.string_dtype("utf-8", len(raw)))

    return edit


def _del_attr(name):
    def edit(f):
        del f.attrs[name]

    return edit


def _missing_or_misshaped(key):
    """The dataset ``key`` deleted, an external link to a missing file, a soft link to
    nowhere, or given an extra dimension: each refused naming ``key``."""
    return [
        (f"del-{key}", lambda f: f.__delitem__(key), key),
        (f"extlink-{key}", lambda f: _external_missing(f, key), key),
        (f"softlink-{key}", lambda f: _soft(f, key), key),
        (f"shape-{key}", lambda f: _extra_dim(f, key), key),
    ]


# ---- data files ---------------------------------------------------------------------------
def _data_field_cases():
    cases = []
    for table, fields in TABLES.items():
        for fld in fields:
            if not included(fld, "full", False):
                continue
            key = f"{table}/{fld.name}"
            cases += _missing_or_misshaped(key)
    return cases


DATA_CONTENT_CASES = [
    ("format_version-abc", _attr("format_version", "abc"), "format_version"),
    ("format_version-float", _attr("format_version", 1.5), "format_version"),
    ("num_points-many", _attr("num_points", "many"), "num_points"),
    ("num_points-zero", _attr("num_points", 0), "num_points"),
    ("K-str", _attr("K", "three"), "K"),
    ("K-one", _attr("K", 1), "K"),
    ("num_samples-str", _attr("num_samples", "x"), "num_samples"),
    ("num_samples-wrong", _attr("num_samples", 99), "num_samples"),
    ("has_after-str", _attr("has_after", "no"), "has_after"),
    ("fingerprint-missing", _del_attr("fingerprint"), "fingerprint"),
    ("fingerprint-bad-utf8", _attr_bytes("fingerprint", b"sha256:\xff\xfe"), "fingerprint"),
    ("kind-bad-utf8", _attr_bytes("kind", b"ful\xffl"), "kind"),
    ("kind-other", _attr("kind", "secret"), "kind"),
    ("generator_config-list", _attr("generator_config", "[1, 2]"), "generator_config"),
    ("generator_config-deep", _attr("generator_config", "[" * 100000 + "]" * 100000),
     "generator_config"),
    ("track-other", _attr("track", "sideways"), "track"),
    _cell("cmd-sample_row-neg", "commands/sample_row", 0, -1),
    _cell("cmd-sample_row-huge", "commands/sample_row", 0, 10**6),
    _cell("cmd-point_index-5000", "commands/point_index", 0, 5000),
    _cell("cmd-point_index-neg", "commands/point_index", 0, -1),
    _cell("cmd-point_index-off-part", "commands/point_index", 0, 0),
    _cell("cmd-joint_type-5", "commands/joint_type", 0, 5),
    _cell("part-joint_type-5", "parts/joint_type", 0, 5),
    _cell("point_part-neg", "samples/point_part", (0, 0), -5),
    _cell("point_part-30000", "samples/point_part", (0, 0), 30000),
    _cell("point_part-unknown", "samples/point_part", (0, 0), 7),
    _cell("points-nan", "samples/points", (1, 2, 0), np.nan),
    _cell("points-inf", "samples/points", (1, 2, 0), np.inf),
    _cell("points-far", "samples/points", (1, 2, 0), 1e30),
    _cell("cmd-axis-nan", "commands/axis", 0, np.nan),
    _cell("cmd-axis-zero", "commands/axis", 0, 0.0),
    _cell("cmd-axis-long", "commands/axis", 0, 3.0),
    _cell("part-axis-nan", "parts/axis", 0, np.nan),
    _cell("cmd-pivot-nan-revolute", "commands/pivot", 0, np.nan),
    _cell("cmd-motion-nan", "commands/motion", 0, np.nan),
    _cell("cmd-motion-inf", "commands/motion", 0, np.inf),
    _cell("cmd-part_id-30000", "commands/part_id", 0, 30000),
    _cell("cmd-part_id-zero", "commands/part_id", 0, 0),
    ("part-part_id-dup", _set("parts/part_id", lambda v: v.__setitem__(1, v[0])),
     "parts/part_id"),
    _cell("part-q_open-nan", "parts/q_open", 0, np.nan),
    _cell("cmd-target_node-9", "commands/target_node", 0, 9),
    _cell("cmd-target_state-nan", "commands/target_state", 0, np.nan),
    ("command_start-shift", _set("samples/command_start", lambda v: v.__setitem__(1, v[1] + 1)),
     "samples/command_start"),
    _cell("command_count-neg", "samples/command_count", 0, -1),
    _cell("command_count-zero", "samples/command_count", -1, 0, field="commands/"),
    ("part_start-shift", _set("samples/part_start", lambda v: v.__setitem__(1, v[1] + 5)),
     "samples/part_start"),
    _cell("part-sample_row-neg", "parts/sample_row", 0, -1),
    ("duplicate-ids", _set("samples/sample_id", lambda v: v.__setitem__(1, v[0])),
     "samples/sample_id"),
    _cell("empty-id", "samples/sample_id", 1, ""),
    ("ids-bad-utf8", lambda f: _replace(f, "samples/sample_id",
                                        np.array([b"\xff\xfe"] * f.attrs["num_samples"], "S8")),
     "samples/sample_id"),
    ("samples-group-external", lambda f: (f.__delitem__("parts"),
                                          f.__setitem__("parts", h5py.ExternalLink("x.h5", "/p"))),
     "parts/"),
    ("ids-numbers", lambda f: _replace(f, "samples/sample_id",
                                       np.arange(f.attrs["num_samples"])), "samples/sample_id"),
]


DATA_CASES = _data_field_cases() + DATA_CONTENT_CASES


@pytest.mark.parametrize("name,edit,field", DATA_CASES, ids=[c[0] for c in DATA_CASES])
def test_malformed_data_file_is_refused(base, tmp_path, capsys, name, edit, field):
    bad = _copy(base["data"], tmp_path / "bad.h5", edit)
    rc_v, text_v = _cli(capsys, "validate", base["pred"], "--data", bad)
    rc_e, text_e = _cli(capsys, "evaluate", base["pred"], "--data", bad, "--json",
                        tmp_path / "report.json")
    rc_l, text_l = _cli(capsys, "leaderboard", "init", "--board", tmp_path / "board",
                        "--split", bad)
    for rc, text in ((rc_v, text_v), (rc_e, text_e), (rc_l, text_l)):
        assert rc == 2, text
        assert field in text and str(bad.name) in text, text
    assert not (tmp_path / "report.json").exists()


def test_relabelled_public_file_is_refused(base, tmp_path, capsys):
    bad = _copy(base["public"], tmp_path / "relabelled.h5", _attr("kind", "full"))
    rc, text = _cli(capsys, "info", bad)
    assert rc == 2 and "samples/point_part" in text and "expected it in a full file" in text


# ---- prediction files ---------------------------------------------------------------------
def _pred_field_cases():
    cases = []
    for group, fields in GROUPS.items():
        for fld in fields:
            key = f"{group}/{fld.name}"
            cases += _missing_or_misshaped(key)
            cases.append((f"strings-{key}", (lambda k: lambda f: _replace(
                f, k, np.array(["x"] * len(f[k]), dtype=h5py.string_dtype())))(key), key)
                if fld.kinds != "S" else
                (f"numbers-{key}", (lambda k: lambda f: _replace(
                    f, k, np.arange(len(f[k]))))(key), key))
            if group != "manipulated":  # empty in the base file: nothing to repeat
                cases.append((f"rows-{key}", (lambda k: lambda f: _replace(
                    f, k, np.concatenate([f[k][()], f[k][()][:1]])))(key), f"{group}/"))
    return cases


def _pred_attr_cases():
    cases = []
    for name, typ in ROOT_ATTRS.items():
        cases.append((f"del-attr-{name}", _del_attr(name), name))
        wrong = 7 if typ is str else "seven"
        cases.append((f"type-attr-{name}", _attr(name, wrong), name))
        if typ is str:
            cases.append((f"utf8-attr-{name}", _attr_bytes(name, b'{"a": "\xff\xfe"}'), name))
    cases += [
        ("format_version-abc", _attr("format_version", "abc"), "format_version"),
        ("format_version-2", _attr("format_version", 2), "format_version"),
        ("num_points-many", _attr("num_points", "many"), "num_points"),
        ("num_points-wrong", _attr("num_points", N + 1), "num_points"),
        ("num_samples-wrong", _attr("num_samples", 3), "num_samples"),
        ("complete-false", _attr("complete", False), "complete"),
        ("settings-not-json", _attr("settings", "{nope"), "settings"),
        ("settings-list", _attr("settings", "[1]"), "settings"),
        ("settings-deep", _attr("settings", "[" * 100000 + "]" * 100000), "settings"),
        ("settings-huge", _attr("settings", json.dumps({"x": "a" * (1 << 21)})), "settings"),
        ("method-empty", _attr("method", "  "), "method"),
        ("fingerprint-other", _attr("data_fingerprint", "sha256:00"), "data_fingerprint"),
        ("track-other", _attr("data_track", "canonical"), "data_track"),
        ("format-other", _attr("format", "cartbench-data"), "format"),
    ]
    return cases


PRED_CONTENT_CASES = [
    _cell("cmd-sample_row-neg", "commands/sample_row", 0, -1),
    _cell("cmd-sample_row-huge", "commands/sample_row", 0, 10**6),
    _cell("cmd-index-huge", "commands/command_index", 0, 99),
    _cell("cmd-joint_type-5", "commands/joint_type", 0, 5),
    _cell("point_part-neg", "samples/point_part", (0, 0), -5),
    _cell("part-id-zero", "parts/part_id", 0, 0),
    _cell("part-conf-nan", "parts/confidence", 0, np.nan),
    _cell("part-sample_row-neg", "parts/sample_row", 0, -3),
    ("duplicate-ids", _set("samples/sample_id", lambda v: v.__setitem__(1, v[0])),
     "samples/sample_id"),
    _cell("unknown-id", "samples/sample_id", 1, "nope/0/1"),
    _cell("long-id", "samples/sample_id", 1, "x" * 600),
    ("ids-bad-utf8", lambda f: _replace(f, "samples/sample_id",
                                        np.array([b"\xff"] * len(f["samples/sample_id"]), "S4")),
     "samples/sample_id"),
    ("group-external", lambda f: (f.__delitem__("parts"),
                                  f.__setitem__("parts", h5py.ExternalLink("x.h5", "/p"))),
     "parts/"),
    ("group-missing", lambda f: f.__delitem__("commands"), "commands/"),
]

PRED_REFUSED = _pred_field_cases() + _pred_attr_cases() + PRED_CONTENT_CASES


@pytest.mark.parametrize("name,edit,field", PRED_REFUSED, ids=[c[0] for c in PRED_REFUSED])
def test_malformed_prediction_file_is_refused(base, tmp_path, capsys, name, edit, field):
    bad = _copy(base["pred"], tmp_path / "bad.h5", edit)
    rc_v, text_v = _cli(capsys, "validate", bad, "--data", base["public"])
    assert rc_v == 1 and "INVALID" in text_v and field in text_v, text_v
    rc_e, text_e = _cli(capsys, "evaluate", bad, "--data", base["data"], "--json",
                        tmp_path / "report.json")
    assert rc_e == 2 and field in text_e and bad.name in text_e, text_e
    assert not (tmp_path / "report.json").exists()


def test_corpus_size():
    assert len(DATA_CASES) + len(PRED_REFUSED) + len(PRED_SCORED) >= 150


# ---- accepted and scored: finite numbers, documented penalties --------------------------
def _set_rows(key, value, where=None):
    def edit(f):
        v = f[key][()].astype(np.float64)
        sel = np.ones(len(v), bool) if where is None else where(f)
        v[sel] = value
        _replace(f, key, v)

    return edit


PRED_SCORED = [
    ("ids-S64", lambda f: _replace(f, "samples/sample_id",
                                   f["samples/sample_id"].asstr()[()].astype("S64")), "same"),
    ("pivot-1e308", _set_rows("commands/pivot", 1e308), "pivot"),
    ("pivot-neg-1e308", _set_rows("commands/pivot", -1e308), "pivot"),
    ("pivot-1e7", _set_rows("commands/pivot", 1e7), "pivot"),
    ("motion-1e308", _set_rows("commands/motion", 1e308), "motion"),
    ("motion-neg-1e308", _set_rows("commands/motion", -1e308), "motion"),
    ("motion-inf", _set_rows("commands/motion", np.inf), "motion"),
    ("motion-nan", _set_rows("commands/motion", np.nan), "motion"),
    ("axis-huge-direction", _set_rows("commands/axis", np.array([1e308, 1e308, 0.0])), "none"),
    ("axis-1e-300", _set_rows("commands/axis", 1e-300), "axis"),
    ("axis-nan", _set_rows("commands/axis", np.nan), "axis"),
    ("axis-inf", _set_rows("commands/axis", np.inf), "axis"),
    ("pivot-nan", _set_rows("commands/pivot", np.nan), "pivot"),
    ("conf-1e38", _set_rows("parts/confidence", 3e38), "none"),
]


def _finite_scores(result):
    cmd, smp = result.commands, result.samples
    rev = (cmd["joint_type"] == "revolute").to_numpy()
    for col in ("axis_deg", "motion_error"):
        assert np.isfinite(cmd[col].to_numpy(np.float64)).all(), col
    for col in ("position_D", "pivot_line_D", "geodesic_deg"):
        v = cmd[col].to_numpy(np.float64)
        assert np.isfinite(v[rev]).all() and np.isnan(v[~rev]).all(), col
    for col in ("shape_ap", "matched_iou", "displacement_D"):
        assert np.isfinite(smp[col].to_numpy(np.float64)).all(), col


@pytest.mark.parametrize("name,edit,penalty", PRED_SCORED, ids=[c[0] for c in PRED_SCORED])
def test_accepted_prediction_scores_finite_with_penalties(base, tmp_path, capsys, name, edit,
                                                          penalty):
    bad = _copy(base["pred"], tmp_path / "bad.h5", edit)
    rc, text = _cli(capsys, "validate", bad, "--data", base["public"])
    assert rc == 0, text
    result = evaluate(bad, base["data"])
    _finite_scores(result)
    cmd, smp = result.commands, result.samples
    rev = (cmd["joint_type"] == "revolute").to_numpy()
    if penalty == "same":
        ref = evaluate(base["pred"], base["data"])
        assert smp["answered"].all()
        np.testing.assert_array_equal(cmd["axis_deg"], ref.commands["axis_deg"])
        np.testing.assert_array_equal(smp["shape_ap"], ref.samples["shape_ap"])
        return
    if penalty == "pivot":
        pred_rev = np.asarray(h5py.File(bad)["commands/joint_type"][()]) == 0
        assert "commands/pivot" in text
        assert (cmd.loc[rev, "position_D"] == 1.0).all()
        assert (cmd.loc[rev, "pivot_line_D"] == 1.0).all()
        assert cmd.loc[rev, "penalised_pivot"].all()
        assert int(result.samples["penalised"].sum()) >= int(rev.sum() > 0)
        assert pred_rev.any()
    elif penalty == "motion":
        assert "commands/motion" in text
        assert cmd["penalised_motion"].all()
        expected = np.where(rev, np.degrees(np.abs(cmd["motion_gt"])), np.abs(cmd["motion_gt"]))
        np.testing.assert_allclose(cmd["motion_error"], expected)
        assert smp["penalised"].all()
    elif penalty == "axis":
        assert "commands/axis" in text
        assert (cmd["axis_deg"] == 90.0).all() and cmd["penalised_axis"].all()
        assert smp["penalised"].all()
    else:
        assert "warning:" not in text
        assert not cmd["penalised_axis"].any()
    tables = [ln for ln in render_text(result).splitlines() if not ln.startswith("validation")]
    assert not any(" nan" in ln or " inf" in ln for ln in tables)


def test_s64_ids_score_like_variable_length(base, tmp_path):
    """Fixed-length byte ids answer the same samples as the writer's strings."""
    bad = _copy(base["pred"], tmp_path / "s64.h5", PRED_SCORED[0][1])
    result = evaluate(bad, base["data"])
    assert result.samples["answered"].all() and not result.samples["penalised"].all()


def test_invalid_utf8_settings_refused_everywhere(base, tmp_path, capsys):
    bad = _copy(base["pred"], tmp_path / "u.h5", _attr_bytes("settings", b'{"a": "\xff"}'))
    rc, text = _cli(capsys, "validate", bad, "--data", base["data"])
    assert rc == 1 and "settings" in text and "UTF-8" in text
    with pytest.raises(CartbenchError, match="settings"):
        evaluate(bad, base["data"])


def _cloud_prediction(base, path: Path, cloud_value: float | None, revolute_on_prismatic=False):
    from cartbench.data import open_split

    with (
        open_split(base["data"]) as data,
        PredictionWriter(path, data.info, method="cloud") as w,
    ):
        for r in range(len(data)):
            s = data.sample(r)
            cmds = []
            for c in s.commands:
                if revolute_on_prismatic and c.joint_type == "prismatic":
                    cmds.append(CommandPrediction("revolute", c.axis, np.full(3, np.nan),
                                                  c.motion))
                else:
                    cmds.append(CommandPrediction(c.joint_type, c.axis, c.pivot, c.motion))
            cloud = None
            if cloud_value is not None:
                cloud = np.full((N, 3), cloud_value, np.float32)
            w.add(s.sample_id, s.labels.point_part, cmds, manipulated_points=cloud)
    return path


@pytest.mark.parametrize("value", [np.nan, np.inf, 3e38])
def test_unusable_manipulated_cloud_is_penalised(base, tmp_path, capsys, value):
    pred = _cloud_prediction(base, tmp_path / "cloud.h5", value)
    rc, text = _cli(capsys, "validate", pred, "--data", base["data"])
    assert rc == 0 and "manipulated/points" in text
    smp = evaluate(pred, base["data"]).samples
    assert smp["penalised"].all()
    assert np.isfinite(smp["displacement_D"]).all() and (smp["displacement_D"] > 0).all()


def test_revolute_nan_pivot_on_prismatic_truth_is_penalised(base, tmp_path):
    pred = _cloud_prediction(base, tmp_path / "rp.h5", None, revolute_on_prismatic=True)
    result = evaluate(pred, base["data"])
    cmd = result.commands
    pri = (cmd["joint_type"] == "prismatic").to_numpy()
    assert pri.any() and cmd.loc[pri, "penalised_pivot"].all()
    sids = set(cmd.loc[pri, "sample_id"])
    smp = result.samples.set_index("sample_id")
    assert smp.loc[list(sids), "penalised"].all()
    assert not cmd.loc[~pri, "penalised_pivot"].any()
