"""Which quarter turn of the cloud's plane direction is the object's front (``canonical_yaw``,
``yaw_refine.method = "quarter"``).

:func:`baselines.cart.yaw.plane_direction` finds the direction of a cloud's vertical faces up
to a quarter turn. Picking the turn nearest to Seg-Net's voted yaw (``"planes"``) fails where
that vote is more than 45 deg off, a third of the laptops in the sixth session's run
(README.md). :class:`QuarterNet` picks the turn instead: for each of the four candidate yaws
the cloud is turned by minus the candidate into the object frame it proposes (front -x, z up)
and, with each point's movable flag, goes through a small PointNet (a shared per-point MLP,
max- and mean-pooled, then an MLP to one score). The four scores are a softmax over the
candidates.

Training uses the training file's true yaw: the base is the true yaw turned by a uniform
jitter of at most ``base_jitter_deg`` (the plane direction's own error) and the true
candidate sits at a random place among the four; the movable flags are the ground truth's
with a fraction ``label_flip`` flipped (Seg-Net's flags are not exact at test time); each
cloud gives ``points`` random points. Angles in rad; points in D, sample frame.

With ``category`` the score MLP also reads a one-hot of the sample's category (an input of
every sample, ``cartbench/data/README.md``): an open laptop turned half a turn has its lid
upright at the front, where most categories have their doors. A training cloud's category
is hidden with probability ``category_dropout``, so the all-zero code, which stands for a
category the classifier never saw in training (``QuarterNet.seen``), is trained too. It is
off in every recipe: trained 3000 steps, the classifier told the laptops' fronts from xyz
alone, and the category made it no better (README.md, "Measured: the front classifier
trained longer").
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from baselines.cart.config import QuarterConfig
from baselines.cart.geometry import rotate_z
from cartbench.categories import CATEGORIES

#: The four candidates of a base direction are ``base + k * QUARTER`` for k = 0..3.
QUARTER = math.pi / 2

#: The code of a category the classifier does not know (no one-hot bit set).
UNKNOWN_CATEGORY = -1


def category_codes(names) -> np.ndarray:
    """Indices (n,) int64 into :data:`~cartbench.categories.CATEGORIES` of the category
    ``names`` (str or UTF-8 bytes); :data:`UNKNOWN_CATEGORY` for a name not among them."""
    index = {c: i for i, c in enumerate(CATEGORIES)}
    return np.asarray([index.get(n.decode() if isinstance(n, bytes) else str(n),
                                 UNKNOWN_CATEGORY) for n in names], np.int64)


class QuarterNet(nn.Module):
    def __init__(self, cfg: QuarterConfig) -> None:
        super().__init__()
        self.cfg = cfg
        w = int(cfg.width)
        extra = len(CATEGORIES) if cfg.category else 0
        self.point_mlp = nn.Sequential(nn.Linear(4, w), nn.ReLU(), nn.Linear(w, 2 * w),
                                       nn.ReLU(), nn.Linear(2 * w, 4 * w))
        self.score = nn.Sequential(nn.Linear(8 * w + extra, 2 * w), nn.ReLU(),
                                   nn.Linear(2 * w, 1))
        if cfg.category:
            #: Which categories the classifier was trained on (set by training; saved with
            #: the weights). Any other category is read as unknown.
            self.register_buffer("seen", torch.zeros(len(CATEGORIES), dtype=torch.bool))

    def forward(self, points: torch.Tensor, movable: torch.Tensor, candidates: torch.Tensor,
                category: torch.Tensor | None = None) -> torch.Tensor:
        """Scores (B, C) of the candidate yaws ``candidates`` (B, C) rad of clouds ``points``
        (B, N, 3) with movable flags ``movable`` (B, N) in [0, 1]. With ``cfg.category``,
        ``category`` (B,) holds :func:`category_codes` (None: all unknown); without, it is
        ignored."""
        b, n, _ = points.shape
        c = candidates.shape[1]
        turned = rotate_z(points.repeat_interleave(c, 0), -candidates.reshape(-1))
        x = torch.cat([turned, movable.repeat_interleave(c, 0).unsqueeze(-1)], -1)
        h = self.point_mlp(x)
        pooled = torch.cat([h.max(1).values, h.mean(1)], -1)
        if self.cfg.category:
            code = (torch.full((b,), UNKNOWN_CATEGORY, dtype=torch.long) if category is None
                    else torch.as_tensor(category, dtype=torch.long)).to(points.device)
            onehot = F.one_hot(code.clamp(min=0), len(CATEGORIES)).to(pooled)
            onehot = onehot * (code >= 0).unsqueeze(-1).to(pooled)
            pooled = torch.cat([pooled, onehot.repeat_interleave(c, 0)], -1)
        return self.score(pooled).reshape(b, c)

    def known_code(self, category: str | None) -> int:
        """The code the classifier reads for ``category``: its index when the classifier has
        the category input and was trained on that category, else unknown."""
        if not self.cfg.category or category is None:
            return UNKNOWN_CATEGORY
        code = int(category_codes([category])[0])
        return code if code >= 0 and bool(self.seen[code]) else UNKNOWN_CATEGORY


def candidate_yaws(base: float) -> np.ndarray:
    """The four candidate yaws (4,) rad of a plane direction ``base`` rad."""
    return float(base) + np.arange(4) * QUARTER


def quarter_terms(net: QuarterNet, points: torch.Tensor, movable: torch.Tensor,
                  yaw: torch.Tensor, rng: np.random.Generator,
                  category: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The cross-entropy of picking the true candidate, for a training batch: clouds
    ``points`` (B, N, 3), ground-truth movable flags ``movable`` (B, N), true ``yaw`` (B,)
    rad and, for a classifier with the category input, :func:`category_codes` (B,), each
    hidden with probability ``cfg.category_dropout``. Returns ``{"quarter": loss, "total":
    loss}``."""
    cfg = net.cfg
    b, n, _ = points.shape
    m = min(int(cfg.points), n)
    pick = torch.from_numpy(np.stack([rng.choice(n, m, replace=False) for _ in range(b)]))
    pts = torch.gather(points, 1, pick.unsqueeze(-1).expand(b, m, 3).to(points.device))
    mov = torch.gather(movable.float(), 1, pick.to(points.device))
    flip = torch.from_numpy(rng.random((b, m)) < cfg.label_flip).to(points.device)
    mov = torch.where(flip, 1.0 - mov, mov)
    jitter = rng.uniform(-1, 1, b) * math.radians(cfg.base_jitter_deg)
    shift = rng.integers(0, 4, b)
    base = yaw.detach().cpu().double().numpy() + jitter
    cands = base[:, None] + (np.arange(4)[None] + shift[:, None]) * QUARTER
    target = torch.from_numpy((-shift) % 4).to(points.device)
    code = None
    if cfg.category and category is not None:
        hide = torch.from_numpy(rng.random(b) < cfg.category_dropout)
        code = torch.where(hide, UNKNOWN_CATEGORY, torch.as_tensor(category).long().cpu())
    logits = net(pts, mov, torch.from_numpy(cands).to(points), code)
    loss = F.cross_entropy(logits, target)
    return {"quarter": loss, "total": loss}


