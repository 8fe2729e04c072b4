"""Generate a benchmark: objects -> instance splits -> independent shards -> merged split files.

Output folder layout::

    OUT/config.json                    the GeneratorConfig (a rerun with another config refuses)
    OUT/shards/<split>/<category>-<shard:04d>.h5   independent units (resumable, cluster-friendly)
    OUT/train.h5, OUT/val.h5, OUT/test.h5          merged full files (inputs + labels)
    OUT/test_public.h5, OUT/test_private.h5        leaderboard pair: inputs only / labels
    OUT/report.json                    counts, skipped objects and rejected draws

A shard is named by (source, category, split, shard index) and depends on nothing but the
configuration, so shards can run in any order, in parallel, on several machines
(``cartbench generate --only-shards I/N`` job arrays, or ``--executor dask --scheduler ADDR``
on a Dask cluster), then one ``cartbench generate`` merges. Sample ``i``
of a (split, category) uses object ``i mod n_objects`` and its own seed derived from
``(seed, split, category, i)``; a shard's size never changes its samples.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cartbench.categories import CATEGORIES
from cartbench.data.reader import open_split
from cartbench.data.writer import SplitWriter
from cartbench.errors import CartbenchError, DataFormatError
from generators.config import GENERATOR_ID, SPLITS, GeneratorConfig
from generators.executors import run_all
from generators.splits import MIN_INSTANCES_TO_SPLIT, FewInstancesWarning, assign_instance_splits


@dataclass(frozen=True)
class ObjectRef:
    object_id: str
    category: str
    path: str
    object_split: str


@dataclass(frozen=True)
class ShardTask:
    split: str
    category: str
    shard_index: int
    start: int
    count: int
    objects: tuple[ObjectRef, ...]
    out_path: str
    config_json: str


@dataclass
class ShardResult:
    task: ShardTask
    written: int
    rejected: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    reused: bool = False
    collision_redraws: int = 0


def sample_seed(seed: int, split: str, category: str, index: int) -> int:
    """The per-sample seed (a non-negative int63) recorded in every sample."""
    cat = CATEGORIES.index(category) if category in CATEGORIES else len(CATEGORIES)
    ss = np.random.SeedSequence([int(seed), SPLITS.index(split), cat, int(index)])
    hi, lo = ss.generate_state(2, np.uint32)
    return (int(hi) << 31) ^ int(lo)


# ---- objects -------------------------------------------------------------------------------
def resolve_objects(config: GeneratorConfig, out_dir: Path) -> tuple[dict[str, list], list]:
    """Index the source's objects: ``({category: [(id, path)]}, skipped [(path, reason)])``."""
    from generators.loaders import index_root

    if config.source == "builtin":
        root = Path(config.source_root) if config.source_root else out_dir / "library"
        manifest = root / "manifest.json"
        if not manifest.is_file():
            from generators.library import build_library

            build_library(
                root,
                per_category=config.library_per_category,
                seed=config.library_seed,
                categories=list(config.categories),
            )
        index = index_root(
            root / "partnet-mobility", source="partnet-mobility", categories=list(config.categories)
        )
    else:
        if not config.source_root:
            raise CartbenchError(f"--source {config.source} needs a dataset root folder")
        index = index_root(
            Path(config.source_root),
            source=config.source,
            categories=None if config.category_map else list(config.categories),
        )
    mapping = {k.lower(): v for k, v in config.category_map.items()}
    by_cat: dict[str, list] = {}
    for e in index.entries:
        cat = mapping.get(e.category.lower(), e.category)
        if cat in config.categories:
            by_cat.setdefault(cat, []).append((e.object_id, str(e.path)))
    return by_cat, list(index.skipped)


class GenerationWarning(UserWarning):
    """A category of the configuration gives no samples in some split (reported, not fatal)."""


def _check_loadable(config: GeneratorConfig, ids: dict[str, list[str]]) -> list[str]:
    """A note for each category with samples to make but no loadable object (an error for
    the built-in source, or when no category has any)."""
    notes: list[str] = []
    for split in SPLITS:
        for cat in config.categories_of(split):
            if not ids.get(cat) and config.samples[split] > 0:
                if config.source == "builtin":
                    raise CartbenchError(
                        f"no loadable {cat!r} objects in the {config.source} source; "
                        f"see `cartbench objects list`"
                    )
                note = (f"category {cat!r}: no loadable objects under {config.source_root}: "
                        "no samples")
                if note not in notes:
                    notes.append(note)
    if not any(ids.get(c) for split in SPLITS for c in config.categories_of(split)):
        raise CartbenchError(
            f"no loadable objects of the categories {list(config.categories)} in the "
            f"{config.source} source {config.source_root}; see `cartbench objects list`"
        )
    return notes


