"""Cart's settings and its training recipes (README.md in this folder: one row per setting).

All lengths are in D (the rest bounding-box diagonal), angles in radians. A recipe is a complete
:class:`CartConfig`; ``recipe(name)`` returns a fresh copy and ``CartConfig.from_dict`` /
``to_dict`` round-trip it through JSON (checkpoints store it). Each setting names the paper
section it comes from; values the paper does not give are marked as this benchmark's choice.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

from cartbench.errors import CartbenchError


def _positive(key: str, value: object, integer: bool = False) -> None:
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok or not value > 0:
        kind = "a whole number" if integer else "a number"
        raise ValueError(f"{key} must be {kind} > 0, got {value!r}")


@dataclass(frozen=True)
class SegNetConfig:
    """Seg-Net (Sec. 4.1): a sparse 3D U-Net over voxels of ``voxel_size`` D, one level per
    entry of ``channels`` with ``reps`` convolution blocks each, and three MLP heads (class,
    state, offset) with one hidden layer of ``head_width``. The paper gives no sizes; these
    are this benchmark's (sized for a CPU in the ``default`` recipe)."""

    voxel_size: float = 0.02
    channels: tuple[int, ...] = (16, 32, 48, 64, 96)
    reps: int = 1
    head_width: int = 64

    def __post_init__(self) -> None:
        _positive("segnet.voxel_size", self.voxel_size)
        _positive("segnet.reps", self.reps, integer=True)
        _positive("segnet.head_width", self.head_width, integer=True)
        if not self.channels or not all(isinstance(c, int) and c > 0 for c in self.channels):
            raise ValueError(f"segnet.channels must be positive widths, got {self.channels!r}")


@dataclass(frozen=True)
class ArtNetConfig:
    """Art-Net (Sec. 4.2): PointNet++ SSG set-abstraction levels ``(npoint, radius, nsample,
    mlp)`` (``npoint`` None: the global level) and feature-propagation widths; the command
    MLP's width ``command_width`` (``d`` of the command feature ``h_j``); the hidden width of
    the Eq. (3) heads. The paper gives no sizes; these are this benchmark's."""

    sa_levels: tuple[tuple, ...] = (
        (512, 0.08, 16, (32, 32, 64)),
        (128, 0.2, 16, (64, 64, 128)),
        (None, 0.0, 0, (128, 256)),
    )
    fp_widths: tuple[tuple[int, ...], ...] = ((128, 128), (128, 64), (64, 64))
    command_width: int = 64
    head_width: int = 64

    def __post_init__(self) -> None:
        _positive("artnet.command_width", self.command_width, integer=True)
        _positive("artnet.head_width", self.head_width, integer=True)


@dataclass(frozen=True)
class ClusterConfig:
    """Part clustering (Sec. 4.1): breadth-first search over the offset-shifted movable points
    with neighbours within ``radius`` D (the paper's ``r``); clusters of fewer than
    ``min_points`` points are returned to the static part (a departure: the paper keeps every
    cluster, and single stray points then become parts of their own)."""

    radius: float = 0.025
    min_points: int = 48

    def __post_init__(self) -> None:
        _positive("cluster.radius", self.radius)
        _positive("cluster.min_points", self.min_points, integer=True)


@dataclass(frozen=True)
class TTSAConfig:
    """Test-time State Adaptation (Sec. 4.3, Eq. 6): ``steps`` Adam steps of learning rate
    ``lr`` on a per-sample copy of Art-Net's motion decoder. 0 steps leaves Art-Net's motion
    as it is (what ``cart-no-ttsa`` does whatever the steps). The defaults were chosen on the
    ``default`` preset's validation split (README.md, Results); Adam's step moves every weight
    of the decoder by about ``lr``, so rates of 1e-3 and above overshoot."""

    steps: int = 5
    lr: float = 3e-5

    def __post_init__(self) -> None:
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 0:
            raise ValueError(f"ttsa.steps must be a whole number >= 0, got {self.steps!r}")
        _positive("ttsa.lr", self.lr)


@dataclass(frozen=True)
class StageConfig:
    """One training stage (Sec. 4, this benchmark's schedule; the paper gives none):
    ``steps`` Adam steps of ``batch_size`` clouds, learning rate ``lr`` decayed by a cosine
    to 5 % over the steps. The steps alone decide when the stage ends."""

    steps: int = 1000
    batch_size: int = 8
    lr: float = 1e-3

    def __post_init__(self) -> None:
        _positive("*_train.steps", self.steps, integer=True)
        _positive("*_train.batch_size", self.batch_size, integer=True)
        _positive("*_train.lr", self.lr)


