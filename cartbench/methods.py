"""The method registry: every name ``--method`` accepts, and where its class lives.

Three sources, looked up in this order by :func:`get_method`:

1. ``"pkg.module:Class"``: a :class:`~cartbench.predictor.Predictor` subclass given by its
   import path (any installed or ``PYTHONPATH`` module), imported on use;
2. the built-in table :data:`BUILTIN_METHODS`: each line names a class by its import path as a
   string, with what ``cartbench methods`` prints, so listing them imports no model code; the
   class is imported with :mod:`importlib` on first use and checked against its line;
3. the ``cartbench.methods`` entry-point group of installed distributions (a method author's
   own package), entry point name = the method's ``name``::

       [project.entry-points."cartbench.methods"]
       my-method = "my_package.method:MyMethod"

Classes defined in a running process (a ``Predictor`` subclass with a ``name``) register
themselves too (:func:`register`, called from ``Predictor.__init_subclass__``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from importlib import metadata
from typing import TYPE_CHECKING, Any

from cartbench.errors import CartbenchError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from cartbench.predictor import Predictor

#: The entry-point group outside packages declare their methods in.
ENTRY_POINT_GROUP = "cartbench.methods"


@dataclass(frozen=True)
class MethodInfo:
    """What ``cartbench methods`` shows about a method; ``source`` is where it came from
    (``builtin``, ``entry-point <distribution>`` or ``registered``)."""

    name: str
    target: str
    input_kind: str
    summary: str
    trainable: bool = False
    needs_labels: bool = False
    source: str = field(default="builtin", compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "input_kind": self.input_kind,
            "trainable": self.trainable,
            "needs_labels": self.needs_labels,
            "summary": self.summary,
            "target": self.target,
            "source": self.source,
        }


_TABLE: tuple[MethodInfo, ...] = (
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

#: name -> MethodInfo of the built-in methods, in the order ``cartbench methods`` lists them.
BUILTIN_METHODS: dict[str, MethodInfo] = {m.name: m for m in _TABLE}

_REGISTERED: dict[str, type[Predictor]] = {}


def target_of(cls: type) -> str:
    """``"module:QualName"`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def info_of(cls: type[Predictor], source: str = "registered") -> MethodInfo:
    return MethodInfo(
        cls.name, target_of(cls), cls.input_kind, cls.summary, bool(cls.trainable),
        bool(cls.needs_labels), source=source,
    )


def register(cls: type[Predictor]) -> None:
    """Record ``cls`` under its ``name``; a name that is a built-in's (other than the built-in
    class itself) or another class's is refused (:class:`PredictorDefinitionError`)."""
    from cartbench.predictor import PredictorDefinitionError

    builtin = BUILTIN_METHODS.get(cls.name)
    if builtin is not None and builtin.target != target_of(cls):
        raise PredictorDefinitionError(
            f"{target_of(cls)}: method name {cls.name!r} is a built-in method ({builtin.target})"
        )
    old = _REGISTERED.get(cls.name)
    if old is not None and target_of(old) != target_of(cls):
        raise PredictorDefinitionError(
            f"{target_of(cls)}: method name {cls.name!r} is already taken by {target_of(old)}"
        )
    _REGISTERED[cls.name] = cls


def is_import_path(spec: str) -> bool:
    """Whether ``spec`` is a ``"pkg.module:Class"`` import path rather than a method name."""
    return ":" in spec


def import_target(target: str, what: str) -> type[Predictor]:
    """The :class:`~cartbench.predictor.Predictor` subclass at ``"pkg.module:Class"``;
    ``what`` names the source in errors (e.g. ``"--method"``)."""
    from cartbench.predictor import Predictor, PredictorDefinitionError

    module_name, sep, qualname = target.partition(":")
    if not sep or not module_name.strip() or not qualname.strip():
        raise CartbenchError(
            f"{what}: expected an import path 'pkg.module:Class', got {target!r}"
        )
    try:
        module = importlib.import_module(module_name)
    except PredictorDefinitionError as exc:
        raise CartbenchError(f"{what}: {target!r}: {exc}") from exc
    except ImportError as exc:
        raise CartbenchError(
            f"{what}: cannot import module {module_name!r} of {target!r}: {exc}"
        ) from exc
    obj: Any = module
    for part in qualname.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise CartbenchError(
                f"{what}: expected a class {qualname!r} in module {module_name!r}, got no "
                f"attribute {part!r}"
            ) from None
    if not (isinstance(obj, type) and issubclass(obj, Predictor)):
        raise CartbenchError(
            f"{what}: expected {target!r} to be a cartbench.predictor.Predictor subclass, got "
            f"{type(obj).__name__} {obj!r}"
        )
    return obj


def _entry_points() -> dict[str, metadata.EntryPoint]:
    """Entry points of the ``cartbench.methods`` group, by name (the first of a repeated name,
    in the order importlib.metadata finds distributions, i.e. ``sys.path`` order)."""
    out: dict[str, metadata.EntryPoint] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep)
    return out


def _dist_name(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return dist.name if dist is not None else "unknown distribution"


def _load_entry_point(ep: metadata.EntryPoint) -> type[Predictor]:
    what = f"entry point {ep.name!r} ({ENTRY_POINT_GROUP}, {_dist_name(ep)})"
    cls = import_target(ep.value, what)
    if cls.name != ep.name:
        raise CartbenchError(
            f"{what}: expected the class {ep.value} to have name {ep.name!r}, got {cls.name!r}"
        )
    return cls


def _check_builtin(info: MethodInfo, cls: type[Predictor]) -> None:
    got = info_of(cls)
    for attr in ("name", "input_kind", "summary", "trainable", "needs_labels"):
        if getattr(got, attr) != getattr(info, attr):
            raise CartbenchError(
                f"built-in method {info.name!r}: cartbench/methods.py says {attr} = "
                f"{getattr(info, attr)!r}, but {info.target} has {getattr(got, attr)!r}"
            )


def get_method(spec: str) -> type[Predictor]:
    """The class a ``--method`` value names: ``"pkg.module:Class"``, a registered or built-in
    name, or an entry point of the ``cartbench.methods`` group (imported on first use)."""
    if not isinstance(spec, str) or not spec.strip():
        raise CartbenchError(f"expected a method name or 'pkg.module:Class', got {spec!r}")
    if is_import_path(spec):
        return import_target(spec, f"--method {spec}")
    if spec in _REGISTERED:
        return _REGISTERED[spec]
    builtin = BUILTIN_METHODS.get(spec)
    if builtin is not None:
        cls = import_target(builtin.target, f"built-in method {spec!r}")
        _check_builtin(builtin, cls)
        return cls
    ep = _entry_points().get(spec)
    if ep is not None:
        return _load_entry_point(ep)
    raise CartbenchError(
        f"unknown method {spec!r}; known methods: {', '.join(method_names())} "
        f"(`cartbench methods` lists them; an outside class runs as --method pkg.module:Class)"
    )


def entry_point_methods() -> tuple[list[MethodInfo], list[str]]:
    """Methods of the ``cartbench.methods`` group (each class imported to read its summary)
    and one line per entry point that could not be loaded."""
    found, problems = [], []
    for name, ep in _entry_points().items():
        if name in BUILTIN_METHODS:
            problems.append(f"entry point {name!r} ({_dist_name(ep)}) is ignored: {name!r} is "
                            "a built-in method")
            continue
        try:
            cls = _load_entry_point(ep)
        except CartbenchError as exc:
            problems.append(str(exc))
            continue
        found.append(info_of(cls, source=f"entry-point {_dist_name(ep)}"))
    return found, problems


def available_methods(*, entry_points: bool = False) -> list[MethodInfo]:
    """Built-in methods (nothing imported), then classes registered in this process, then (with
    ``entry_points``) the loadable methods of the ``cartbench.methods`` group."""
    out = dict(BUILTIN_METHODS)
    for name in sorted(_REGISTERED):
        out.setdefault(name, info_of(_REGISTERED[name]))
    if entry_points:
        for info in entry_point_methods()[0]:
            out.setdefault(info.name, info)
    return list(out.values())


def method_names() -> list[str]:
    """Built-in and registered names, then the names the entry-point group declares."""
    names = [m.name for m in available_methods()]
    return names + [n for n in _entry_points() if n not in names]


__all__ = [
    "BUILTIN_METHODS",
    "ENTRY_POINT_GROUP",
    "MethodInfo",
    "available_methods",
    "entry_point_methods",
    "get_method",
    "import_target",
    "info_of",
    "is_import_path",
    "method_names",
    "register",
    "target_of",
]