def _shard_tasks(config: GeneratorConfig, split: str, cat: str, refs: tuple[ObjectRef, ...],
                 out_dir: Path, cfg_json: str) -> list[ShardTask]:
    """The split's samples of one category cut into shards of ``samples_per_shard``."""
    n = int(config.samples[split])
    tasks = []
    for shard, start in enumerate(range(0, n, config.samples_per_shard)):
        count = min(config.samples_per_shard, n - start)
        out = out_dir / "shards" / split / f"{cat}-{shard:04d}.h5"
        tasks.append(ShardTask(split, cat, shard, start, count, refs, str(out), cfg_json))
    return tasks


def plan_shards(
    config: GeneratorConfig, objects: dict[str, list], out_dir: Path
) -> list[ShardTask]:
    """Every shard of every split, in a fixed order."""
    ids = {cat: [oid for oid, _ in objs] for cat, objs in objects.items()}
    notes = _check_loadable(config, ids)
    assignment = assign_instance_splits(
        {c: v for c, v in ids.items() if c in config.categories},
        config.split_fractions,
        config.split_seed,
        config.all_instances_to,
        config.few_instances_split,
    )
    paths = {oid: p for objs in objects.values() for oid, p in objs}
    tasks = []
    cfg_json = config.to_json()
    for split in SPLITS:
        n = int(config.samples[split])
        for cat in config.categories_of(split):
            if cat not in assignment:
                continue
            refs = tuple(ObjectRef(oid, cat, paths[oid], split) for oid in assignment[cat][split])
            if n and not refs:
                if len(ids[cat]) < MIN_INSTANCES_TO_SPLIT:
                    notes.append(f"category {cat!r}: {len(ids[cat])} object(s), all in "
                                 f"{config.few_instances_split}: no {split} samples")
                    continue
                raise CartbenchError(f"category {cat!r} has no object instance in split {split!r}")
            tasks.extend(_shard_tasks(config, split, cat, refs, out_dir, cfg_json))
    for note in notes:
        warnings.warn(note, GenerationWarning, stacklevel=2)
    return tasks


# ---- one shard -----------------------------------------------------------------------------
def shard_is_done(task: ShardTask) -> bool:
    """A finished shard: complete file, same configuration, expected sample count."""
    path = Path(task.out_path)
    if not path.is_file():
        return False
    try:
        with open_split(path) as f:
            return f.info.generator_config == json.loads(task.config_json) and len(f) == task.count
    except DataFormatError:
        return False


def run_shard(task: ShardTask) -> ShardResult:
    """Generate one shard file (atomically). Objects that cannot give a sample are reported."""
    from generators.loaders import load_object
    from generators.render import get_renderer
    from generators.render.camera import CameraSettings
    from generators.samples import SampleMaker, SampleSettings

    if shard_is_done(task):
        return ShardResult(task, task.count, reused=True)
    t0 = time.perf_counter()
    config = GeneratorConfig.from_dict(json.loads(task.config_json))
    settings = SampleSettings(
        K=config.K,
        num_points=config.num_points,
        commands_per_sample=config.commands_per_sample,
        min_part_points=config.min_part_points,
        track=config.track,
        command_joint_types=tuple(config.command_joint_types[task.split]),
    )
    camera = CameraSettings.from_dict(config.camera)
    renderer = get_renderer(config.renderer)
    makers: dict[str, object] = {}
    scenes = []
    dead: dict[str, str] = {}
    rejected: list[tuple[str, str]] = []

    def maker_for(ref: ObjectRef):
        if ref.object_id not in makers:
            obj = load_object(Path(ref.path))
            obj.category = ref.category  # the index's category, after the category map
            scene = renderer.open(obj)
            scenes.append(scene)
            makers[ref.object_id] = SampleMaker(obj, scene, camera, settings)
        return makers[ref.object_id]

    try:
        with SplitWriter(
            task.out_path,
            split=task.split,
            K=config.K,
            num_points=config.num_points,
            has_after=True,
            track=config.track,
            generator_config=config.to_dict(),
            generator_id=config.generator_id,
        ) as writer:
            for i in range(task.start, task.start + task.count):
                writer.add(_draw_sample(task, config, i, maker_for, dead, rejected))
    finally:
        for scene in scenes:
            scene.close()
    redraws = sum(m.collision_redraws for m in makers.values())
    return ShardResult(task, task.count, rejected, time.perf_counter() - t0,
                       collision_redraws=redraws)


