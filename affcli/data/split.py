"""`affcli dataset split`: a copy of a store with its train/test split re-assigned.

Where the split lives (data/tuples.py:Rollouts.train_mask): each object of the manifest has a
``split`` ("train" or "test"), and a store may also hold a per-row ``split`` array (1 = test; move
holds out targets of seen objects that way). A row trains when both say train. Validation is not
stored: the trainer carves it from the training rows (``val_every``, Rollouts.val_mask).

- ``by="object"``: the named objects (or a seeded random fraction of them) are test, all others
  train; a per-row ``split`` array is reset to train, so the test set is exactly those objects.
- ``by="row"``: every object is train and a per-row ``split`` array (added if missing) holds the test
  rows: a seeded random fraction of the *affordance tuples* (the rows that agree on the manifest's
  ``tuple_by``), whole. A tuple's rollouts are equivalent by definition (same object, task and
  outcome), so one on each side would let a test tuple's image and effect be learnt from its own
  twins in training. ``split_tuples=True`` asks for exactly that: each rollout on its own.
  For a store whose tuples are single rollouts (move), the two are the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affcli.data.derive import Part, with_tables, write_derived
from affcli.data.store import ArraySpec, DatasetStore
from affcli.data.subset import open_complete
from affcli.data.tuples import build_tuples, load_rollouts, select_objects
from affcli.errors import InputError

SPLITS = ("object", "row")
SPLIT_ARRAY = "split"  # the per-row split extra: (N, 1) float32, 0 train, 1 test (as move stores it)


def split_store(path: Path, out: Path, by: str, test: list[str] | None = None, test_fraction: float | None = None,
                seed: int = 0, split_tuples: bool = False, overwrite: bool = False) -> DatasetStore:
    """Write a copy of the store at `path` to `out` with the split re-assigned (module doc)."""
    if by not in SPLITS:
        raise InputError(f"--by {by!r}: choose one of {', '.join(SPLITS)}")
    if (test is None) == (test_fraction is None) or (by == "row" and test):
        raise InputError("give either --test NAME ... (--by object only) or --test-fraction F")
    if test_fraction is not None and not 0 < test_fraction < 1:
        raise InputError(f"--test-fraction {test_fraction} must lie between 0 and 1 (exclusive)")
    store = open_complete(path)
    m = store.manifest
    rng = np.random.default_rng(seed)
    n_objects, n = len(m["objects"]), store.committed
    spec = store.specs.get(SPLIT_ARRAY)
    if spec is not None and spec != ArraySpec((1,), "float32"):
        raise InputError(f"{store.path} has a {SPLIT_ARRAY!r} array of {spec}, not the per-row split (1,) float32")
    row_split = np.zeros((n, 1), np.float32)  # (N, 1): 1 = test
    if by == "object":
        chosen = select_objects(m["objects"], test) if test else _pick(rng, n_objects, test_fraction, "objects")
        if len(chosen) == n_objects:
            raise InputError("every object would be test; leave at least one for training")
        objects = [dict(o, split="test" if i in chosen else "train") for i, o in enumerate(m["objects"])]
        what = {"test_objects": [m["objects"][i]["name"] for i in chosen]}
    else:
        groups = _row_groups(path, split_tuples)  # (N,) group of each row
        chosen = _pick(rng, int(groups.max()) + 1, test_fraction, "rollouts" if split_tuples else "tuples")
        row_split[np.isin(groups, chosen), 0] = 1.0
        objects = [dict(o, split="train") for o in m["objects"]]
        what = {"test_rows": int(row_split.sum()), "test_groups": len(chosen)}
    arrays = dict(store.specs)
    values = {}
    if by == "row" or spec is not None:
        arrays[SPLIT_ARRAY] = ArraySpec((1,), "float32")
        values[SPLIT_ARRAY] = row_split
    options = {"by": by, "test": test, "test_fraction": test_fraction, "seed": seed, "split_tuples": split_tuples, **what}
    return write_derived(out, with_tables(m, objects), arrays, [Part(store, np.arange(n), values=values)],
                         "split", options, overwrite=overwrite)


def _pick(rng: np.random.Generator, n: int, fraction: float, what: str) -> list[int]:
    """A seeded random round(fraction * n) of range(n), at least 1 and at most n - 1, sorted."""
    if n < 2:
        raise InputError(f"cannot split {n} {what} into a train and a test part")
    k = min(n - 1, max(1, round(fraction * n)))
    return sorted(int(i) for i in rng.choice(n, size=k, replace=False))


def _row_groups(path: Path, split_tuples: bool) -> np.ndarray:
    """(N,) int: the affordance tuple of each row (data/tuples.py), or the row itself."""
    ro = load_rollouts(path)
    if split_tuples:
        return np.arange(ro.n)
    members, _ = build_tuples(ro).all_members  # (n_tuples, max_total) rows, -1 padded
    groups = np.empty(ro.n, np.int64)
    for g, rows in enumerate(members):
        groups[rows[rows >= 0]] = g
    return groups
