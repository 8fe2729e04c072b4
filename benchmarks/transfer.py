"""Transfer from the built-in library to real objects: one method, two test splits, one table.

Usage (``--real-root`` has no default: without it the script refuses)::

    .venv/bin/python benchmarks/transfer.py --real-root ../shared/partnet-mobility-dev \\
        --out runs/transfer [--method cart | --checkpoint RUN_DIR] [--recipe default] \\
        [--preset default] [--track canonical] [--categories C ...] \\
        [--exclude ID ... | --only ID ...] [--real-samples N] [--device cpu] [--workers 2]

Steps, each resumable (a rerun reuses finished data, training, predictions):

1. the built-in preset's splits into ``OUT/builtin/data`` (``cartbench generate`` with the preset);
2. a test split from the real objects into ``OUT/real/data`` (``OUT/real-exclude-<h>/data`` or
   ``OUT/real-only-<h>/data`` for a selection, ``h`` naming it), generated the same way (the same
   preset: points, K, camera, track, samples per category) from every selected object of the
   preset's categories present in ``--real-root`` (all of them go to test);
3. the method trained on the built-in train split with ``--recipe`` into ``OUT/runs/<method>``
   (or the trained ``--checkpoint`` given; nothing for a method that does not learn);
4. predictions on both public test files, scored against their private labels
   (``OUT/builtin/reports/<method>.json``, ``OUT/real.../reports/<method>.json``);
5. the table (printed, and written to ``transfer.md`` and ``transfer.json`` in the real data
   set's folder): the Avg columns of the paper's Tables 1-2 on the built-in test split and on
   the real objects, with their ratio (real / built-in) and, for mAP, their difference in
   points; then one row per real object (samples, commands, joint type accuracy %, axis
   direction deg, axis position D, revolute motion deg, prismatic motion D, mAP %), so that
   a miss can be traced to the objects it comes from.

Objects are selected by id (the folder name): ``--exclude`` drops them, ``--only`` keeps just
them; each takes ids or ``@FILE`` (one id per line, ``#`` comments).
``benchmarks/dev_holdout.txt`` lists the development objects held aside as a final check
(generators/library/README.md). Real objects are never copied: with a selection,
``OUT/real-.../objects/<id>/`` holds hard links to each selected object's files (so ``OUT`` must be
on their file system); without one, the real folder is read in place.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: (report key, row label, digits) of the table, from the Avg columns of Tables 1-2.
ROWS = (
    ("axis_direction_deg", "axis direction (deg)", 2),
    ("axis_position_D", "axis position (D)", 3),
    ("motion_revolute_deg", "motion revolute (deg)", 2),
    ("motion_prismatic_D", "motion prismatic (D)", 3),
    ("mAP_pct", "part mAP (%)", 1),
)
SETS = ("builtin", "real")


class TransferError(Exception):
    """Bad input to the transfer benchmark (the message says what was expected and what came)."""


@dataclass(frozen=True)
class TransferSettings:
    """Everything that decides a transfer run (lengths in D, angles in degrees)."""

    real_root: Path
    out: Path
    method: str = "cart"
    checkpoint: Path | None = None
    recipe: str = "default"
    preset: str = "default"
    track: str = "canonical"
    categories: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    only: tuple[str, ...] = ()
    #: Built-in samples per category and split (None: the preset's).
    samples: dict | None = None
    #: Real test samples per category (None: the preset's test count).
    real_samples: int | None = None
    device: str = "cpu"
    workers: int = 2
    progress: bool = True
    say: Callable[[str], None] = field(default=print, compare=False)


def read_ids(values: Sequence[str]) -> tuple[str, ...]:
    """Object ids from ``values``: each an id or ``@FILE`` (one id per line, ``#`` comments)."""
    ids: list[str] = []
    for v in values:
        if not v.startswith("@"):
            ids.append(v)
            continue
        path = Path(v[1:])
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise TransferError(f"{path}: expected a file of object ids, got {exc}") from exc
        ids += [s for s in (ln.split("#", 1)[0].strip() for ln in lines) if s]
    return tuple(dict.fromkeys(ids))


def select_objects(settings: TransferSettings, categories: Sequence[str]) -> list:
    """The index entries of the real folder in ``categories``, after ``--exclude`` / ``--only``."""
    from generators.loaders import index_root

    root = settings.real_root
    if not root.is_dir():
        raise TransferError(f"--real-root: expected a folder of PartNet-Mobility objects, got "
                            f"{root} (not a folder)")
    if settings.exclude and settings.only:
        raise TransferError("expected --exclude or --only, got both")
    index = index_root(root, source="partnet-mobility")
    known = {e.object_id for e in index.entries} | {Path(p).name for p, _ in index.skipped}
    asked = settings.exclude or settings.only
    unknown = [i for i in asked if i not in known]
    if unknown:
        raise TransferError(f"--{'exclude' if settings.exclude else 'only'}: expected object ids "
                            f"(folder names) of {root}, got unknown {', '.join(unknown)}")
    entries = [e for e in index.entries if e.category in categories]
    if settings.only:
        entries = [e for e in entries if e.object_id in settings.only]
    entries = [e for e in entries if e.object_id not in settings.exclude]
    if not entries:
        raise TransferError(f"{root}: expected loadable objects of categories "
                            f"{', '.join(categories)} after the selection, got none")
    return entries


def link_objects(entries: Sequence, folder: Path) -> Path:
    """``folder/<id>/`` for each entry: the object's files as hard links (the same files, not
    copies; loaders refuse meshes that resolve outside an object's folder, so symbolic links
    would not do). ``folder`` must be on the real objects' file system."""
    if folder.exists():
        shutil.rmtree(folder)
    for e in sorted(entries, key=lambda e: e.object_id):
        src = Path(e.path)
        for path in sorted(p for p in src.rglob("*") if p.is_file()):
            dst = folder / e.object_id / path.relative_to(src)
            dst.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(path, dst)
            except OSError as exc:
                shutil.rmtree(folder, ignore_errors=True)
                raise TransferError(
                    f"--exclude/--only: expected --out on the file system of --real-root to "
                    f"link the selected objects' files, got {exc}") from exc
    return folder


def builtin_config(settings: TransferSettings):
    """The built-in preset's configuration, on the requested track and categories."""
    from generators.config import preset

    base = preset(settings.preset).replace(track=settings.track)
    if settings.categories:
        base = base.replace(categories=tuple(settings.categories))
    if settings.samples is not None:
        base = base.replace(samples=dict(settings.samples))
    return base


def real_config(settings: TransferSettings, base, entries: Sequence, root: Path):
    """The real test split's configuration: ``base`` on the objects under ``root``, every one
    in test (:func:`cartbench.reproduce.transfer_config`), for the categories they cover."""
    from cartbench.reproduce import transfer_config

    real_cats = tuple(c for c in base.categories if any(e.category == c for e in entries))
    n_test = base.samples["test"] if settings.real_samples is None else settings.real_samples
    return transfer_config(root, base, categories=real_cats, test_samples=n_test)


def trained_checkpoint(settings: TransferSettings, files: dict[str, str]) -> Path | None:
    """The checkpoint the method predicts with: the one given, or one trained here."""
    from cartbench.predictor import get_method
    from cartbench.reproduce import train_missing

    method = get_method(settings.method)
    if settings.checkpoint is not None:
        return settings.checkpoint
    if not method.trainable:
        return None
    runs = settings.out / "runs"
    train_missing(files, [settings.method], settings.recipe, runs, device=settings.device,
                  progress=settings.progress, say=settings.say)
    return runs / (method.checkpoint_of or settings.method)


def real_folder(settings: TransferSettings) -> str:
    """``real``, or ``real-exclude-<h>`` / ``real-only-<h>`` for a selection (``h``: 8 hex
    digits of the SHA-256 of its sorted ids), so that another selection never reuses the data."""
    ids = settings.exclude or settings.only
    if not ids:
        return "real"
    h = hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()[:8]
    return f"real-{'exclude' if settings.exclude else 'only'}-{h}"


def score(settings: TransferSettings, root: Path, files: dict[str, str],
          checkpoint: Path | None) -> tuple[dict, dict]:
    """Predict the public test file of the data set in ``root`` and score it; returns the report
    and the per-object table (``cartbench.evaluation.tables.by_object``)."""
    from cartbench.data import open_split
    from cartbench.evaluation import build_report, evaluate, write_json
    from cartbench.evaluation.tables import by_object
    from cartbench.harness import predict

    pred = root / "predictions" / f"{settings.method}.h5"
    r = predict(settings.method, files["test_public"], pred, checkpoint=checkpoint,
                device=settings.device, progress=settings.progress)
    settings.say(f"[{root.name}] {r.num_samples} samples predicted in {r.seconds:.1f} s")
    result = evaluate(pred, files["test_private"])
    report = build_report(result)
    write_json(report, root / "reports" / f"{settings.method}.json")
    with open_split(files["test_private"]) as data:
        objects = by_object(result, data.table("samples")["object_id"])
    return report, objects


def summary(report: dict) -> dict[str, float | None]:
    """The Avg columns of Tables 1-2 from an evaluation report."""
    from cartbench.evaluation.beyond_paper import avg_columns

    return avg_columns(report)


def _cell(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def markdown(method: str, rows: dict[str, dict], samples: dict[str, int]) -> str:
    """The built-in test vs real objects table."""
    lines = [
        f"Method {method}; Avg columns of Tables 1-2 (mean over the categories present).",
        "",
        f"| | built-in test split ({samples['builtin']} samples) | real objects "
        f"({samples['real']} samples) | real / built-in |",
        "|---|---|---|---|",
    ]
    for key, label, digits in ROWS:
        b, r = rows["builtin"][key], rows["real"][key]
        if key == "mAP_pct":
            rel = "-" if b is None or r is None else f"{r - b:+.1f} points"
        else:
            rel = "-" if b is None or r is None or b == 0 else f"{r / b:.2f}x"
        lines.append(f"| {label} | {_cell(b, digits)} | {_cell(r, digits)} | {rel} |")
    return "\n".join(lines) + "\n"


def run_transfer(settings: TransferSettings) -> dict:
    """Generate both test splits, train (or load) and score; returns the table as a dict."""
    from cartbench.evaluation.tables import render_by_object
    from generators.pipeline import generate

    if settings.checkpoint is not None and not settings.checkpoint.exists():
        raise TransferError(f"--checkpoint: expected a trained run or checkpoint folder, got "
                            f"{settings.checkpoint} (missing)")
    out = settings.out
    base = builtin_config(settings)
    entries = select_objects(settings, base.categories)
    folders = {"builtin": out / "builtin", "real": out / real_folder(settings)}
    root = settings.real_root
    if settings.exclude or settings.only:
        root = link_objects(entries, folders["real"] / "objects")
    real = real_config(settings, base, entries, root)
    say = settings.say
    say(f"[builtin] data: preset {settings.preset!r} ({settings.track}) in {out / 'builtin'}")
    files = {"builtin": generate(base, out / "builtin" / "data", workers=settings.workers,
                                 progress=settings.progress).files}
    say(f"[real] data: {len(entries)} objects of {', '.join(real.categories)} from "
        f"{settings.real_root} in {folders['real']}")
    files["real"] = generate(real, folders["real"] / "data", workers=settings.workers,
                             progress=settings.progress).files
    checkpoint = trained_checkpoint(settings, files["builtin"])
    scored = {name: score(settings, folders[name], files[name], checkpoint) for name in SETS}
    reports = {name: rep for name, (rep, _) in scored.items()}
    rows = {name: summary(rep) for name, rep in reports.items()}
    samples = {name: int(rep["data"]["num_samples"]) for name, rep in reports.items()}
    objects = scored["real"][1]
    table = (markdown(settings.method, rows, samples) + "\nPer real object (lengths in D):\n\n"
             + render_by_object(objects))
    result = {"method": settings.method, "preset": settings.preset, "track": settings.track,
              "recipe": settings.recipe, "checkpoint": None if checkpoint is None else
              str(checkpoint), "real_root": str(settings.real_root),
              "real_folder": str(folders["real"]),
              "real_objects": sorted(e.object_id for e in entries),
              "real_categories": list(real.categories), "samples": samples, "rows": rows,
              "real_by_object": objects["objects"]}
    (folders["real"] / "transfer.md").write_text(table, encoding="utf-8")
    (folders["real"] / "transfer.json").write_text(json.dumps(result, indent=1) + "\n",
                                                   encoding="utf-8")
    say(table)
    return result


def _samples(text: str) -> dict:
    try:
        train, val, test = (int(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected TRAIN,VAL,TEST sample counts per category, got {text!r}") from exc
    return {"train": train, "val": val, "test": test}


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real-root", type=Path, default=None,
                    help="a folder of real PartNet-Mobility objects (required; none by default)")
    ap.add_argument("--out", type=Path, default=Path("runs/transfer"),
                    help="output folder (resumable; default runs/transfer)")
    ap.add_argument("--method", default="cart", help="registered method name (default cart)")
    ap.add_argument("--checkpoint", type=Path, default=None,
                    help="a trained run or checkpoint folder of --method (default: train here)")
    ap.add_argument("--recipe", default="default", help="training recipe: default, paper, tiny")
    ap.add_argument("--preset", default="default", help="built-in preset (default: default)")
    ap.add_argument("--track", choices=("canonical", "rotated"), default="canonical")
    ap.add_argument("--categories", nargs="+", default=(), help="subset of the preset's")
    ap.add_argument("--exclude", nargs="+", default=(), metavar="ID|@FILE",
                    help="real object ids to leave out")
    ap.add_argument("--only", nargs="+", default=(), metavar="ID|@FILE",
                    help="score only these real object ids")
    ap.add_argument("--samples", type=_samples, default=None, metavar="TRAIN,VAL,TEST",
                    help="built-in samples per category and split (default: the preset's)")
    ap.add_argument("--real-samples", type=int, default=None,
                    help="real test samples per category (default: the preset's test count)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--workers", type=int, default=2, help="generation processes (default 2)")
    ap.add_argument("--no-progress", action="store_true")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.real_root is None:
        print("transfer.py: expected --real-root DIR, a folder of real PartNet-Mobility objects "
              "(e.g. ../shared/partnet-mobility-dev), got none; cartbench ships no real objects",
              file=sys.stderr)
        return 2
    from cartbench.errors import CartbenchError

    try:
        settings = TransferSettings(
            real_root=args.real_root, out=args.out, method=args.method,
            checkpoint=args.checkpoint, recipe=args.recipe, preset=args.preset,
            track=args.track, categories=tuple(args.categories),
            exclude=read_ids(args.exclude), only=read_ids(args.only), samples=args.samples,
            real_samples=args.real_samples, device=args.device, workers=args.workers,
            progress=not args.no_progress,
        )
        run_transfer(settings)
    except (TransferError, CartbenchError) as exc:
        print(f"transfer.py: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
