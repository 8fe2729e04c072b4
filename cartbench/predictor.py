"""The one interface every cartbench method implements, and the method registry.

A method is a subclass of :class:`Predictor`. It sees each sample through an
:class:`InputSample` (the cloud and the commands, no labels; the after-cloud only for
``input_kind = "pair"``) and answers with a :class:`SamplePredictionOut` per sample. The
harness (:mod:`cartbench.harness`) reads the data file, builds the input views, seeds, batches,
times and writes the prediction file; a method never opens a data file to predict.

Frames and units are the data format's (``cartbench/data/README.md``): sample frame (on the
``canonical`` track the object frame itself, z up and front -x; on the ``rotated`` track the
object frame turned by an unknown yaw about +z), lengths in D (rest bounding-box diagonal),
angles in radians, states normalised to [0, 1], state node ``T_k`` at ``s = k / (K - 1)``.

Registry (:mod:`cartbench.methods`): defining a subclass with a ``name`` registers it
(``register=False`` in the class statement opts out); built-in methods are a table of import
paths resolved on first use, outside packages add theirs through the ``cartbench.methods``
entry-point group, and ``--method pkg.module:Class`` names any class directly.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from cartbench.errors import CartbenchError
from cartbench.methods import MethodInfo, available_methods, get_method, info_of, method_names
from cartbench.tracks import DEFAULT_TRACK

if TYPE_CHECKING:  # pragma: no cover - typing only
    from cartbench.data.sample import Command, SampleLabels
    from cartbench.harness.train import TrainRun
    from cartbench.predictions.writer import CommandPrediction

INPUT_KINDS: tuple[str, ...] = ("single", "pair")


class PredictorDefinitionError(TypeError):
    """A :class:`Predictor` subclass is missing a required piece (raised at definition)."""


@dataclass(frozen=True)
class InputCommand:
    """One command as a method sees it: the point naming the part and the target node.

    ``point_index`` indexes ``InputSample.points``; ``point`` (3,) is that point (D, sample
    frame); ``target_node`` is k in 0..K-1 and ``target_state`` = k / (K - 1).
    """

    point_index: int
    point: np.ndarray
    target_node: int
    target_state: float


@dataclass(frozen=True)
class InputSample:
    """What a method receives for one sample.

    ``points`` (N, 3) float32, D, sample frame. ``after_points`` (N, 3) only for pair-input
    methods (None otherwise). ``labels`` and ``truth_commands`` (the data's
    :class:`~cartbench.data.sample.SampleLabels` and labelled commands) only for methods with
    ``needs_labels = True`` run behind ``--allow-labels`` (oracles); None otherwise.
    ``row`` is the sample's row in the data file and ``seed`` the run's seed: use
    :meth:`rng` for per-sample randomness, which does not depend on batching or resuming.
    ``track`` is the data's track (:mod:`cartbench.tracks`).
    """

    sample_id: str
    category: str
    points: np.ndarray
    commands: tuple[InputCommand, ...]
    K: int
    row: int
    seed: int
    after_points: np.ndarray | None = None
    labels: SampleLabels | None = None
    truth_commands: tuple[Command, ...] | None = None
    track: str = DEFAULT_TRACK

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    def rng(self) -> np.random.Generator:
        """A generator seeded from (run seed, sample row): same draws however the run is cut."""
        return np.random.default_rng([int(self.seed), int(self.row)])


@dataclass
class SamplePredictionOut:
    """A method's answer for one sample.

    ``point_part`` (N,) integer: 0 = static, any positive id = one movable part;
    ``commands``: one :class:`~cartbench.predictions.writer.CommandPrediction` per input
    command, in the input's order (joint type, axis (3,), pivot (3,) or None for prismatic,
    signed motion in rad or D about/along the axis that takes the part to the target node);
    ``part_confidence``: optional {predicted part id: score} for dataset-level AP (1.0 each when
    absent); ``manipulated_points``: optional (N, 3) cloud after the motion.
    """

    point_part: np.ndarray
    commands: list[CommandPrediction]
    part_confidence: dict[int, float] | None = None
    manipulated_points: np.ndarray | None = None


def _overrides(cls: type, name: str) -> bool:
    """Whether ``cls`` (or a base below :class:`Predictor`) defines ``name`` itself."""
    for klass in cls.__mro__:
        if klass is Predictor:
            return False
        if name in klass.__dict__:
            return True
    return False


def _check_description(cls: type[Predictor], where: str) -> None:
    """``name``, ``summary`` (one line) and ``input_kind`` of a subclass being defined."""
    for attr in ("name", "summary", "input_kind"):
        value = getattr(cls, attr, None)
        if not isinstance(value, str) or not value.strip():
            raise PredictorDefinitionError(
                f"{where}: expected class attribute {attr!r} (a non-empty str), got "
                f"{value!r}; every Predictor subclass defines name, summary and input_kind"
            )
    if cls.input_kind not in INPUT_KINDS:
        raise PredictorDefinitionError(
            f"{where}: expected input_kind in {INPUT_KINDS}, got {cls.input_kind!r}"
        )
    if "\n" in cls.summary:
        raise PredictorDefinitionError(f"{where}: expected a one-line summary, got a newline")


def _check_implementation(cls: type[Predictor], where: str) -> None:
    """A prediction method, a dict ``default_config``, and fit/save/load when trainable."""
    if not (_overrides(cls, "predict") or _overrides(cls, "predict_batch")):
        raise PredictorDefinitionError(
            f"{where}: expected an implementation of predict(sample) or "
            f"predict_batch(samples), got neither"
        )
    if not isinstance(cls.default_config, dict):
        raise PredictorDefinitionError(f"{where}: expected default_config to be a dict")
    if cls.trainable:
        missing = [m for m in ("fit", "save", "load") if not _overrides(cls, m)]
        if missing:
            raise PredictorDefinitionError(
                f"{where}: trainable = True needs {', '.join(missing)}(); got no "
                f"implementation of {', '.join(missing)}"
            )


class Predictor:
    """Base class of every method (LeRobot-style: class attributes describe it).

    A subclass must define:

    - ``name`` (str): the registry key, e.g. ``"geometric"``;
    - ``summary`` (str): one line for ``cartbench methods``;
    - ``input_kind``: ``"single"`` (the cloud only) or ``"pair"`` (also ``after_points``);
    - :meth:`predict` (one sample) or :meth:`predict_batch` (a list).

    Optional: ``needs_labels = True`` (oracles; run only behind ``--allow-labels``),
    ``default_config`` (the settings a user may change with ``--set key=value``),
    ``trainable = True`` with :meth:`fit`, :meth:`save` and :meth:`load`, ``demo_recipe`` (the
    ``cartbench train`` keyword arguments that let ``cartbench demo`` train it in its budget),
    ``data_parallel = True`` when its ``fit`` averages gradients over a process group
    (``cartbench train --nproc N``; :mod:`cartbench.harness.distributed`).
    A subclass missing a required piece raises :class:`PredictorDefinitionError` when defined.
    """

    name: ClassVar[str]
    summary: ClassVar[str]
    input_kind: ClassVar[str]
    needs_labels: ClassVar[bool] = False
    trainable: ClassVar[bool] = False
    data_parallel: ClassVar[bool] = False
    default_config: ClassVar[dict[str, Any]] = {}
    demo_recipe: ClassVar[dict[str, Any] | None] = None
    #: A method that runs on another method's checkpoints (an ablation such as cart-no-ttsa on
    #: cart's): the name of that method. Its own ``default_config`` entries that differ from the
    #: other method's override the checkpoint's settings.
    checkpoint_of: ClassVar[str | None] = None

    def __init_subclass__(cls, register: bool = True, abstract: bool = False, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if abstract:
            return
        where = f"{cls.__module__}.{cls.__qualname__}"
        _check_description(cls, where)
        _check_implementation(cls, where)
        if register:
            _register(cls)

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        unknown = sorted(set(config or {}) - set(self.default_config))
        if unknown:
            known = ", ".join(sorted(self.default_config)) or "none"
            raise CartbenchError(
                f"method {self.name!r}: unknown setting(s) {', '.join(unknown)}; known: {known}"
            )
        self.config: dict[str, Any] = {**self.default_config, **(config or {})}
        #: Set by the harness before predicting or fitting: "cpu" or "cuda[:i]".
        self.device: str = "cpu"

    # ---- prediction -------------------------------------------------------------------------
    def predict(self, sample: InputSample) -> SamplePredictionOut:
        """Answer one sample (implement this or :meth:`predict_batch`)."""
        raise NotImplementedError

    def predict_batch(self, samples: Sequence[InputSample]) -> list[SamplePredictionOut]:
        """Answer a batch, one output per sample in order (default: :meth:`predict` each)."""
        return [self.predict(s) for s in samples]

    def settings(self) -> dict[str, Any]:
        """Everything that decides this method's answers, recorded in the prediction file."""
        return dict(self.config)

    # ---- learning ---------------------------------------------------------------------------
    def fit(self, train_path: Path, val_path: Path | None, run: TrainRun) -> None:
        """Train on ``train_path`` (validate on ``val_path``). ``run`` (see
        :class:`cartbench.harness.train.TrainRun`) carries epochs, device, seed, the resume
        point, a progress bar, the CSV log and checkpointing."""
        raise CartbenchError(f"method {self.name!r} does not learn; there is nothing to train")

    def save(self, path: Path) -> None:
        """Write the learned state into the (existing, empty) folder ``path``."""
        raise CartbenchError(f"method {self.name!r} has no learned state to save")

    def load(self, path: Path) -> None:
        """Read the state :meth:`save` wrote into ``path``."""
        raise CartbenchError(f"method {self.name!r} has no learned state to load")


# ---- registry (cartbench/methods.py) ------------------------------------------------------------
def _register(cls: type[Predictor]) -> None:
    from cartbench.methods import register

    register(cls)


def create(name: str | type[Predictor], config: dict[str, Any] | None = None) -> Predictor:
    """An instance of the method ``name`` (a ``--method`` value, or a class) with ``config``
    over its defaults."""
    cls = get_method(name) if isinstance(name, str) else name
    return cls(config)


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """``["tilt_deg=5", "mode=\"x\""]`` -> dict; values are JSON when they parse, else str."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CartbenchError(f"expected --set KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


__all__ = [
    "INPUT_KINDS",
    "InputCommand",
    "InputSample",
    "MethodInfo",
    "Predictor",
    "PredictorDefinitionError",
    "SamplePredictionOut",
    "available_methods",
    "create",
    "get_method",
    "info_of",
    "method_names",
    "parse_settings",
]