def _draw_sample(task: ShardTask, config: GeneratorConfig, i: int, maker_for,
                 dead: dict[str, str], rejected: list[tuple[str, str]]):
    """Sample ``i`` of the shard: the task's objects are tried in turn from ``i`` (the next
    one after a rejected draw); an object that cannot load goes to ``dead`` for the shard."""
    from generators.samples import SampleRejected

    seed = sample_seed(config.seed, task.split, task.category, i)
    n_obj = len(task.objects)
    for attempt in range(n_obj):
        ref = task.objects[(i + attempt) % n_obj]
        if ref.object_id in dead:
            continue
        rng = np.random.default_rng(seed + attempt)
        try:
            maker = maker_for(ref)
        except CartbenchError as exc:
            # Cannot load, render, or has no part of the commanded joint types:
            # never tried again in this shard.
            dead[ref.object_id] = str(exc)
            rejected.append((ref.object_id, str(exc)))
            continue
        try:
            return maker.make(
                rng,
                f"{task.category}/{ref.object_id}/{i:06d}",
                {
                    "source": config.source,
                    "object_id": ref.object_id,
                    "object_split": task.split,
                    "seed": seed + attempt,
                },
            )
        except SampleRejected as exc:
            rejected.append((ref.object_id, str(exc)))
    raise CartbenchError(
        f"split {task.split}, category {task.category}: no object gave sample "
        f"{i}; reasons: {rejected[-3:]}"
    )


# ---- the whole run -------------------------------------------------------------------------
@dataclass
class GenerateReport:
    out_dir: Path
    files: dict[str, str]
    samples: dict[str, int]
    skipped_objects: list
    rejected_draws: int
    shards_reused: int
    shards_run: int
    seconds: float
    #: Categories without samples in some split (few instances, none loadable), as sentences.
    warnings: list = field(default_factory=list)
    #: State draws redone because a moving part passed through another part.
    collision_redraws: int = 0

    def to_dict(self) -> dict:
        return {
            "out_dir": str(self.out_dir),
            "files": self.files,
            "samples": self.samples,
            "skipped_objects": [list(s) for s in self.skipped_objects],
            "rejected_draws": self.rejected_draws,
            "shards_reused": self.shards_reused,
            "shards_run": self.shards_run,
            "warnings": list(self.warnings),
            "collision_redraws": self.collision_redraws,
            "seconds": round(self.seconds, 2),
        }


def _check_generator_id(config: GeneratorConfig) -> None:
    if config.generator_id != GENERATOR_ID:
        raise CartbenchError(
            f"expected a configuration for {GENERATOR_ID} (this cartbench's generator), got one "
            f"for {config.generator_id!r}: this version would not rebuild the same bytes; use "
            f"the cartbench release that has {config.generator_id!r}, or drop the "
            f"'generator_id' entry to generate with {GENERATOR_ID}")


def _check_out_dir(config: GeneratorConfig, out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise CartbenchError(f"output folder {out_dir} is not writable: {exc}") from exc
    cfg_path = out_dir / "config.json"
    if cfg_path.is_file():
        old = json.loads(cfg_path.read_text())
        if old != config.to_dict():
            diff = sorted(
                k for k in set(old) | set(config.to_dict()) if old.get(k) != config.to_dict().get(k)
            )
            raise CartbenchError(
                f"{out_dir} holds a run with another configuration (differs in {diff}); "
                f"use another --out folder or delete it"
            )
    else:
        tmp = cfg_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(config.to_dict(), indent=2, sort_keys=True))
        os.replace(tmp, cfg_path)


def _clean_partials(out_dir: Path) -> None:
    for p in out_dir.rglob(".*.partial-*"):
        p.unlink(missing_ok=True)


#: Settings a public (inputs-only) file withholds: with them anyone could regenerate its labels.
WITHHELD_IN_PUBLIC = ("seed", "split_seed", "library_seed", "source_root")


def file_config(config: GeneratorConfig, kind: str) -> dict:
    """The configuration recorded in a file of ``kind``; public files withhold the seeds."""
    d = config.to_dict()
    if kind == "public":
        for key in WITHHELD_IN_PUBLIC:
            d[key] = "withheld"
    return d