@torch.no_grad()
def front_scores(net: QuarterNet, points: np.ndarray, movable_prob: np.ndarray,
                 base: float, category: str | None = None) -> np.ndarray:
    """Scores (4,) of the candidate yaws of ``base`` for the cloud ``points`` (N, 3) with
    Seg-Net's ``movable_prob`` (N,) (flags at 0.5) and the sample's ``category``
    (:meth:`QuarterNet.known_code`). The cloud is split into ``N //
    cfg.points`` interleaved subsets (point ``i`` in subset ``i mod`` their number; the last
    ``N mod`` their number points are left out) whose scores are averaged, so every point
    counts and the answer is deterministic."""
    net.eval()
    dev = next(net.parameters()).device
    n = len(points)
    groups = max(1, n // int(net.cfg.points))
    usable = groups * (n // groups)
    pts = torch.as_tensor(np.asarray(points, np.float32)[:usable], device=dev)
    mov = torch.as_tensor((np.asarray(movable_prob)[:usable] >= 0.5).astype(np.float32),
                          device=dev)
    pts = pts.reshape(-1, groups, 3).transpose(0, 1)
    mov = mov.reshape(-1, groups).transpose(0, 1)
    cands = torch.as_tensor(np.tile(candidate_yaws(base), (groups, 1)), dtype=torch.float32,
                            device=dev)
    code = torch.full((groups,), net.known_code(category), dtype=torch.long)
    return net(pts, mov, cands, code).mean(0).cpu().numpy()


def pick_front(net: QuarterNet, points: np.ndarray, movable_prob: np.ndarray,
               base: float, category: str | None = None) -> float:
    """The candidate yaw (rad) of ``base`` with the highest :func:`front_scores`."""
    return float(candidate_yaws(base)[int(np.argmax(front_scores(net, points, movable_prob,
                                                                 base, category)))])
