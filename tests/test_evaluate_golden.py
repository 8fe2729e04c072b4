"""Golden end-to-end: the seeded split + seeded noisy predictor give the pinned report."""

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).parent / "golden"
sys.path.insert(0, str(HERE))
from regenerate_eval_golden import GOLDEN, golden_report  # noqa: E402


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys differ: {sorted(set(a) ^ set(b))}"
        for k in a:
            _close(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert (
            a is not None and b is not None and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
        ), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def test_golden_report(tmp_path):
    expected = json.loads(GOLDEN.read_text(encoding="utf-8"))
    _close(golden_report(tmp_path), expected)
    # Spot checks a reader can verify: 16 samples, one missing, three with NaN motions.
    assert expected["overall"]["samples"] == 16
    assert sum(v["missing"] for v in expected["penalised"].values()) == 1
    assert sum(v["penalised"] for v in expected["penalised"].values()) == 3
