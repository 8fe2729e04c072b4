"""A board's hidden test split: labels no team can rebuild, public files that name no object.

:func:`build_hidden_split` takes a ``full`` test file (inputs, labels, after-clouds) generated
with a secret sample seed and writes four files:

- ``private/labels_single.h5`` and ``private/labels_pair.h5`` (kind ``private``): the labels,
  without and with the after-cloud; each shares its fingerprint with one public file.
- ``public/test_public_single.h5`` (kind ``public``, no ``after_points``): what a single-input
  method answers. Without the after-cloud the commanded part cannot be read off the difference
  of the two clouds.
- ``public/test_public_pair.h5`` (kind ``public``, with ``after_points``): for pair-input
  methods (Ditto-like), ranked on the same board and marked as pair input.

Every file holds the samples in one secret order under opaque ids ``s000000``, ``s000001``, ...
(the generator's ids ``<category>/<object id>/<n>`` name the object). The order comes from the
secret seed, so the same full file gives the same bytes. A full file whose sample seed is below
:data:`MIN_SECRET_SEED` (every preset's seed is 0) is refused: its labels can be rebuilt with
``cartbench generate`` by trying seeds against the public fingerprint.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartbench.errors import CartbenchError

#: Smallest sample seed accepted for a board's split; seeds drawn by ``leaderboard init`` are
#: uniform in [2**62, 2**63).
MIN_SECRET_SEED = 2**31
INPUT_KINDS = ("single", "pair")
PUBLIC_NAMES = {"single": "test_public_single.h5", "pair": "test_public_pair.h5"}
LABEL_NAMES = {"single": "labels_single.h5", "pair": "labels_pair.h5"}
#: Generator settings a public file withholds (the same list as ``cartbench generate``'s public
#: files): with them anyone could regenerate the labels.
WITHHELD_IN_PUBLIC = ("seed", "split_seed", "library_seed", "source_root")
#: Separates the order's random stream from the generator's streams of the same seed.
ORDER_TAG = 0x0B0A4D
HOW_TO_MAKE = (
    "let the board generate its own: `cartbench leaderboard init --board DIR --preset default` "
    "(draws a secret seed), or generate the test split with a secret seed: `cartbench generate "
    "--preset default --seed $(python3 -c 'import secrets; print(2**62 + secrets.randbits(62))') "
    "--out DIR` and keep DIR private"
)


@dataclass(frozen=True)
class BoardFiles:
    """A board's test split as it is served: per input kind (``single``, ``pair``) the public
    file's fingerprint, the private labels file (same fingerprint) and the public file teams
    predict on; the samples and the track every scored row answered."""

    fingerprints: dict[str, str]
    labels: dict[str, Path]
    public: dict[str, Path]
    num_samples: int
    track: str


@dataclass(frozen=True)
class HiddenSplit(BoardFiles):
    """What a board records about its split when it is built: its files, K and N."""

    K: int
    num_points: int


def secret_seed_of(path: Path, info) -> int:
    """The sample seed recorded in a full test file; refuses a guessable or withheld one."""
    seed = info.generator_config.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < MIN_SECRET_SEED:
        shown = "none" if seed is None else repr(seed)
        raise CartbenchError(
            f"{path.name}: expected a test split generated with a secret sample seed (generator "
            f"setting seed >= 2**31, drawn at random), got seed {shown}: with a preset's public "
            f"seed anyone rebuilds the labels with `cartbench generate`; {HOW_TO_MAKE}"
        )
    return seed


def _check_full(path: Path):
    from cartbench.data import open_split
    from cartbench.data.check import check_split

    if not path.is_file():
        raise CartbenchError(f"{path}: expected the board's full test split file, got no such file")
    with open_split(path) as d:
        info = d.info
        check_split(d)
    if info.kind != "full" or info.split != "test" or not info.has_after:
        raise CartbenchError(
            f"{path.name}: expected a full test split with after-clouds (kind 'full', split "
            f"'test', has_after) such as `cartbench generate`'s test.h5, got kind {info.kind!r}, "
            f"split {info.split!r}, has_after {info.has_after}"
        )
    return info


def _private_file(path: Path) -> None:
    os.chmod(path, 0o600)


def make_private_dir(path: Path) -> None:
    """``path`` (and its parents) made, readable by the owner only (0700)."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(path, 0o700)


