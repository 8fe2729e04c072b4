"""Instance splits: every object of a category goes to exactly one of train / val / test.

Rule: sort the category's object ids, permute them with a generator seeded by
``(split_seed, category index)``, then give the first ``round(f_test * n)`` (at least 1) to test,
the next ``round(f_val * n)`` (at least 1) to val and the rest to train. A category listed in
``all_instances_to[split]`` (an unseen category) sends every instance to that split.
"""

from __future__ import annotations

import numpy as np

from cartbench.categories import CATEGORIES
from cartbench.errors import CartbenchError


def assign_instance_splits(
    ids_by_category: dict[str, list[str]],
    fractions: dict[str, float],
    split_seed: int,
    all_instances_to: dict[str, list[str]] | None = None,
) -> dict[str, dict[str, list[str]]]:
    """``{category: {split: [object ids]}}``; see the module docstring for the rule."""
    forced = {cat: split for split, cats in (all_instances_to or {}).items() for cat in cats}
    out: dict[str, dict[str, list[str]]] = {}
    for cat in sorted(ids_by_category):
        ids = sorted(set(ids_by_category[cat]))
        if cat in forced:
            out[cat] = {s: (ids if s == forced[cat] else []) for s in ("train", "val", "test")}
            continue
        if len(ids) < 3:
            raise CartbenchError(
                f"category {cat!r}: expected at least 3 object instances to split by instance, "
                f"got {len(ids)}"
            )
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
