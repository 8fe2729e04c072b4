"""The learning-rate schedule of the learned baselines' training stages.

A cosine from the stage's learning rate down to ``FLOOR`` (5 %) of it, over the stage's
*progress* in [0, 1]. Progress is the fraction of optimiser steps done. A stage with a
wall-clock cap of ``max_minutes`` also tracks its elapsed time ``t`` (a fraction of the cap)
and takes ``(t - CAP_SLACK) / (1 - CAP_SLACK)`` as its progress wherever that is ahead: a
machine too slow to finish in time still ends its stage annealed when the cap stops it, at
``t = 1``.

The slack keeps the schedule a function of the step alone, and so the run deterministic, on
any machine whose pace finishes the stage within its cap: the clock takes over only once it
lags the cap's pace by more than ``CAP_SLACK * (1 - progress)`` of the cap. Without the slack
the clock leads by a fraction of a second after a slow first step, and the early learning
rates, and with them the trained weights, depended on timing.
"""

from __future__ import annotations

import math

#: The learning rate at the end of a stage, as a fraction of its initial one.
FLOOR = 0.05
#: The share of a wall-clock cap that the clock may lead the step count by before it
#: takes over the schedule.
CAP_SLACK = 0.05


def stage_progress(step: int, steps: int, elapsed_s: float, max_minutes: float) -> float:
    """Progress in [0, 1] after ``step`` of ``steps`` optimiser steps and ``elapsed_s`` seconds
    of a stage capped at ``max_minutes`` (0 = no cap); 1 means the stage is over."""
    p = step / max(int(steps), 1)
    if max_minutes > 0:
        t = elapsed_s / (60.0 * max_minutes)
        if t >= 1.0:
            return 1.0
        p = max(p, (t - CAP_SLACK) / (1.0 - CAP_SLACK))
    return min(p, 1.0)


def cosine_lr(lr: float, progress: float) -> float:
    """``lr`` annealed by a cosine to ``FLOOR * lr`` at ``progress`` (clipped to [0, 1])."""
    p = min(max(progress, 0.0), 1.0)
    return lr * (FLOOR + (1.0 - FLOOR) * 0.5 * (1.0 + math.cos(math.pi * p)))