def merge_split(
    config: GeneratorConfig, tasks: list[ShardTask], out_path: Path, kind: str = "full"
) -> Path:
    """Concatenate a split's shards (in plan order) into one file of ``kind``."""
    with SplitWriter(
        out_path,
        split=tasks[0].split,
        K=config.K,
        num_points=config.num_points,
        has_after=True,
        track=config.track,
        generator_config=file_config(config, kind),
        generator_id=config.generator_id,
        kind=kind,
    ) as writer:
        for t in tasks:
            with open_split(t.out_path) as shard:
                for s in shard:
                    if kind == "public":
                        s.labels = None
                        s.meta = {}
                        for c in s.commands:
                            c.part_id = c.motion = c.joint_type = c.axis = c.pivot = None
                    writer.add(s)
    return out_path


def _merged_is_current(path: Path, config: GeneratorConfig, count: int, kind: str) -> bool:
    if not path.is_file():
        return False
    try:
        with open_split(path) as f:
            return f.info.generator_config == file_config(config, kind) and len(f) == count
    except DataFormatError:
        return False


def _run_shards(todo: list[ShardTask], total: int, progress: bool, executor: str,
                workers: int, scheduler: str | None) -> list[ShardResult]:
    """Run the shards ``todo`` (a bar over ``total`` samples, the finished ones counted in)."""
    results: list[ShardResult] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=total,
            unit="sample",
            desc="generate",
            initial=total - sum(t.count for t in todo),
        )
    try:
        for r in run_all(
            run_shard, todo, executor=executor, workers=workers, scheduler=scheduler
        ):
            results.append(r)
            if bar:
                bar.update(r.task.count)
    finally:
        if bar:
            bar.close()
    return results


def _merge_splits(config: GeneratorConfig, tasks: list[ShardTask],
                  out: Path) -> tuple[dict[str, str], dict[str, int]]:
    """Each split's shards merged into its file (the test split also into its public and
    private files) unless already current: (file name -> path, split -> samples)."""
    files: dict[str, str] = {}
    counts: dict[str, int] = {}
    for split in SPLITS:
        split_tasks = [t for t in tasks if t.split == split]
        counts[split] = sum(t.count for t in split_tasks)
        if not split_tasks:
            continue
        names = [("full", f"{split}.h5")]
        if split == "test":
            names += [("public", "test_public.h5"), ("private", "test_private.h5")]
        for kind, name in names:
            path = out / name
            if not _merged_is_current(path, config, counts[split], kind):
                merge_split(config, split_tasks, path, kind=kind)
            files[name.removesuffix(".h5")] = str(path)
    return files, counts


def generate(
    config: GeneratorConfig,
    out_dir: str | os.PathLike,
    *,
    workers: int = 1,
    progress: bool = True,
    only_shards: tuple[int, int] | None = None,
    executor: str = "local",
    scheduler: str | None = None,
) -> GenerateReport:
    """Run (or resume) a generation; returns what was written. See the module docstring.

    ``executor``/``scheduler``: where the shards run (:mod:`generators.executors`); the merged
    files do not depend on it.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    _check_generator_id(config)
    _check_out_dir(config, out)
    _clean_partials(out)
    objects, skipped = resolve_objects(config, out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GenerationWarning)
        warnings.simplefilter("always", FewInstancesWarning)
        tasks = plan_shards(config, objects, out)
    plan_warnings = [str(w.message) for w in caught]
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if only_shards is not None:
        i, n = only_shards
        mine = [t for k, t in enumerate(tasks) if k % n == i]
    else:
        mine = tasks
    todo = [t for t in mine if not shard_is_done(t)]
    results = _run_shards(todo, sum(t.count for t in mine), progress, executor, workers,
                          scheduler)
    files, counts = _merge_splits(config, tasks, out) if only_shards is None else ({}, {})
    report = GenerateReport(
        out_dir=out,
        files=files,
        samples=counts,
        skipped_objects=skipped,
        rejected_draws=sum(len(r.rejected) for r in results),
        shards_reused=len(mine) - len(todo),
        warnings=plan_warnings,
        collision_redraws=sum(r.collision_redraws for r in results),
        shards_run=len(todo),
        seconds=time.perf_counter() - t0,
    )
    if only_shards is None:
        tmp = out / "report.json.tmp"
        tmp.write_text(json.dumps(report.to_dict(), indent=2))
        os.replace(tmp, out / "report.json")
    return report
