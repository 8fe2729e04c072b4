"""Cart's settings and its training recipes (README.md in this folder explains each choice).

All lengths are in D (the rest bounding-box diagonal), angles in radians. A recipe is a complete
:class:`CartConfig`; ``recipe(name)`` returns a fresh copy and ``CartConfig.from_dict`` /
``to_dict`` round-trip it through JSON (checkpoints store it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

from cartbench.errors import CartbenchError

#: Art-Net axis-loss variants (see :class:`ArtNetConfig`).
AXIS_LOSSES = ("signed", "sign_agnostic", "upward")
#: How the per-point axes of a part are voted into one (see :class:`VoteConfig`).
AXIS_VOTES = ("mean", "principal")
PRISMATIC_RANGES = ("category", "extent")
REVOLUTE_STATES = ("segnet", "plane")
PRISMATIC_STATES = ("segnet", "front")
#: How the per-point motions of a part are voted (see :class:`VoteConfig`).
MOTION_VOTES = ("mean", "median")
#: How the two training stages are scheduled (see :class:`CartConfig`).
STAGE_SCHEDULES = ("sequential", "concurrent")
#: The balanced ways Art-Net's training epochs can draw the clouds, each with the power of
#: ``n_max / n`` that sets a rare column's repeats (``train.balanced_repeats``).
ART_BALANCE_POWERS = {"columns": 1.0, "sqrt": 0.5}
#: How Art-Net's training epochs draw the clouds (see :class:`CartConfig`).
ART_BALANCES = ("none", *ART_BALANCE_POWERS)
#: How Seg-Net's state and offset terms weigh the movable points (see :class:`CartConfig`).
SEG_POINT_WEIGHTS = ("point", "part")
#: What a stored configuration that predates ``artnet.axis_loss`` was trained with.
LEGACY_AXIS_LOSS = "signed"
#: The TTSA a stored configuration that predates ``ttsa.method`` ran (so its results rebuild).
LEGACY_TTSA_METHOD = "adam"


def check_choice(key: str, value: object, choices: tuple[str, ...]) -> None:
    """``key``'s ``value`` must be one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{key} must be one of {', '.join(choices)}, got {value!r}")