def _sample_view(base, sample_id: str, input_kind: str, kind: str):
    """A copy of ``base`` renamed ``sample_id`` as one board file holds it: without the
    after-cloud for single input, without labels, meta and the commands' answers when public."""
    s = copy.deepcopy(base)
    s.sample_id = sample_id
    if input_kind == "single":
        s.after_points = None
        if s.labels is not None:
            s.labels.after_point_part = None
    if kind == "public":
        s.labels = None
        s.meta = {}
        for c in s.commands:
            c.part_id = c.motion = c.joint_type = c.axis = c.pivot = None
    return s


def _close_all(writers: dict, targets: dict) -> dict:
    """Close every writer (its file made private) and check each input kind's labels and
    public file share one fingerprint; returns (what, input kind) -> fingerprint."""
    fingerprints = {}
    for key, w in writers.items():
        fingerprints[key] = w.fingerprint
        w.close()
        _private_file(targets[key][0])
    for kind in INPUT_KINDS:
        if fingerprints[("labels", kind)] != fingerprints[("public", kind)]:
            raise CartbenchError(
                f"hidden split: expected the {kind}-input labels and public file to share one "
                f"fingerprint, got {fingerprints[('labels', kind)]} and "
                f"{fingerprints[('public', kind)]}"
            )
    return fingerprints


def build_hidden_split(full: str | os.PathLike, board_dir: Path) -> HiddenSplit:
    """Write the board's private labels and public files from ``full`` (see the module doc)."""
    from cartbench.data import open_split
    from cartbench.data.writer import SplitWriter

    full = Path(full)
    info = _check_full(full)
    seed = secret_seed_of(full, info)
    private_dir = board_dir / "private"
    public_dir = board_dir / "public"
    for d in (private_dir, public_dir):
        make_private_dir(d)
    public_config = dict(info.generator_config)
    for key in WITHHELD_IN_PUBLIC:
        public_config[key] = "withheld"
    order = np.random.default_rng(np.random.SeedSequence([ORDER_TAG, seed])).permutation(
        info.num_samples
    )
    common = {"split": "test", "K": info.K, "num_points": info.num_points, "track": info.track,
              "generator_id": info.generator_id}  # fmt: skip
    targets = {
        ("labels", "single"): (private_dir / LABEL_NAMES["single"], "private", False),
        ("labels", "pair"): (private_dir / LABEL_NAMES["pair"], "private", True),
        ("public", "single"): (public_dir / PUBLIC_NAMES["single"], "public", False),
        ("public", "pair"): (public_dir / PUBLIC_NAMES["pair"], "public", True),
    }
    writers = {
        key: SplitWriter(
            path, kind=kind, has_after=after,
            generator_config=public_config if kind == "public" else info.generator_config,
            **common,
        )  # fmt: skip
        for key, (path, kind, after) in targets.items()
    }
    try:
        with open_split(full) as d:
            for new_index, row in enumerate(order):
                base = d.sample(int(row))
                for (what, input_kind), (_p, kind, _a) in targets.items():
                    writers[(what, input_kind)].add(
                        _sample_view(base, f"s{new_index:06d}", input_kind, kind))
    except BaseException:
        for w in writers.values():
            w.abort()
        raise
    fingerprints = _close_all(writers, targets)
    return HiddenSplit(
        fingerprints={k: fingerprints[("public", k)] for k in INPUT_KINDS},
        labels={k: targets[("labels", k)][0] for k in INPUT_KINDS},
        public={k: targets[("public", k)][0] for k in INPUT_KINDS},
        num_samples=info.num_samples,
        track=info.track,
        K=info.K,
        num_points=info.num_points,
    )
