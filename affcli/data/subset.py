"""`affcli dataset filter`: the rows of one store that match every criterion given, as a new store.

Objects (a name or a family, as `affcli collect --objects`) and agents leave the tables too: the new
store is what `affcli collect` with those options would have written, codes renumbered, the other
agents' recordings dropped. Outcomes and rollout indices select rows only; every table stays, so an
object may be left with no rows (`affcli dataset info` shows it with none).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from affcli.data.derive import Part, with_tables, write_derived
from affcli.data.manifest import ACTION_ARRAYS
from affcli.data.rows import parse_rows
from affcli.data.store import DatasetStore
from affcli.data.tuples import select_objects
from affcli.errors import InputError, StoreError


@dataclass(frozen=True)
class RowFilter:
    """What to keep; None keeps everything on that axis."""

    objects: list[str] | None = None  # object names or families
    agents: list[str] | None = None
    outcomes: list[str] | None = None
    rollouts: str | None = None  # row list, e.g. "0:40,45" (data/rows.py)


def open_complete(path: Path) -> DatasetStore:
    """The store at path, which must be complete (a derived store copies finished collections only)."""
    store = DatasetStore.open(path)
    if not store.complete:
        raise StoreError(f"{store.path} is not complete; finish its collection first (re-run its collect command)")
    return store


def filter_store(path: Path, out: Path, keep: RowFilter, overwrite: bool = False) -> DatasetStore:
    """Write the rows of the store at `path` that `keep` selects to a new store at `out`."""
    store = open_complete(path)
    m = store.manifest
    n = store.committed
    mask = np.ones(n, bool)  # (N,) rows kept
    if keep.rollouts is not None:
        picked = np.zeros(n, bool)
        picked[parse_rows(keep.rollouts, n)] = True
        mask &= picked
    objects = list(range(len(m["objects"])))
    if keep.objects:
        objects = select_objects(m["objects"], keep.objects)
        mask &= np.isin(store.read("object"), objects)
    agents = list(m["agents"])
    if keep.agents:
        unknown = sorted(set(keep.agents) - set(agents))
        if unknown:
            raise InputError(f"unknown agent(s) {unknown}; the dataset has {agents}")
        agents = [a for a in agents if a in keep.agents]
        mask &= np.isin(store.read("agent"), [list(m["agents"]).index(a) for a in agents])
    if keep.outcomes:
        unknown = sorted(set(keep.outcomes) - set(m["outcomes"]))
        if unknown:
            raise InputError(f"unknown outcome(s) {unknown}; the dataset has {m['outcomes']}")
        mask &= np.isin(store.read("outcome"), [m["outcomes"].index(o) for o in keep.outcomes])
    rows = np.flatnonzero(mask)
    if rows.size == 0:
        raise InputError(f"no rollout of {store.path} matches the filter")

    # old code -> new code; a dropped entry's -1 is never looked up (its rows are not selected)
    codes = {"object": _renumber(len(m["objects"]), objects), "agent": _renumber(len(m["agents"]), [list(m["agents"]).index(a) for a in agents])}
    manifest = with_tables(m, [m["objects"][i] for i in objects], {a: m["agents"][a] for a in agents})
    arrays = {name: spec for name, spec in store.specs.items()
              if name.split("/")[0] not in ACTION_ARRAYS or name.split("/", 1)[1] in agents}
    options = {k: v for k, v in asdict(keep).items() if v is not None}
    return write_derived(out, manifest, arrays, [Part(store, rows, codes)], "filter", options, overwrite=overwrite)


def _renumber(size: int, kept: list[int]) -> np.ndarray:
    """(size,) new code of each old code: the position in `kept`, -1 for an entry dropped."""
    table = np.full(size, -1, np.int64)
    table[kept] = np.arange(len(kept))
    return table