def check_neighbours(net: str, k: object) -> None:
    """``{net}.normal_neighbours`` must be an integer >= 3 (a PCA normal needs a plane)."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 3:
        raise ValueError(f"{net}.normal_neighbours must be an integer >= 3, got {k!r}")


@dataclass(frozen=True)
class SegNetConfig:
    """Seg-Net: sparse U-Net over ``voxel_size`` voxels, three MLP heads of width ``head_width``.

    ``normal_input``: each voxel and each point also read the six sign-free entries of ``n n^T``
    of the point's PCA normal over ``normal_neighbours`` nearest points (``normals.py``;
    README.md "Normals as network input", an option); False is the paper's and what older
    checkpoints mean."""

    voxel_size: float = 0.02
    channels: tuple[int, ...] = (16, 32, 48, 64, 96)
    reps: int = 1
    head_width: int = 64
    normal_input: bool = False
    normal_neighbours: int = 16

    def __post_init__(self) -> None:
        check_neighbours("segnet", self.normal_neighbours)


@dataclass(frozen=True)
class ArtNetConfig:
    """Art-Net: PointNet++ SSG levels ``(npoint, radius, nsample, mlp)``, propagation widths,
    command-MLP width and per-head hidden width.

    ``axis_loss``: ``"signed"`` (default) is the paper's Eq. (5) as written; ``"upward"``
    (README.md "Upward hinge targets") trains near-vertical revolute axes as ``(+z, -phi)``
    where the label is ``(-z, phi)``, the same rigid motion;
    ``"sign_agnostic"`` (README.md "Sign-agnostic axis loss", an option measured three times and
    not better overall at the CPU budget) scores axes by ``arccos(|u_hat . u|)``, flips the motion
    target with the predicted orientation, and votes per-point axes sign-consistently. A stored
    configuration without the field (older checkpoints) means ``"signed"``.

    ``part_input``: PointNet++ reads the commanded part's mask as a fourth input channel (one
    pass per command; README.md "Part mask as PointNet++ input", an option); the paper's
    PointNet++ reads xyz only (False, the default and what older checkpoints mean).

    ``normal_input``: PointNet++ also reads each point's surface orientation, the six sign-free
    entries of ``n n^T`` of its PCA normal over ``normal_neighbours`` nearest points
    (``baselines/common/normals.py``; README.md "Normals as network input", an option);
    False is the paper's and what older checkpoints mean.
    """

    sa_levels: tuple[tuple, ...] = (
        (512, 0.08, 16, (32, 32, 64)),
        (128, 0.2, 16, (64, 64, 128)),
        (None, 0.0, 0, (128, 256)),
    )
    fp_widths: tuple[tuple[int, ...], ...] = ((128, 128), (128, 64), (64, 64))
    command_width: int = 64
    head_width: int = 64
    axis_loss: str = "signed"
    part_input: bool = False
    normal_input: bool = False
    normal_neighbours: int = 16

    def __post_init__(self) -> None:
        check_neighbours("artnet", self.normal_neighbours)
        check_choice("artnet.axis_loss", self.axis_loss, AXIS_LOSSES)


@dataclass(frozen=True)
class ClusterConfig:
    """Part clustering: BFS ``radius`` (D) on offset-shifted movable points, smallest kept
    cluster ``min_points``; ``absorb_radius`` (D, 0 = off, the paper's) lets the points of a
    smaller cluster join the nearest kept one instead of becoming static. A command point in
    no cluster takes the cluster nearest to it if that is within ``nearest_max`` D (None, at
    any distance, is what a ``cart.pt`` without the field means), else the first cluster
    holding it when the cloud is re-clustered with each movable threshold of
    ``command_thresholds`` in turn (decreasing, each in (0, 0.5); (), off, is what a
    ``cart.pt`` without the field means), else its 64 nearest points. ``views``: Seg-Net
    reads the cloud turned about +z by ``views`` angles evenly spaced over 360 degrees and
    its movable probabilities, states and offsets (turned back) are averaged before
    clustering (1, the paper's and what a ``cart.pt`` without the field means: the cloud as
    it is)."""

    radius: float = 0.03
    min_points: int = 16
    absorb_radius: float = 0.0
    nearest_max: float | None = None
    views: int = 1
    command_thresholds: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not float(self.radius) > 0.0 or int(self.min_points) < 1:
            raise ValueError(f"cluster.radius must be > 0 and cluster.min_points >= 1, got "
                             f"{self.radius!r} and {self.min_points!r}")
        if not float(self.absorb_radius) >= 0.0:
            raise ValueError(f"cluster.absorb_radius must be >= 0 (0 = off), got "
                             f"{self.absorb_radius!r}")
        if self.nearest_max is not None and not float(self.nearest_max) >= 0.0:
            raise ValueError(f"cluster.nearest_max must be >= 0 or null (any distance), got "
                             f"{self.nearest_max!r}")
        if isinstance(self.views, bool) or not isinstance(self.views, int) or self.views < 1:
            raise ValueError(f"cluster.views must be an integer >= 1, got {self.views!r}")
        t = self.command_thresholds
        if (not isinstance(t, tuple) or not all(isinstance(x, (int, float)) and 0.0 < x < 0.5
                                                for x in t)
                or any(b >= a for a, b in zip(t[:-1], t[1:], strict=True))):
            raise ValueError("cluster.command_thresholds must be decreasing movable "
                             f"probabilities, each in (0, 0.5), got {t!r}")


@dataclass(frozen=True)
class VoteConfig:
    """Inference: how a part's per-point axis predictions become one unit axis.
    ``"mean"`` (the paper's): their mean, normalised. ``"principal"`` (an option, README.md
    "Principal-direction axis vote"): the principal direction of the votes (the top
    eigenvector of their sum of ``u u^T``), oriented to the side of their mean, so votes
    split between ``u`` and ``-u`` give the line, not a tilted short mean. The motion's vote
    is the same in both. ``motion``: the per-point motions are averaged (``"mean"``, the
    paper's) or their median is taken (``"median"``, an option).

    ``state_weight_revolute`` / ``state_weight_prismatic`` (in [0, 1]; 0, the paper's and what
    older checkpoints mean): TTSA's state step (with ``ttsa`` only; they stay here, where
    checkpoints store them): the command's motion is ``(1 - w) * phi_art + w * (k / (K - 1) -
    s) * R``, a blend of Art-Net's voted motion with the one that Seg-Net's state ``s`` of the
    part (the median over its points) and the category's joint range ``R`` learnt from the
    training split (``ranges.py``) give; README.md "Motion from Seg-Net's state" and "TTSA's
    state step".
    ``prismatic_range``: a prismatic part's ``R`` is its category's median (``"category"``,
    what older checkpoints mean) or, ``"extent"`` (README.md "Prismatic range from the
    object's extent"), the training split's range / extent ratio times the extent of the
    cloud's static points along the predicted axis (``ranges.JointRanges.prismatic_range``).
    ``revolute_state``: a revolute part's ``s`` is Seg-Net's (``"segnet"``, what older
    checkpoints mean) or, ``"plane"`` (README.md "Revolute state from the part's plane"), the
    angle its points' principal direction has turned from its category's reference axis in
    Art-Net's frame over ``R`` (``plane_state.py``), blended in with ``plane_state_weight``
    instead of ``state_weight_revolute`` (in [0, 1]); Seg-Net's state with
    ``state_weight_revolute`` where the category has no reference, or where ``plane_flatness``
    > 0 and the part is less flat (or straight) than that many times the 95th percentile of
    its category's training parts (``plane_state.flatness``; 0 = every part).
    ``prismatic_state``: a prismatic part's ``s`` is Seg-Net's (``"segnet"``, what older
    checkpoints mean) or, ``"front"`` (README.md "Prismatic state from the drawer's front"),
    ``(1 - front_state_weight) * s_SegNet + front_state_weight * s_front`` (weight in [0,
    1]), ``s_front`` the gap between the part's front and that of the static frame around it
    along the predicted axis, less its category's closed offset, over ``R``
    (``front_state.py``); Seg-Net's alone where the part or its frame has too few points.

    ``hinge_split`` (D; 0 = off, the paper's and what older checkpoints mean): a revolute
    part whose points' predicted hinge lines fall in two groups more than this far apart is
    split, and the command is voted over the command point's group (``joint_split.py``).
    ``type_split`` (a count of points; 0 = off, the paper's and what older checkpoints mean):
    where the command point's ``type_split`` nearest points of its part vote the other joint
    type than the whole part, and at least ``cluster.min_points`` points of the part predict
    that type, the command is voted over those points and the rest of the part becomes a part
    of its own (``joint_split.split_by_type``), before the hinge split."""
    axis: str = "mean"
    motion: str = "mean"
    state_weight_revolute: float = 0.0
    state_weight_prismatic: float = 0.0
    prismatic_range: str = "category"
    revolute_state: str = "segnet"
    plane_state_weight: float = 0.0
    plane_flatness: float = 0.0
    prismatic_state: str = "segnet"
    front_state_weight: float = 0.0
    hinge_split: float = 0.0
    type_split: int = 0

    def state_weight(self, revolute: bool) -> float:
        return float(self.state_weight_revolute if revolute else self.state_weight_prismatic)

    def blends(self, revolute: bool) -> bool:
        """Whether a part of this joint type may take a blended motion at all."""
        plane = revolute and self.revolute_state == "plane" and self.plane_state_weight > 0
        return self.state_weight(revolute) > 0 or plane

    def __post_init__(self) -> None:
        for name in ("state_weight_revolute", "state_weight_prismatic", "plane_state_weight",
                     "front_state_weight"):
            w = getattr(self, name)
            if not 0.0 <= float(w) <= 1.0:
                raise ValueError(f"vote.{name} must be in [0, 1], got {w!r}")
        if not float(self.hinge_split) >= 0.0:
            raise ValueError(f"vote.hinge_split must be >= 0 (0 = off), got "
                             f"{self.hinge_split!r}")
        if isinstance(self.type_split, bool) or not isinstance(self.type_split, int) \
                or self.type_split < 0:
            raise ValueError(f"vote.type_split must be a whole number of points >= 0 (0 = "
                             f"off), got {self.type_split!r}")
        check_choice("vote.prismatic_range", self.prismatic_range, PRISMATIC_RANGES)
        if not float(self.plane_flatness) >= 0.0:
            raise ValueError(f"vote.plane_flatness must be >= 0 (0 = every part), got "
                             f"{self.plane_flatness!r}")
        check_choice("vote.revolute_state", self.revolute_state, REVOLUTE_STATES)
        check_choice("vote.prismatic_state", self.prismatic_state, PRISMATIC_STATES)
        check_choice("vote.axis", self.axis, AXIS_VOTES)
        check_choice("vote.motion", self.motion, MOTION_VOTES)


#: How Seg-Net's yaw estimate is refined (see :class:`YawRefineConfig`).
YAW_REFINES = ("quarter", "planes", "none")

#: Where a cloud has no vertical planes, what direction is turned (see YawRefineConfig).
YAW_FALLBACKS = ("vote", "footprint")
YAW_BASES = ("planes", "agree")


@dataclass(frozen=True)
class YawRefineConfig:
    """Inference with ``canonical_yaw``: ``"quarter"`` takes the quarter turn of the cloud's
    dominant vertical-plane direction (``yaw.py``) that the front classifier scores highest
    (``quarter.py``; needs a model trained with ``quarter_train.steps > 0``); ``"planes"``
    the quarter turn nearest to Seg-Net's yaw estimate; ``"none"`` Seg-Net's estimate as it
    is. ``fallback``, for a cloud with too few flat vertical points: ``"vote"`` turns
    Seg-Net's estimate itself (what a ``cart.pt`` without the field means), ``"footprint"``
    the direction of the smallest rectangle around the static points seen from above
    (``yaw.footprint_direction``). ``base``: ``"planes"`` (what a ``cart.pt`` without the
    field means) takes the vertical-plane direction, and ``fallback`` only where it is not
    found; ``"agree"`` finds both the plane and the footprint direction and takes the one
    nearer Seg-Net's estimate modulo a quarter turn (``yaw.nearest_direction``; Seg-Net's
    estimate itself where neither is found, so ``fallback`` does not apply)."""
    method: str = "planes"
    fallback: str = "vote"
    base: str = "planes"

    def __post_init__(self) -> None:
        check_choice("yaw_refine.method", self.method, YAW_REFINES)
        check_choice("yaw_refine.fallback", self.fallback, YAW_FALLBACKS)
        check_choice("yaw_refine.base", self.base, YAW_BASES)


@dataclass(frozen=True)
class QuarterConfig:
    """The front classifier of ``yaw_refine.method = "quarter"`` (``quarter.py``): PointNet
    width (the per-point MLP is width, 2x, 4x), random points per training cloud (also the
    size of each subset scored at inference), the base direction's training jitter (degrees)
    and the fraction of training movable flags flipped. ``category``: the score also reads a
    one-hot of the sample's category, hidden in training with probability
    ``category_dropout`` (false, xyz and flags only, is what a ``cart.pt`` without the field
    means)."""

    width: int = 32
    points: int = 512
    base_jitter_deg: float = 3.0
    label_flip: float = 0.05
    category: bool = False
    category_dropout: float = 0.2

    def __post_init__(self) -> None:
        if int(self.width) < 1 or int(self.points) < 1:
            raise ValueError(f"quarter.width and quarter.points must be >= 1, got "
                             f"{self.width!r} and {self.points!r}")
        if not 0.0 <= float(self.label_flip) <= 1.0:
            raise ValueError(f"quarter.label_flip must be in [0, 1], got {self.label_flip!r}")
        if not isinstance(self.category, bool):
            raise ValueError(f"quarter.category must be true or false, got {self.category!r}")
        if not 0.0 <= float(self.category_dropout) <= 1.0:
            raise ValueError(f"quarter.category_dropout must be in [0, 1], got "
                             f"{self.category_dropout!r}")


TTSA_METHODS = ("adam", "sign", "search", "state")


@dataclass(frozen=True)
class TTSAConfig:
    """Test-time State Adaptation (``ttsa.py``). ``method``: ``"sign"`` (the default since the
    eighth session; a Departure, README.md) takes ``steps`` steps of the voted motion against
    the sign of the state gap's gradient, ``rev_step_deg`` degrees (revolute) or ``pri_step``
    D (prismatic), halved after a step that does not lower the gap; ``"search"`` (a
    Departure) takes the same steps without the gradient: it evaluates both directions and
    keeps the better one if it lowers the gap; ``"adam"`` takes
    ``steps`` Adam steps of learning rate ``lr`` on a copy of the whole motion head (Eq. 6 as
    the paper writes it, and what a stored configuration without ``method`` means).
    ``"state"`` (the default recipe's since the twenty-third session; a Departure) takes
    TTSA's state step alone (``VoteConfig``'s state weights), no moved-cloud step: the
    steps read the moved cloud through Seg-Net's state, coarser than the state the step
    read, and made the motion worse after it (README.md "TTSA's state step"). The state step
    comes first with ``"sign"`` and ``"search"``; ``"adam"`` re-votes the motion head, so it
    takes no state step."""

    steps: int = 10
    lr: float = 1e-3
    method: str = "sign"
    rev_step_deg: float = 2.0
    pri_step: float = 0.01

    def __post_init__(self) -> None:
        check_choice("ttsa.method", self.method, TTSA_METHODS)
        if int(self.steps) < 0:
            raise ValueError(f"ttsa.steps must be >= 0, got {self.steps!r}")
        if not (float(self.rev_step_deg) > 0 and float(self.pri_step) > 0):
            raise ValueError(f"ttsa.rev_step_deg and ttsa.pri_step must be > 0, got "
                             f"{self.rev_step_deg!r} and {self.pri_step!r}")


@dataclass(frozen=True)
class StageConfig:
    """One training stage: optimiser steps, batch size, Adam learning rate (cosine to 5 %),
    and a wall-clock cap in minutes (0 = none; a cap that bites makes the result depend on
    the machine's speed, which the training log records)."""

    steps: int = 1000
    batch_size: int = 8
    lr: float = 1e-3
    max_minutes: float = 0.0


@dataclass(frozen=True)
class CartConfig:
    segnet: SegNetConfig = field(default_factory=SegNetConfig)
    artnet: ArtNetConfig = field(default_factory=ArtNetConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    vote: VoteConfig = field(default_factory=VoteConfig)
    yaw_refine: YawRefineConfig = field(default_factory=YawRefineConfig)
    ttsa: TTSAConfig = field(default_factory=TTSAConfig)
    seg_train: StageConfig = field(default_factory=StageConfig)
    art_train: StageConfig = field(default_factory=StageConfig)
    #: The front classifier (``quarter.py``), trained before Seg-Net in Seg-Net's process when
    #: ``canonical_yaw`` is on and ``quarter_train.steps > 0`` (0, what older checkpoints
    #: mean: no classifier).
    quarter: QuarterConfig = field(default_factory=QuarterConfig)
    quarter_train: StageConfig = field(default_factory=lambda: StageConfig(steps=0))
    #: Random rotation about +z applied to each training sample (degrees, full circle = 180).
    yaw_augment_deg: float = 180.0
    #: Art-Net's training commands: ``"given"`` (the data's commands) or ``"all_parts"`` (an
    #: option, README.md: besides those, every other movable part of the cloud as a command to
    #: a random node, at most ``art_max_commands`` per cloud).
    art_commands: str = "given"
    art_max_commands: int = 6
    #: How Art-Net's epochs draw the training clouds: ``"none"`` (each once, the paper's and
    #: what older checkpoints mean) or ``"columns"`` (an option, measured on three seeds and
    #: left off in README.md "Measured: column-balanced Art-Net epochs on three seeds": a
    #: cloud whose Table-1 column, category and joint type, is rare is repeated about
    #: ``n_max / n`` times), or ``"sqrt"`` (an option, measured and left off in the same
    #: section: about ``sqrt(n_max / n)`` times).
    art_balance: str = "none"
    #: The power ``p`` of Art-Net's joint-type term weights: each command's type
    #: cross-entropy is weighted ``(n_max / n) ** p``, with ``n`` the training file's commands
    #: in its Table-1 column and ``n_max`` those of the most common column
    #: (``train.column_type_weights``). 0 (the paper's and what older checkpoints mean): every
    #: command weighs the same. Unlike ``art_balance`` it draws the clouds as they are, so
    #: the other terms see the common columns as often as without it. Measured with p = 1
    #: and p = 0.5 on three seeds each, and left off: README.md "Measured: Art-Net's
    #: joint-type term weighted by column".
    art_type_balance: float = 0.0
    #: Seg-Net articulation augmentation: the probability that each movable part of a training
    #: cloud is moved rigidly to a random state (``articulate.py``; 0 = the file's clouds only).
    seg_articulation_prob: float = 0.0
    #: How Seg-Net's state and offset terms weigh the movable points: ``"point"`` (each the
    #: same, the paper's and what older checkpoints mean) or ``"part"`` (each part of a cloud
    #: the same in total, ``losses.seg_loss``).
    seg_point_weight: str = "point"
    #: Yaw canonicalisation (README.md "Art-Net in an estimated canonical frame"): Seg-Net gets a
    #: head that votes the cloud's yaw (trained on the training file's ``yaw``), and Art-Net
    #: works in the object frame that yaw gives (trained on the true yaw turned by a uniform
    #: jitter of at most ``canonical_jitter_deg`` degrees, tested on Seg-Net's estimate refined
    #: as ``yaw_refine`` says); answers are turned back to the sample frame. The yaw head reads
    #: the U-Net's features detached, so it does not change what Seg-Net learns. False (what
    #: older checkpoints mean): the paper's Art-Net on the sample frame, with the random yaw
    #: augmentation.
    canonical_yaw: bool = False
    canonical_jitter_deg: float = 10.0
    #: ``"sequential"``: Seg-Net, then Art-Net on the frozen Seg-Net's clusters (the paper's
    #: order). ``"concurrent"``: both stages at once in two processes (``concurrent.py``), each
    #: with half the torch threads, Art-Net on the ground-truth part masks (Seg-Net is not
    #: trained yet when it starts).
    stage_schedule: str = "sequential"
    seed: int = 0
    recipe: str = "custom"

    def __post_init__(self) -> None:
        check_choice("seg_point_weight", self.seg_point_weight, SEG_POINT_WEIGHTS)
        if self.art_commands not in ("given", "all_parts"):
            raise ValueError(f"art_commands must be 'given' or 'all_parts', got "
                             f"{self.art_commands!r}")
        check_choice("art_balance", self.art_balance, ART_BALANCES)
        if (isinstance(self.art_type_balance, bool)
                or not isinstance(self.art_type_balance, (int, float))
                or not math.isfinite(self.art_type_balance) or self.art_type_balance < 0):
            raise ValueError(f"art_type_balance must be a finite power >= 0, got "
                             f"{self.art_type_balance!r}")
        if int(self.art_max_commands) < 1:
            raise ValueError(f"art_max_commands must be >= 1, got {self.art_max_commands!r}")
        check_choice("stage_schedule", self.stage_schedule, STAGE_SCHEDULES)
        if not 0.0 <= float(self.canonical_jitter_deg) <= 180.0:
            raise ValueError(f"canonical_jitter_deg must be in [0, 180] degrees, got "
                             f"{self.canonical_jitter_deg!r}")
        if self.yaw_refine.method == "quarter" and not self.has_quarter:
            raise ValueError("yaw_refine.method 'quarter' needs the front classifier: "
                             "canonical_yaw true and quarter_train.steps > 0 (a checkpoint "
                             "trained without it can use 'planes' or 'none')")
        blends_state = self.vote.blends(True) or self.vote.blends(False)
        if blends_state and self.artnet.axis_loss != "signed":
            raise ValueError(f"vote.state_weight_* (or plane_state_weight) > 0 needs "
                             f"artnet.axis_loss 'signed' (an axis "
                             f"that points the way the part opens), got "
                             f"{self.artnet.axis_loss!r}")
        if not blends_state and self.ttsa.method == "state":
            raise ValueError("ttsa.method 'state' needs vote.state_weight_* or "
                             "vote.plane_state_weight > 0 (it takes TTSA's state step alone, "
                             "which those weights make; with none TTSA would change nothing)")
        if blends_state and self.ttsa.method == "adam":
            raise ValueError("vote.state_weight_* (or plane_state_weight) > 0 needs ttsa.method "
                             "'state', 'search' or 'sign' (the 'adam' method re-votes the "
                             "motion head, which drops TTSA's state step)")
        if not 0.0 <= float(self.seg_articulation_prob) <= 1.0:
            raise ValueError(f"seg_articulation_prob must be in [0, 1], got "
                             f"{self.seg_articulation_prob!r}")

    @property
    def has_quarter(self) -> bool:
        """Whether the model has the front classifier (``quarter.py``)."""
        return bool(self.canonical_yaw) and int(self.quarter_train.steps) > 0

    def to_dict(self) -> dict:
        return _lists(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> CartConfig:
        d = dict(d)
        if isinstance(d.get("artnet"), dict) and "axis_loss" not in d["artnet"]:
            d["artnet"] = {**d["artnet"], "axis_loss": LEGACY_AXIS_LOSS}
        if isinstance(d.get("ttsa"), dict) and "method" not in d["ttsa"]:
            d["ttsa"] = {**d["ttsa"], "method": LEGACY_TTSA_METHOD}
        try:
            return _build(cls, d)
        except (TypeError, ValueError) as exc:
            raise CartbenchError(f"invalid Cart configuration: {exc}") from exc

    def with_overrides(self, overrides: dict) -> CartConfig:
        """Dotted overrides, e.g. ``{"ttsa.steps": 5, "seg_train.steps": 200}``."""
        d = self.to_dict()
        for key, value in sorted(overrides.items()):
            node = d
            *path, leaf = key.split(".")
            for p in path:
                if not isinstance(node.get(p), dict):
                    raise CartbenchError(f"unknown Cart setting {key!r}")
                node = node[p]
            if leaf not in node:
                known = ", ".join(sorted(node))
                raise CartbenchError(f"unknown Cart setting {key!r}; known: {known}")
            node[leaf] = value
        return CartConfig.from_dict(d)


def _lists(v):
    if isinstance(v, dict):
        return {k: _lists(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_lists(x) for x in v]
    return v


def _tuples(v):
    if isinstance(v, list):
        return tuple(_tuples(x) for x in v)
    return v


def _build(cls, d: dict):
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ValueError(f"unknown field(s) {', '.join(unknown)} of {cls.__name__}")
    kwargs = {}
    for name, value in d.items():
        sub = _NESTED.get((cls, name))
        kwargs[name] = _build(sub, value) if sub is not None else _tuples(value)
    return cls(**kwargs)


_NESTED = {
    (CartConfig, "segnet"): SegNetConfig,
    (CartConfig, "artnet"): ArtNetConfig,
    (CartConfig, "cluster"): ClusterConfig,
    (CartConfig, "vote"): VoteConfig,
    (CartConfig, "yaw_refine"): YawRefineConfig,
    (CartConfig, "ttsa"): TTSAConfig,
    (CartConfig, "seg_train"): StageConfig,
    (CartConfig, "art_train"): StageConfig,
    (CartConfig, "quarter"): QuarterConfig,
    (CartConfig, "quarter_train"): StageConfig,
}


def _default() -> CartConfig:
    # Sized for a 2-core CPU and the default preset (2700 training clouds of 2048 points): the
    # two stages run at once, one core each (stage_schedule "concurrent"); the sixteenth
    # session's steps (6000 and 5000, 4400 and 3400 before) took Seg-Net about 22 min after the
    # front classifier's 3, and Art-Net about 25 min; the caps keep a slower or busier machine
    # within 30 min (a cap that bites is recorded in the training log). With the nineteenth
    # session's faster sparse convolution Seg-Net's 6000 took 21.7 min on a slower machine,
    # whose Art-Net met its cap after 4932 steps (README.md "Measured: a faster sparse
    # convolution"). The front classifier trains first in Seg-Net's process, so Seg-Net's cap is
    # 4 min shorter. Its 3000 steps took 268-303 s with the other core busy, so that cap can
    # stop it a little short; 1200 left open laptops turned front to back (README.md "Measured:
    # the front classifier trained longer"). The clustering was chosen on the default preset's
    # validation split (2048 points, parts of at least 64), and so was the median motion vote:
    # README.md "Measured: clustering at inference". So was nearest_max (tenth session), and
    # TTSA by search with 0.5-degree steps and the 4 Seg-Net views (eleventh session, "Measured:
    # TTSA by search" and "Measured: Seg-Net read from four turns"), and the motion weights of
    # Seg-Net's state (twelfth session, "Motion from Seg-Net's state"), and the hinge split
    # (thirteenth session, "Measured: a part split by its hinges"), and the turn direction that
    # agrees with Seg-Net's yaw (fifteenth session, "Measured: the turn direction that agrees
    # with Seg-Net"), and the longer plan and the command thresholds (sixteenth session,
    # "Measured: a longer plan, and a command point read as static"). Art-Net reads PCA normals
    # since the twenty-first session ("Measured: normals as network input"). Since the
    # twenty-second a prismatic range comes from the object's extent, blended at 0.75, and a
    # revolute state from the part's plane where the part is flat (straight) enough, taken
    # alone (validation: "Measured: states and ranges from the geometry"). Since the
    # twenty-third TTSA is its state step alone, without the search after it ("TTSA's state
    # step"). Since the twenty-fourth a drawer's state is a quarter Seg-Net's, three quarters
    # the one its front gives ("Measured: a drawer's state from its front, within its frame").
    # Since the twenty-fifth a part whose points predict two joint types is split at the
    # command point's 16 nearest ("Measured: a part split by its joint types").
    return CartConfig(
        artnet=ArtNetConfig(normal_input=True),
        cluster=ClusterConfig(radius=0.025, min_points=48, absorb_radius=0.15, nearest_max=0.02,
                              views=4, command_thresholds=(0.4, 0.3, 0.2, 0.1)),
        vote=VoteConfig(motion="median", state_weight_revolute=0.2, state_weight_prismatic=0.75,
                        prismatic_range="extent", revolute_state="plane",
                        plane_state_weight=1.0, plane_flatness=2.0, prismatic_state="front",
                        front_state_weight=0.75, hinge_split=0.45, type_split=16),
        seg_train=StageConfig(steps=6000, batch_size=8, lr=2e-3, max_minutes=24.5),
        art_train=StageConfig(steps=5000, batch_size=8, lr=1e-3, max_minutes=28.5),
        quarter_train=StageConfig(steps=3000, batch_size=16, lr=1e-3, max_minutes=4.0),
        yaw_refine=YawRefineConfig(method="quarter", fallback="footprint", base="agree"),
        ttsa=TTSAConfig(method="state", rev_step_deg=0.5, pri_step=0.01),
        stage_schedule="concurrent",
        canonical_yaw=True,
        recipe="default",
    )


def _paper() -> CartConfig:
    # GPU scale (--device cuda): wider networks, full-width PointNet++ and many more steps.
    return CartConfig(
        segnet=SegNetConfig(voxel_size=0.01, channels=(32, 64, 96, 128, 160, 192), reps=2,
                            head_width=128),
        artnet=ArtNetConfig(
            sa_levels=((1024, 0.05, 32, (64, 64, 128)), (256, 0.1, 64, (128, 128, 256)),
                       (64, 0.2, 64, (256, 256, 512)), (None, 0.0, 0, (512, 1024))),
            fp_widths=((256, 256), (256, 256), (256, 128), (128, 128)),
            command_width=128, head_width=128),
        seg_train=StageConfig(steps=60000, batch_size=16, lr=1e-3),
        art_train=StageConfig(steps=60000, batch_size=16, lr=1e-3),
        quarter=QuarterConfig(width=64),
        quarter_train=StageConfig(steps=3000, batch_size=16, lr=1e-3),
        yaw_refine=YawRefineConfig(method="quarter"),
        canonical_yaw=True,
        recipe="paper",
    )


def _tiny() -> CartConfig:
    # Tests and smoke runs: seconds, not accuracy.
    return CartConfig(
        segnet=SegNetConfig(voxel_size=0.04, channels=(8, 16, 24), reps=1, head_width=32),
        artnet=ArtNetConfig(
            sa_levels=((128, 0.2, 16, (16, 32)), (32, 0.4, 16, (32, 64)), (None, 0.0, 0, (64,))),
            fp_widths=((64,), (32,), (32, 32)), command_width=16, head_width=32),
        ttsa=TTSAConfig(steps=5, lr=1e-3),
        seg_train=StageConfig(steps=40, batch_size=4, lr=3e-3),
        art_train=StageConfig(steps=40, batch_size=4, lr=3e-3),
        recipe="tiny",
    )


RECIPES = {"default": _default, "paper": _paper, "tiny": _tiny}


def recipe(name: str) -> CartConfig:
    if name not in RECIPES:
        raise CartbenchError(f"unknown Cart recipe {name!r}; known: {', '.join(sorted(RECIPES))}")
    return RECIPES[name]()


__all__ = ["ART_BALANCE_POWERS", "ART_BALANCES", "AXIS_LOSSES", "AXIS_VOTES", "TTSA_METHODS",
           "YAW_BASES",
           "YAW_REFINES",
           "ArtNetConfig",
           "CartConfig", "ClusterConfig", "LEGACY_AXIS_LOSS", "LEGACY_TTSA_METHOD",
           "QuarterConfig", "RECIPES", "SegNetConfig", "StageConfig", "TTSAConfig",
           "MOTION_VOTES", "VoteConfig", "YawRefineConfig", "recipe", "replace"]