@dataclass(frozen=True)
class CartConfig:
    """The whole method: the two networks, clustering, TTSA and the two training stages
    (Seg-Net first, then Art-Net on the frozen Seg-Net's parts, Sec. 4).

    ``yaw_augment_deg`` (a departure, 0 = off, the paper's): each training cloud is turned
    about +z by a random angle in ``[-yaw_augment_deg, yaw_augment_deg]`` degrees, for
    training on the ``rotated`` track. ``warn_minutes`` (0 = never): training that takes
    longer than this many minutes warns that the recipe overran its budget on this machine;
    it never stops a stage, so the same config and seed give the same weights anywhere.
    """

    segnet: SegNetConfig = field(default_factory=SegNetConfig)
    artnet: ArtNetConfig = field(default_factory=ArtNetConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    ttsa: TTSAConfig = field(default_factory=TTSAConfig)
    seg_train: StageConfig = field(default_factory=StageConfig)
    art_train: StageConfig = field(default_factory=StageConfig)
    yaw_augment_deg: float = 0.0
    warn_minutes: float = 0.0
    seed: int = 0
    recipe: str = "custom"

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.yaw_augment_deg) <= 180.0:
            raise ValueError(f"yaw_augment_deg must be in [0, 180] degrees, got "
                             f"{self.yaw_augment_deg!r}")
        if not float(self.warn_minutes) >= 0.0:
            raise ValueError(f"warn_minutes must be >= 0 (0 = never), got "
                             f"{self.warn_minutes!r}")

    def to_dict(self) -> dict:
        return _lists(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> CartConfig:
        try:
            return _build(cls, dict(d))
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
        if sub is not None and not isinstance(value, dict):
            raise ValueError(f"{cls.__name__}.{name} must be an object, got {value!r}")
        kwargs[name] = _build(sub, value) if sub is not None else _tuples(value)
    return cls(**kwargs)


_NESTED = {
    (CartConfig, "segnet"): SegNetConfig,
    (CartConfig, "artnet"): ArtNetConfig,
    (CartConfig, "cluster"): ClusterConfig,
    (CartConfig, "ttsa"): TTSAConfig,
    (CartConfig, "seg_train"): StageConfig,
    (CartConfig, "art_train"): StageConfig,
}


def _default() -> CartConfig:
    # One CPU thread, the two stages in turn, on the default preset (2700 clouds of 2048
    # points): README.md gives the measured per-step times and the whole run's wall time.
    return CartConfig(
        seg_train=StageConfig(steps=1500, batch_size=8, lr=2e-3),
        art_train=StageConfig(steps=1200, batch_size=8, lr=1e-3),
        warn_minutes=30.0,
        recipe="default",
    )


def _demo() -> CartConfig:
    # `cartbench demo`: the default networks, fewer steps, on the demo preset (720 training
    # clouds of 1024 points); README.md gives what it reaches there and its wall time.
    base = _default()
    return replace(base, seg_train=replace(base.seg_train, steps=800),
                   art_train=replace(base.art_train, steps=400), warn_minutes=15.0,
                   recipe="demo")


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
        recipe="paper",
    )


def _tiny() -> CartConfig:
    # Tests and smoke runs: seconds, not accuracy.
    return CartConfig(
        segnet=SegNetConfig(voxel_size=0.04, channels=(8, 16, 24), reps=1, head_width=32),
        artnet=ArtNetConfig(
            sa_levels=((128, 0.2, 16, (16, 32)), (32, 0.4, 16, (32, 64)), (None, 0.0, 0, (64,))),
            fp_widths=((64,), (32,), (32, 32)), command_width=16, head_width=32),
        cluster=ClusterConfig(radius=0.03, min_points=16),
        ttsa=TTSAConfig(steps=3, lr=1e-3),
        seg_train=StageConfig(steps=40, batch_size=4, lr=3e-3),
        art_train=StageConfig(steps=40, batch_size=4, lr=3e-3),
        recipe="tiny",
    )


RECIPES = {"default": _default, "demo": _demo, "paper": _paper, "tiny": _tiny}


def recipe(name: str) -> CartConfig:
    if name not in RECIPES:
        raise CartbenchError(f"unknown Cart recipe {name!r}; known: {', '.join(sorted(RECIPES))}")
    return RECIPES[name]()


__all__ = ["ArtNetConfig", "CartConfig", "ClusterConfig", "RECIPES", "SegNetConfig",
           "StageConfig", "TTSAConfig", "recipe", "replace"]
