"""The method stage of ``cartbench demo``: every ready method, predicted, evaluated, tabulated.

A registered method is *ready* when it does not learn, or when it learns and either has a
checkpoint in ``<out>/runs/<name>/`` (a ``cartbench train`` folder) or declares a
``demo_recipe`` (``cartbench train`` keyword arguments, e.g. ``{"epochs": 2}``) that trains it
within the demo's budget, in which case the demo trains it there first (resumably).

Methods predict on the public test file (inputs only, the after-cloud for pair methods);
oracles, which read labels, on the full test file behind the label flag, and are labelled
"(oracle)" in every table. Each prediction is scored against the private labels with
:func:`cartbench.evaluation.evaluate` and printed in the Table 1-2 layout of
:func:`cartbench.evaluation.render_text`, then one summary table compares the methods.
Outputs: ``<out>/predictions/<name>.h5`` (+ ``.latency.csv``) and ``<out>/reports/<name>.json``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cartbench.errors import CartbenchError
from cartbench.predictor import MethodInfo, available_methods, get_method


@dataclass
class DemoPlan:
    """One method's place in the demo: ready (with its checkpoint, if any) or why not."""

    info: MethodInfo
    ready: bool
    reason: str = ""
    checkpoint: Path | None = None
    recipe: dict | None = None


def plan_methods(out_dir: Path, names: Sequence[str] | None = None, *,
                 train: bool = False) -> list[DemoPlan]:
    """Decide, for every registered method (or those in ``names``), whether the demo runs it.

    A learning method runs when ``<out>/runs/<owner>/final`` holds a checkpoint (``owner`` is
    the method, or the method whose checkpoints it uses, e.g. cart for cart-no-ttsa), or when
    ``train`` is set and it has a ``demo_recipe``.
    """
    from cartbench.harness.checkpoints import read_checkpoint

    plans = []
    for info in available_methods():
        if names is not None and info.name not in names:
            continue
        if not info.trainable:
            plans.append(DemoPlan(info, True))
            continue
        try:
            cls = get_method(info.name)
        except (ImportError, CartbenchError) as exc:
            plans.append(DemoPlan(info, False, reason=f"cannot be loaded: {exc}"))
            continue
        owner = cls.checkpoint_of or info.name
        run_dir = out_dir / "runs" / owner
        try:
            read_checkpoint(run_dir / "final")
            plans.append(DemoPlan(info, True, checkpoint=run_dir))
            continue
        except CartbenchError:
            pass
        recipe = get_method(owner).demo_recipe
        how = (f"train it with `cartbench train --method {owner} --data <train.h5> --val "
               f"<val.h5> --out {run_dir}`")
        if recipe is None:
            plans.append(DemoPlan(info, False, reason=f"learns, no checkpoint in {run_dir} "
                                                      f"and no demo recipe; {how}"))
        elif not train:
            plans.append(DemoPlan(info, False, reason=(
                f"learns and has no checkpoint in {run_dir}; `cartbench demo` without "
                f"--no-train trains it with its demo recipe first, or {how}")))
        else:
            plans.append(DemoPlan(info, True, checkpoint=run_dir, recipe=dict(recipe)))
    return plans


#: Marks a method trained by its demo recipe during this run.
DEMO_TRAINED = " *"
DEMO_FOOTNOTE = (" * trained here by its demo recipe (fewer steps than its default recipe);\n"
                 "   baselines/<name>/README.md has the numbers of its default recipe on the "
                 "default preset.")


def _label(info: MethodInfo, demo_trained: bool = False) -> str:
    name = f"{info.name} (oracle)" if info.needs_labels else info.name
    return name + (DEMO_TRAINED if demo_trained else "")


def _f(v, digits: int) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        f"{v:.{digits}f}"


def summary_table(results: dict[str, tuple[MethodInfo, object]],
                  demo_trained: frozenset[str] = frozenset()) -> str:
    """One row per method: the Avg columns of Tables 1 and 2."""
    from cartbench.evaluation import tables as tb

    header = ["method", "axis (deg)", "pos. (D)", "motion rev (deg)", "motion pri (D)",
              "type (%)", "mAP (%)", "AP50 (%)", "IoU (%)"]
    rows = []
    for info, res in results.values():
        t1, t2 = tb.table1(res), tb.table2(res)
        r1, r2 = t1["rows"], t2["rows"]
        rows.append([
            _label(info, info.name in demo_trained),
            _f(r1["axis_direction_deg"]["avg"], 2), _f(r1["axis_position_D"]["avg"], 3),
            _f(r1["motion"]["avg_revolute"], 2), _f(r1["motion"]["avg_prismatic"], 3),
            _f(r1["joint_type_accuracy_pct"]["avg"], 1), _f(r2["mAP_pct"]["avg"], 1),
            _f(r2["AP50_pct"]["avg"], 1), _f(r2["matched_iou_pct"]["avg"], 1),
        ])
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(r):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(r, widths, strict=True)))

    sep = "-" * len(line(header))
    title = ("Summary: Avg columns of Table 1 (errors, mean over columns) and Table 2 "
             "(segmentation); lengths in D, angles in deg")
    return "\n".join([title, sep, line(header), sep, *(line(r) for r in rows), sep])


