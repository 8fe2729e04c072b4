"""The training stages' learning-rate schedule: by step, by the clock only when it falls behind."""

from __future__ import annotations

import math

import pytest

from baselines.common.schedule import CAP_SLACK, FLOOR, cosine_lr, stage_progress


def test_cosine_runs_from_the_rate_to_its_floor():
    assert cosine_lr(2e-3, 0.0) == pytest.approx(2e-3)
    assert cosine_lr(2e-3, 0.5) == pytest.approx(2e-3 * (FLOOR + (1 - FLOOR) / 2))
    assert cosine_lr(2e-3, 1.0) == pytest.approx(2e-3 * FLOOR)
    assert cosine_lr(2e-3, 1.7) == cosine_lr(2e-3, 1.0)
    assert cosine_lr(2e-3, -0.1) == cosine_lr(2e-3, 0.0)


def test_without_a_cap_progress_is_the_step_fraction():
    assert stage_progress(0, 4400, 1e9, 0.0) == 0.0
    assert stage_progress(1100, 4400, 1e9, 0.0) == 0.25
    assert stage_progress(5000, 4400, 0.0, 0.0) == 1.0


def test_a_clock_slightly_ahead_of_the_steps_does_not_change_the_schedule():
    # After a slow first step the clock leads the step count; the schedule must not see it.
    cap_s = 27 * 60
    assert stage_progress(1, 4400, 2.0, 27.0) == 1 / 4400
    # A machine on a pace to finish in 97 % of the cap, 20 s behind from its start-up.
    for step in (0, 1, 100, 2200, 4000, 4399):
        elapsed = 20.0 + 0.97 * cap_s * step / 4400
        assert stage_progress(step, 4400, elapsed, 27.0) == step / 4400


def test_a_stage_behind_its_cap_anneals_by_the_clock_and_stops_at_the_cap():
    cap_s = 10 * 60
    # Half the cap used, a tenth of the steps done: the clock's progress rules.
    assert stage_progress(100, 1000, 0.5 * cap_s, 10.0) == pytest.approx(
        (0.5 - CAP_SLACK) / (1 - CAP_SLACK))
    assert stage_progress(100, 1000, cap_s, 10.0) == 1.0
    assert stage_progress(100, 1000, 2 * cap_s, 10.0) == 1.0
    assert cosine_lr(1e-3, stage_progress(100, 1000, cap_s, 10.0)) == pytest.approx(1e-3 * FLOOR)
    assert not math.isclose(stage_progress(100, 1000, 0.9 * cap_s, 10.0), 0.1)
