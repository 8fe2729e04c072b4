"""Property-based fuzzing of prediction files: any file gets a clear refusal or finite scores.

Hypothesis rewrites datasets and attributes of a valid prediction file with drawn values
(NaN, inf, huge, negative, wrong dtypes, wrong lengths, odd strings); the validator must answer
without raising, and a file it accepts must score finite numbers in every applicable column.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cartbench.errors import CartbenchError
from cartbench.evaluation import evaluate
from cartbench.predictions import validate
from cartbench.predictions.schema import GROUPS

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from synthetic import noisy_predict, write_split  # noqa: E402

N = 16
KEYS = [f"{g}/{f.name}" for g, fields in GROUPS.items() for f in fields]

floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-320, 3e38, 1e6, 1e7]),
)
ints = st.integers(min_value=-(2**40), max_value=2**40)
texts = st.one_of(st.text(max_size=20), st.binary(max_size=20).map(lambda b: b.decode("latin-1")))


@st.composite
def edits(draw):
    """A list of (key, kind, payload) edits."""
    out = []
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.sampled_from(KEYS + ["attr"]))
        if key == "attr":
            name = draw(st.sampled_from(["settings", "num_points", "num_samples", "method",
                                         "format_version", "data_track", "complete"]))
            value = draw(st.one_of(texts, ints, st.booleans(), floats))
            out.append(("attr", name, value))
            continue
        kind = draw(st.sampled_from(["values", "values", "length", "dtype"]))
        seed = draw(st.integers(0, 2**31 - 1))
        value = draw(st.one_of(floats, ints.map(float)))
        out.append((key, kind, (seed, value)))
    return out


def _apply(f: h5py.File, edit) -> None:
    key, kind, payload = edit
    if key == "attr":
        if isinstance(payload, str):
            payload = payload.replace("\x00", "")  # HDF5 strings end at a NUL
        try:
            f.attrs[kind] = payload
        except (TypeError, ValueError):
            f.attrs[kind] = str(payload).encode("utf-8", "surrogatepass")
        return
    seed, value = payload
    rng = np.random.default_rng(seed)
    old = f[key][()]
    if kind == "length":
        new = old[: max(0, len(old) - 1 - int(rng.integers(0, 3)))] if rng.random() < 0.5 else \
            np.concatenate([old, old[:1]]) if len(old) else old
    elif kind == "dtype":
        new = np.asarray(old).astype(np.float64) if old.dtype.kind != "O" else \
            np.arange(len(old))
    else:
        new = np.array(old, copy=True)
        if len(new) == 0:
            return
        mask = rng.random(new.shape) < 0.3
        if new.dtype.kind == "O":
            new[mask.reshape(new.shape)] = str(value)
        elif new.dtype.kind == "f":
            new[mask] = value
        else:
            info = np.iinfo(new.dtype)
            v = value if np.isfinite(value) else 0
            new[mask] = min(max(int(v), int(info.min)), int(info.max))
    del f[key]
    f.create_dataset(key, data=new)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    data = write_split(d / "data.h5", per_category=1, n=N)
    pred = noisy_predict(data, d / "pred.h5", skip=-1, nan_every=0)
    return data, pred, d


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edit_list=edits())
def test_fuzzed_prediction_file_is_refused_or_scored_finite(base, edit_list):
    data, pred, d = base
    out = d / "fuzz.h5"
    out.write_bytes(pred.read_bytes())
    with h5py.File(out, "a") as f:
        for e in edit_list:
            _apply(f, e)
    rep = validate(out, data)
    if not rep.ok:
        assert all(m.field and m.text for m in rep.errors)
        with pytest.raises(CartbenchError):
            evaluate(out, data)
        return
    result = evaluate(out, data)
    cmd, smp = result.commands, result.samples
    rev = (cmd["joint_type"] == "revolute").to_numpy()
    for col in ("axis_deg", "motion_error"):
        assert np.isfinite(cmd[col].to_numpy(np.float64)).all(), col
    for col in ("position_D", "pivot_line_D", "geodesic_deg"):
        assert np.isfinite(cmd[col].to_numpy(np.float64)[rev]).all(), col
    for col in ("shape_ap", "matched_iou", "displacement_D"):
        assert np.isfinite(smp[col].to_numpy(np.float64)).all(), col
    # Whatever the validator warned about is counted as penalised.
    warned = {m.sample_id for m in rep.warnings if m.sample_id is not None}
    penal = set(smp.loc[smp["penalised"].astype(bool), "sample_id"])
    assert warned <= penal
