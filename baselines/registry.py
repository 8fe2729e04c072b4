"""The built-in methods, registered lazily: name -> where the class lives and what
``cartbench methods`` prints about it, so listing methods imports no model code (no torch).

Add a method by adding one :class:`~cartbench.predictor.MethodInfo` line; the first use of the
method imports its module and checks that the class agrees with the line (name, input kind,
summary, trainable, needs_labels).
"""

from __future__ import annotations

from cartbench.predictor import MethodInfo

_METHODS: tuple[MethodInfo, ...] = (
    MethodInfo(
        "oracle",
        "baselines.oracle.method:OracleMethod",
        "single",
        "ground-truth labels copied through (needs --allow-labels; scores 0 error, 100 mAP)",
        needs_labels=True,
    ),
    MethodInfo(
        "noisy-oracle",
        "baselines.noisy_oracle.method:NoisyOracleMethod",
        "single",
        "ground truth with controlled axis tilt, pivot offset, motion noise and label flips",
        needs_labels=True,
    ),
    MethodInfo(
        "geometric",
        "baselines.geometric.method:GeometricMethod",
        "single",
        "no learning: region growing from the command point, PCA panel, hinge on the edge "
        "nearest the body, state assumed closed",
    ),
    MethodInfo(
        "cart",
        "baselines.cart.method:CartMethod",
        "single",
        "Cart (CVPR 2023): sparse-U-Net Seg-Net clusters parts, PointNet++ Art-Net "
        "with part-aware command encoding votes joints and motion, TTSA tunes the motion "
        "decoder at test time (Eq. 6)",
        trainable=True,
    ),
    MethodInfo(
        "cart-no-ttsa",
        "baselines.cart.method:CartNoTTSAMethod",
        "single",
        "Cart without Test-time State Adaptation (the paper's ablation; same training)",
        trainable=True,
    ),
    MethodInfo(
        "state-difference",
        "baselines.state_difference.method:StateDifferenceMethod",
        "single",
        "Cart Sec. 5.1 baseline: Seg-Net state vs the command's target, converted to "
        "a motion (90 deg or a predicted prismatic range); no learned motion",
        trainable=True,
    ),
    MethodInfo(
        "associated-points",
        "baselines.associated_points.method:AssociatedPointsMethod",
        "single",
        "Cart Sec. 5.1 baseline: Cart's pipeline with joints voted by points near the "
        "joint (ANCSH's heatmap + unit-vector association) instead of the part's points",
        trainable=True,
    ),
    MethodInfo(
        "ancsh",
        "baselines.ancsh.method:ANCSHMethod",
        "single",
        "ANCSH* (Li et al. 2020): per-category NPCS/NAOCS + joint association; state "
        "from part poses, motion from the state difference; fixed-structure categories",
        trainable=True,
    ),
    MethodInfo(
        "ditto",
        "baselines.ditto.method:DittoMethod",
        "pair",
        "Ditto* (Jiang et al. 2022), pair input: PointNet++ on both clouds, attention "
        "fusion, dense decoders; motion = predicted state change (no occupancy)",
        trainable=True,
    ),
)

#: name -> MethodInfo, in the order ``cartbench methods`` lists them.
BUILTIN_METHODS: dict[str, MethodInfo] = {m.name: m for m in _METHODS}
