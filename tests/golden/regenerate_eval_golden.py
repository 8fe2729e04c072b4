"""Regenerate ``eval_golden.json``: the evaluation of the seeded noisy predictor on the seeded
synthetic split of ``synthetic.py``. Run ``.venv/bin/python tests/golden/regenerate_eval_golden.py``
and say why the numbers changed in ``README.md`` of this folder."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from synthetic import noisy_predict, write_split  # noqa: E402

from cartbench.evaluation import build_report, evaluate  # noqa: E402

GOLDEN = HERE / "eval_golden.json"
#: The parts of the report that are pinned (version strings and paths are not).
PINNED = ("metric_config_version", "penalised", "table1", "table2", "table3", "overall")


def golden_report(workdir: Path) -> dict:
    data = write_split(workdir / "data.h5", seed=0, per_category=4, n=64)
    pred = noisy_predict(data, workdir / "pred.h5", seed=1)
    rep = build_report(evaluate(pred, data), table3=True)
    out = {k: rep[k] for k in PINNED}
    out["data_fingerprint"] = rep["data"]["fingerprint"]
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        rep = golden_report(Path(d))
    GOLDEN.write_text(json.dumps(rep, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main()
