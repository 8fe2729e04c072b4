"""Checks the learned-baseline tests share: losses that fall while overfitting one batch, and a
trained method's prediction file that validates."""

from __future__ import annotations

from pathlib import Path

from baselines.common.training import Stage, StageResult, run_stage
from cartbench.harness import predict
from cartbench.predictions import validate


def overfit(params, batch, loss_fn, steps: int = 30, lr: float = 3e-3) -> StageResult:
    """``steps`` Adam steps at ``lr`` on the one ``batch``."""
    return run_stage("overfit", Stage(steps, len(batch.rows), lr), params,
                     iter([batch] * steps), loss_fn)


def assert_losses_fall(res: StageResult, terms: tuple[str, ...]) -> None:
    """The total loss fell by at least 30 % and each of ``terms`` fell."""
    assert res.last["total"] < 0.7 * res.first["total"]
    for k in terms:
        assert res.last[k] < res.first[k], k


def predict_valid_file(method: str, data: Path, out: Path, checkpoint: Path):
    """Predict ``data`` with the trained ``checkpoint`` into ``out``; the file validates.
    Returns the validation report."""
    predict(method, data, out, checkpoint=checkpoint, progress=False)
    rep = validate(out, data)
    assert rep.ok, rep.format()
    return rep
