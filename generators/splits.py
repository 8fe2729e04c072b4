"""Instance splits: every object of a category goes to exactly one of train / val / test.

Rule: sort the category's object ids, permute them with a generator seeded by
``(split_seed, category index)``, then give the first ``round(f_test * n)`` (at least 1) to test,
the next ``round(f_val * n)`` (at least 1) to val and the rest to train. A category listed in
``all_instances_to[split]`` (an unseen category) sends every instance to that split. A
category with fewer than 3 instances cannot be split by instance: every instance goes to
``few_instances_to`` (test by default) and a :class:`FewInstancesWarning` says so.
"""

from __future__ import annotations

import warnings

import numpy as np

from cartbench.categories import CATEGORIES
from cartbench.errors import CartbenchError

#: Fewest instances a category needs to be split by instance into train / val / test.
MIN_INSTANCES_TO_SPLIT = 3


class FewInstancesWarning(UserWarning):
    """A category has too few instances to split; all of them went to one split."""


def assign_instance_splits(
    ids_by_category: dict[str, list[str]],
    fractions: dict[str, float],
    split_seed: int,
    all_instances_to: dict[str, list[str]] | None = None,
    few_instances_to: str = "test",
) -> dict[str, dict[str, list[str]]]:
    """``{category: {split: [object ids]}}``; see the module docstring for the rule."""
    forced = {cat: split for split, cats in (all_instances_to or {}).items() for cat in cats}
    out: dict[str, dict[str, list[str]]] = {}
    for cat in sorted(ids_by_category):
        ids = sorted(set(ids_by_category[cat]))
        if cat in forced:
            out[cat] = {s: (ids if s == forced[cat] else []) for s in ("train", "val", "test")}
            continue
        if len(ids) < MIN_INSTANCES_TO_SPLIT:
            if not ids:
                raise CartbenchError(f"category {cat!r}: expected object instances, got none")
            warnings.warn(
                f"category {cat!r}: {len(ids)} object instance(s), fewer than "
                f"{MIN_INSTANCES_TO_SPLIT} to split by instance: all go to {few_instances_to}",
                FewInstancesWarning,
                stacklevel=2,
            )
            out[cat] = {s: (ids if s == few_instances_to else []) for s in ("train", "val", "test")}
            continue
        cat_index = CATEGORIES.index(cat) if cat in CATEGORIES else len(CATEGORIES)
        rng = np.random.default_rng(np.random.SeedSequence([int(split_seed), cat_index]))
        perm = [ids[i] for i in rng.permutation(len(ids))]
        n = len(ids)
        n_test = max(1, round(fractions["test"] * n))
        n_val = max(1, round(fractions["val"] * n))
        if n_test + n_val >= n:
            n_test, n_val = 1, 1
        out[cat] = {
            "test": sorted(perm[:n_test]),
            "val": sorted(perm[n_test : n_test + n_val]),
            "train": sorted(perm[n_test + n_val :]),
        }
    return out
