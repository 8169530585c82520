"""Where a run's tuples come from: a `DataSource` names rows of one dataset store (its training
split, its held-out split or all of it, optionally only some objects) together with the manifest
hash the store had when the run started, so a store that changed under a run is noticed."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from affcli.data.tuples import Rollouts, TupleSet, build_tuples, load_rollouts
from affcli.errors import InputError

ROWS = ("train", "test", "all", "fit", "val")  # fit = train minus val (Rollouts.val_mask)


def dataset_hash(ro: Rollouts) -> str:
    from affcli.data.store import config_hash

    return config_hash(ro.manifest)


def store_hash(path: str | Path) -> str:
    """dataset_hash of the store at `path`, from its manifest alone (no array is read): what a cache
    keyed by the store needs."""
    from affcli.data.store import DatasetStore, config_hash

    return config_hash(DatasetStore.open(path).manifest)


@dataclass(frozen=True)
class DataSource:
    """Rows of one dataset store: its training split, its held-out split or all of it, checked
    against the manifest hash it had when the run started; `objects` (indices) restricts the
    training rows to a subset of objects; `weight` is its share of each training batch. Rows "val" are the
    validation rows carved from the training split (Rollouts.val_mask: every `val_every`-th rollout
    of a group, or every training rollout of the objects `val_objects`) and "fit" the training rows
    without them."""

    path: str
    hash: str | None = None
    rows: str | None = None  # train | test | all; None for the run's dataset entry
    weight: float | None = None  # training sources only
    objects: list[int] | None = None
    val_every: int = 0  # rows "fit" / "val": the validation carve (0: no validation rows)
    val_objects: list[int] | None = None  # rows "fit" / "val": whole objects (indices) as the carve instead

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"path": self.path, "hash": self.hash}
        if self.rows is not None:
            out["rows"] = self.rows
        if self.weight is not None:
            out["weight"] = self.weight
        out["objects"] = self.objects
        if self.val_every:
            out["val_every"] = self.val_every
        if self.val_objects:
            out["val_objects"] = self.val_objects
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> DataSource:
        rows = obj.get("rows")
        if rows is not None and rows not in ROWS:
            raise ValueError(f"rows must be one of {ROWS}, got {rows!r}")
        objects, val_objects = obj.get("objects"), obj.get("val_objects")
        return cls(str(obj["path"]), obj.get("hash"), rows,
                   None if obj.get("weight") is None else float(obj["weight"]),
                   None if objects is None else [int(o) for o in objects], int(obj.get("val_every", 0)),
                   None if val_objects is None else [int(o) for o in val_objects])

    def with_rows(self, rows: str, weight: float | None = None) -> DataSource:
        return replace(self, rows=rows, weight=weight)

    @classmethod
    def of(cls, ro: Rollouts, objects: list[int] | None = None) -> DataSource:
        """The run's dataset entry for loaded rollouts (resolved path, current manifest hash)."""
        return cls(str(Path(ro.path).resolve()), dataset_hash(ro), objects=objects)


def source_tuples(src: DataSource, cache: dict, strict: bool = True) -> TupleSet:
    """The tuple set of one data source. A store whose manifest hash differs from the one recorded
    is refused when strict (training: resuming on other data would not be the same run), and only
    reported on stderr otherwise (evaluation on the store as it is now). `cache` (path -> Rollouts)
    loads each store once."""
    if src.path not in cache:
        cache[src.path] = load_rollouts(src.path)
    ro = cache[src.path]
    if src.hash and dataset_hash(ro) != src.hash:
        if strict:
            raise InputError(f"dataset {src.path} changed since this run started (manifest hash differs); "
                             "train a new run instead of resuming")
        import sys

        print(f"affcli: warning: dataset {src.path} changed since the run was trained (manifest hash differs); "
              "using it as it is now", file=sys.stderr)
    picked = source_rows(src, ro)
    if picked.size == 0:
        raise InputError(f"dataset {src.path} has no {src.rows or 'train'} rollouts")
    return build_tuples(ro, picked)


def source_rows(src: DataSource, ro: Rollouts) -> np.ndarray:
    """(n,) the store rows of a data source, in store order."""
    rows = src.rows or "train"
    train = ro.train_mask()
    if rows in ("fit", "val"):  # the carve is computed only for the sets that use it
        val = ro.val_mask(src.val_every, src.val_objects)
        mask = train & ~val if rows == "fit" else val
    else:
        mask = {"train": train, "test": ~train, "all": np.ones(ro.n, bool)}[rows]
    if rows in ("train", "fit", "val") and src.objects is not None:
        mask = mask & np.isin(ro.object, src.objects)
    return np.flatnonzero(mask)
