"""``cartbench reproduce``: the paper's Tables 1-3 and Fig. 7, its baselines trained here.

Three data sets, each generated from a built-in preset (canonical track) into
``<out>/<set>/data``:

- ``tables12`` (preset ``default``, or ``--preset``): Cart, Cart w/o TTSA, State Difference,
  Associated Points, ANCSH* and Ditto* (Tables 1-2);
- ``table3`` (preset ``unseen``: trained on cabinet, tested on oven and fridge): Cart, Cart w/o
  TTSA and Ditto*, the rows of the paper's Table 3;
- ``figure7`` (preset ``default-k5``: K = 5 state nodes): Cart and Cart w/o TTSA, the error by
  target state node of the paper's Fig. 7.

Two more sets go beyond the paper:

- ``rotated`` (preset ``default`` on the ``rotated`` track: a full-circle yaw per cloud): the
  methods of Tables 1-2, trained and tested on that track;
- ``transfer`` (only with ``real_root``, a PartNet-Mobility folder): the methods of Tables 1-2
  as trained on the built-in ``default`` preset (the ``tables12`` runs), scored on a test split
  generated the same way from every object of the real folder (:func:`transfer_config`).

Every learning method trains with its own recipe (``recipe``: ``default`` fits a 2-core CPU in
at most about 30 minutes per method on the default preset; ``paper`` is the GPU scale) into
``<out>/<set>/runs/<method>``, in the order of :data:`TRAIN_ORDER`: Cart first, because State
Difference and Associated Points take Cart's Seg-Net (``segnet_from``), as the paper's
baselines do. Cart w/o TTSA reads Cart's checkpoint. Each method then predicts on the public
test file (inputs only; the after-cloud for Ditto*) and is scored against the private labels;
each method's own tables go to ``<out>/<set>/tables.txt``. Last, the paper's layout
(:mod:`cartbench.evaluation.paper_layout`: one row per method, each cell ours beside the
paper's) is printed and written to ``<out>/paper_tables.{txt,md,json}``, with Fig. 7 as
``<out>/figure7.png``.

Interrupted, the same command goes on where it stopped: data generation resumes by shard, a
finished training (``final/``) is kept and an unfinished one resumes from its last checkpoint,
and a method whose report is written is not predicted again.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cartbench.errors import CartbenchError

#: Methods per data set, in the order of the paper's rows.
TABLES12_METHODS = ("cart", "cart-no-ttsa", "state-difference", "associated-points", "ancsh",
                    "ditto")
TABLE3_METHODS = ("cart", "cart-no-ttsa", "ditto")
FIGURE7_METHODS = ("cart", "cart-no-ttsa")
#: The paper's data sets, in the order they run.
PAPER_SETS = ("tables12", "table3", "figure7")
#: Every data set, in the order they run (``transfer`` needs a real-object folder).
ALL_SETS = (*PAPER_SETS, "rotated", "transfer")
#: Samples per category in the transfer test split (the ``default`` preset's test count).
TRANSFER_TEST_SAMPLES = 50
#: Training order: a method that shares another's network comes after it.
TRAIN_ORDER = ("cart", "state-difference", "associated-points", "ancsh", "ditto")
#: Methods that take Cart's trained Seg-Net instead of training their own.
SHARES_CART_SEGNET = ("state-difference", "associated-points")
RECIPES = ("default", "paper", "tiny")


@dataclass(frozen=True)
class DataSet:
    """One reproduced data set: its folder name, generation preset, methods and track;
    ``runs_of`` names the set whose trained runs its methods use (None: its own), and
    ``real_root`` the real-object folder its test split comes from (None: built-in objects)."""

    name: str
    preset: str
    methods: tuple[str, ...]
    track: str = "canonical"
    runs_of: str | None = None
    real_root: str | None = None


def data_sets(preset: str = "default", which: Sequence[str] = PAPER_SETS,
              table3_preset: str = "unseen", figure7_preset: str = "default-k5",
              real_root: str | Path | None = None) -> list[DataSet]:
    """The data sets named in ``which``, in the order given (``transfer`` needs
    ``real_root``)."""
    known = {"tables12": DataSet("tables12", preset, TABLES12_METHODS),
             "table3": DataSet("table3", table3_preset, TABLE3_METHODS),
             "figure7": DataSet("figure7", figure7_preset, FIGURE7_METHODS),
             "rotated": DataSet("rotated", preset, TABLES12_METHODS, track="rotated"),
             "transfer": DataSet("transfer", preset, TABLES12_METHODS, runs_of="tables12",
                                 real_root=None if real_root is None else str(real_root))}
    unknown = [w for w in which if w not in known]
    if unknown:
        raise CartbenchError(f"expected tables among {sorted(known)}, got {unknown}")
    if "transfer" in which and real_root is None:
        raise CartbenchError("the transfer table needs a real-object folder: expected "
                             "--real-root DIR (a PartNet-Mobility copy), got none")
    if real_root is not None and not Path(real_root).is_dir():
        raise CartbenchError(f"--real-root: expected a PartNet-Mobility folder, got {real_root} "
                             "(no such folder)")
    return [known[w] for w in which]


def generator_config(ds: DataSet):
    """The generator configuration of ``ds``: its preset on its track, or for a real-object
    set :func:`transfer_config`."""
    from generators.config import preset as preset_config

    if ds.real_root is not None:
        return transfer_config(ds.real_root, ds.preset)
    return preset_config(ds.preset).replace(track=ds.track)


def transfer_config(real_root: str | Path, base="default", *,
                    categories: Sequence[str] | None = None, test_samples: int | None = None):
    """``base`` (a preset name or a ``GeneratorConfig``) with its objects taken from the
    PartNet-Mobility folder ``real_root``: the same points, camera, K and track, every real
    object of ``categories`` (default: the base's) in the test split with ``test_samples``
    samples per category (default :data:`TRANSFER_TEST_SAMPLES`), no train or val samples."""
    from generators.config import preset as preset_config

    config = preset_config(base) if isinstance(base, str) else base
    cats = tuple(config.categories if categories is None else categories)
    n_test = TRANSFER_TEST_SAMPLES if test_samples is None else int(test_samples)
    return config.replace(
        source="partnet-mobility", source_root=str(Path(real_root).resolve()), categories=cats,
        samples={"train": 0, "val": 0, "test": n_test}, all_instances_to={"test": list(cats)})


def check_recipe(recipe: str) -> None:
    if recipe not in RECIPES:
        raise CartbenchError(f"expected a recipe among {', '.join(RECIPES)}, got {recipe!r}")


def train_config(method: str, recipe: str, runs: Path) -> dict:
    """The training settings of ``method`` under ``recipe`` (Cart's Seg-Net shared)."""
    check_recipe(recipe)
    cfg: dict = {"recipe": recipe}
    if method in SHARES_CART_SEGNET:
        cfg["segnet_from"] = str(runs / "cart")
    return cfg


def _owner(name: str) -> str:
    from cartbench.predictor import get_method

    return get_method(name).checkpoint_of or name


def train_missing(files: dict[str, str], methods: Sequence[str], recipe: str, runs: Path, *,
                  device: str = "cpu", progress: bool = True,
                  say: Callable[[str], None] = print) -> None:
    """Train every method (or the method whose checkpoint it reads) that has no final
    checkpoint in ``runs``; an interrupted training resumes."""
    from cartbench.harness import train

    owners = {_owner(m) for m in methods}
    if owners & set(SHARES_CART_SEGNET):
        owners.add("cart")
    for name in [m for m in TRAIN_ORDER if m in owners]:
        run_dir = runs / name
        if (run_dir / "final" / "meta.json").is_file():
            say(f"      {name}: trained ({run_dir / 'final'})")
            continue
        resume = (run_dir / "run.json").is_file()
        cfg = train_config(name, recipe, runs)
        say(f"      {name}: {'resuming' if resume else 'training'} with recipe {recipe!r} "
            f"into {run_dir}")
        res = train(name, files["train"], files.get("val"), run_dir, config=cfg, device=device,
                    resume=resume, progress=progress)
        say(f"      {name}: trained in {res.seconds / 60:.1f} min")


def _report_done(pred: Path, report: Path) -> bool:
    from cartbench.predictions import open_predictions

    if not report.is_file():
        return False
    try:
        with open_predictions(pred):
            return True
    except CartbenchError:
        return False


def evaluate_methods(out: Path, files: dict[str, str], methods: Sequence[str], *,
                     device: str = "cpu", progress: bool = True, runs: Path | None = None,
                     say: Callable[[str], None] = print) -> dict[str, object]:
    """Predict (unless already reported) and score each method, with the checkpoints in
    ``runs`` (default ``out/runs``); returns ``{name: EvaluationResult}``."""
    from cartbench.evaluation import build_report, evaluate, write_json
    from cartbench.harness import predict
    from cartbench.predictor import get_method

    results: dict[str, object] = {}
    for name in methods:
        pred = out / "predictions" / f"{name}.h5"
        report = out / "reports" / f"{name}.json"
        if _report_done(pred, report):
            say(f"      {name}: predicted and scored before ({report})")
        else:
            ckpt = (runs or out / "runs") / _owner(name) if get_method(name).trainable else None
            r = predict(name, files["test_public"], pred, checkpoint=ckpt, device=device,
                        progress=progress)
            say(f"      {name}: {r.num_samples} samples predicted in {r.seconds:.1f} s")
        res = evaluate(pred, files["test_private"])
        write_json(build_report(res), report)
        results[name] = res
    return results


def render_tables(results: dict[str, object]) -> str:
    """Every method's tables with the paper's rows, then the summary of Avg columns."""
    from cartbench.demo import summary_table
    from cartbench.evaluation import render_text
    from cartbench.predictor import get_method, info_of

    blocks = [f"=== {name} ===\n{render_text(res, paper=True)}" for name, res in results.items()]
    infos = {name: (info_of(get_method(name)), res) for name, res in results.items()}
    return "\n".join([*blocks, summary_table(infos)]) + "\n"


def write_by_object(root: Path, data_path: str | Path, results: dict[str, object]) -> Path:
    """Each method's per-object table (:func:`cartbench.evaluation.tables.by_object`) of the
    data set in ``root`` into ``root/by_object.md``; ``data_path`` is its labelled test file."""
    from cartbench.data import open_split
    from cartbench.evaluation.tables import by_object, render_by_object

    with open_split(data_path) as data:
        objects = data.table("samples")["object_id"]
    blocks = ["# Per source object (lengths in D = rest bounding-box diagonal)\n"]
    for name, res in results.items():
        blocks.append(f"## {name}\n\n{render_by_object(by_object(res, objects))}")
    path = root / "by_object.md"
    path.write_text("\n".join(blocks), encoding="utf-8")
    return path


def write_paper_layout(out: Path, reports: dict[str, dict[str, dict]]) -> str:
    """The paper's layout of every finished data set's reports into ``out``; returns the text."""
    import json

    from cartbench.evaluation.paper_layout import paper_layout, render_markdown, render_text

    layout = paper_layout(reports.get("tables12"), reports.get("table3"),
                          reports.get("figure7"))
    text = render_text(layout)
    (out / "paper_tables.txt").write_text(text)
    (out / "paper_tables.md").write_text(render_markdown(layout))
    (out / "paper_tables.json").write_text(json.dumps(layout, indent=1, sort_keys=True) + "\n")
    if reports.get("figure7"):
        from cartbench.viz.plots import plot_figure7

        plot_figure7(reports["figure7"], out / "figure7.png")
    return text


def _order_sets(sets: list[DataSet]) -> list[DataSet]:
    """``sets`` with every set that reads another's runs after that set, which is added when
    missing (a transfer table needs the ``tables12`` training)."""
    names = [d.name for d in sets]
    extra = [d.runs_of for d in sets if d.runs_of and d.runs_of not in names]
    head = [d for d in sets if not d.runs_of]
    needed = data_sets(sets[0].preset, extra) if extra else []
    return needed + head + [d for d in sets if d.runs_of]


def reproduce(out_dir: str | Path, *, preset: str = "default", recipe: str = "default",
              which: Sequence[str] = PAPER_SETS, device: str = "cpu",
              workers: int = 2, progress: bool = True, real_root: str | Path | None = None,
              say: Callable[[str], None] = print) -> dict[str, dict[str, object]]:
    """Generate, train, predict, evaluate and print; returns ``{set: {method: result}}``."""
    from generators.pipeline import generate

    out = Path(out_dir)
    check_recipe(recipe)
    sets = _order_sets(data_sets(preset, which, real_root=real_root))
    done: dict[str, dict[str, object]] = {}
    reports: dict[str, dict[str, dict]] = {}
    for ds in sets:
        root = out / ds.name
        source = f"objects of {ds.real_root}" if ds.real_root else f"track {ds.track!r}"
        say(f"[{ds.name}] data: preset {ds.preset!r}, {source}, in {root / 'data'}")
        files = generate(generator_config(ds), root / "data", workers=workers,
                         progress=progress).files
        runs = out / (ds.runs_of or ds.name) / "runs"
        if ds.runs_of:
            say(f"[{ds.name}] the methods as trained for {ds.runs_of} ({runs})")
        else:
            say(f"[{ds.name}] training ({recipe!r} recipes)")
            train_missing(files, ds.methods, recipe, runs, device=device,
                          progress=progress, say=say)
        say(f"[{ds.name}] predicting and scoring on {Path(files['test_public']).name}")
        results = evaluate_methods(root, files, ds.methods, device=device, progress=progress,
                                   runs=runs, say=say)
        text = render_tables(results)
        (root / "tables.txt").write_text(text)
        say(text)
        say(f"[{ds.name}] tables in {root / 'tables.txt'}, reports in {root / 'reports'}")
        if ds.real_root:
            say(f"[{ds.name}] per object: {write_by_object(root, files['test_private'], results)}")
        done[ds.name] = results
        reports[ds.name] = {name: _read_report(root / "reports" / f"{name}.json")
                            for name in ds.methods}
    if any(name in reports for name in PAPER_SETS):
        say(write_paper_layout(out, reports))
        say(f"paper layout in {out / 'paper_tables.md'} (.txt, .json)"
            + (f", Fig. 7 in {out / 'figure7.png'}" if "figure7" in reports else ""))
    beyond = write_beyond_paper(out, reports)
    if beyond:
        say(beyond)
        say(f"tables beyond the paper in {out / 'beyond_paper.md'} (.txt, .json)")
    return done


def write_beyond_paper(out: Path, reports: dict[str, dict[str, dict]]) -> str:
    """The rotated-track and built-in -> real tables (each beside ``tables12``) into ``out``
    as ``beyond_paper.{txt,md,json}``; returns the text ("" when neither set ran)."""
    import json

    from cartbench.evaluation.beyond_paper import compare_sets, render_markdown, render_text

    base = reports.get("tables12")
    if not base:
        return ""
    tables = []
    if reports.get("rotated"):
        tables.append(compare_sets(
            base, reports["rotated"], first_label="canonical", second_label="rotated",
            title="Tables 1-2 Avg on the canonical and rotated tracks (each method trained "
                  "and tested on its track)"))
    if reports.get("transfer"):
        tables.append(compare_sets(
            base, reports["transfer"], first_label="built-in", second_label="real",
            title="Built-in -> real: trained on the built-in preset, tested on its built-in "
                  "test split and on real objects"))
    if not tables:
        return ""
    text = render_text(tables)
    (out / "beyond_paper.txt").write_text(text)
    (out / "beyond_paper.md").write_text(render_markdown(tables))
    (out / "beyond_paper.json").write_text(json.dumps(tables, indent=1, sort_keys=True) + "\n")
    return text


def _read_report(path: Path) -> dict:
    import json

    return json.loads(path.read_text())