def run_methods(out_dir: Path, files: dict[str, str], *,
                methods: Sequence[str] | None = None,
                train_missing: bool = False) -> dict[str, object]:
    """Run every ready method on the demo's test split; print and return the evaluations.

    ``files`` maps "train", "val", "test", "test_public", "test_private" to split paths;
    ``train_missing`` trains learning methods without a checkpoint by their demo recipes;
    ``methods`` limits the run to those names (default: every registered method). Torch runs
    with OMP_NUM_THREADS threads (1 unless set; cartbench/cli/main.py says why).
    Returns {name: EvaluationResult}.
    """
    from cartbench.evaluation import render_text

    out_dir = Path(out_dir)
    _check_test_files(files)
    plans = plan_methods(out_dir, methods, train=train_missing)
    ready = [p for p in plans if p.ready]
    for p in plans:
        if not p.ready:
            print(f"      skip {p.info.name}: {p.reason}")
    results: dict[str, tuple[MethodInfo, object]] = {}
    demo_trained: set[str] = set()
    blocks = []
    for i, p in enumerate(ready, 1):
        info = p.info
        tag = f"      [{i}/{len(ready)}] {_label(info)}"
        if not _train_if_needed(p, files, tag):
            continue
        res = _predict_and_score(p, files, out_dir, tag)
        if res is None:
            continue
        results[info.name] = (info, res)
        if p.recipe is not None:
            demo_trained.add(info.name)
        title = f"=== {_label(info, p.recipe is not None)} ==="
        blocks.append(f"{title}\n{render_text(res)}")
    _print_results(out_dir, results, frozenset(demo_trained), blocks)
    return {name: res for name, (_info, res) in results.items()}


def _check_test_files(files: dict[str, str]) -> None:
    for key in ("test", "test_public", "test_private"):
        if key not in files:
            raise CartbenchError(f"expected a {key} file among the demo's splits, got "
                                 f"{sorted(files)}")


def _print_results(out_dir: Path, results: dict[str, tuple[MethodInfo, object]],
                   demo_trained: frozenset[str], blocks: list[str]) -> None:
    """Each method's report block, then the summary table and where the files are."""
    print()
    for b in blocks:
        print(b)
    if results:
        print(summary_table(results, demo_trained))
        if demo_trained:
            print(DEMO_FOOTNOTE)
        print(f"predictions in {out_dir / 'predictions'}, JSON reports in "
              f"{out_dir / 'reports'}")


def _train_if_needed(p, files: dict[str, str], tag: str) -> bool:
    """Train a method planned with a demo recipe and no final checkpoint yet (resuming a run
    left unfinished); False when the training failed (said on stdout)."""
    from cartbench.harness import train

    if p.recipe is None or (p.checkpoint / "final").is_dir():
        return True
    recipe = dict(p.recipe)
    print(f"{tag}: training with its demo recipe {recipe} into {p.checkpoint}")
    resume = (p.checkpoint / "run.json").is_file()
    try:
        train(p.info.name, files["train"], files.get("val"), p.checkpoint, resume=resume,
              **recipe)
    except CartbenchError as exc:
        print(f"{tag}: training failed: {exc}")
        return False
    return True


def _predict_and_score(p, files: dict[str, str], out_dir: Path, tag: str):
    """Predict on the public test file (the full one for an oracle), evaluate against the
    private file and write the JSON report; None when the prediction failed (said on stdout)."""
    from cartbench.evaluation import build_report, evaluate, write_json
    from cartbench.harness import predict

    info = p.info
    data = files["test"] if info.needs_labels else files["test_public"]
    pred_path = out_dir / "predictions" / f"{info.name}.h5"
    print(f"{tag}: predict on {Path(data).name}"
          + (" (labels read: an oracle, not a method)" if info.needs_labels else ""))
    try:
        r = predict(info.name, data, pred_path, checkpoint=p.checkpoint,
                    allow_labels=info.needs_labels)
    except CartbenchError as exc:
        print(f"{tag}: failed: {exc}")
        return None
    res = evaluate(pred_path, files["test_private"])
    write_json(build_report(res), out_dir / "reports" / f"{info.name}.json")
    print(f"{tag}: {r.num_samples} samples in {r.seconds:.1f} s; scored against "
          f"{Path(files['test_private']).name}")
    return res
