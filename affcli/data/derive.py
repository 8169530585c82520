"""Derived stores: a new dataset store made of rows of existing ones (`affcli dataset merge`,
`filter`, `split`, `migrate --out`). The sources are only read; the new store records where each of
its rows came from in its manifest's ``derivation`` (docs/datasets.md).

Writing is all or nothing. The store is built through DatasetStore under a temporary name beside
``--out`` (``.NAME.tmp-PID``), finalized (its statistics computed over its own rows), and only then
renamed into place, under the writer lock of ``--out`` (affcli/lock.py). A failure or Ctrl-C before
the rename removes the temporary store and leaves ``--out`` as it was. With ``--overwrite`` an
existing store at ``--out`` (only an affcli store holding nothing else: store.check_output) is first
renamed aside to ``.NAME.old-PID``, then deleted; a crash in the instant between the two renames
leaves both complete stores under those names and none at ``--out``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from affcli.data.manifest import ACTION_ARRAYS
from affcli.data.rows import rows_text
from affcli.data.store import ArraySpec, DatasetStore, check_output
from affcli.errors import InputError, StoreError
from affcli.lock import writer_lock

COPY_ROWS = 256  # rows per append: bounds memory (a 64x64 depth row is 16 KiB)


@dataclass
class Part:
    """Rows of one source store, in the order they go into the derived store."""

    store: DatasetStore
    rows: np.ndarray  # (n,) int64 row indices of the source
    codes: dict[str, np.ndarray] = field(default_factory=dict)  # code array -> (source table size,) old code -> new
    values: dict[str, np.ndarray] = field(default_factory=dict)  # array -> (n, *shape) written instead of the source's


def manifest_hash(manifest: dict[str, Any]) -> str:
    """sha256 of the whole manifest's canonical JSON: unlike config_hash it tells apart two runs of
    the same collection (created, stats), so a source that was re-collected is noticed."""
    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def with_tables(manifest: dict[str, Any], objects: list[dict] | None = None,
                agents: dict[str, dict] | None = None) -> dict[str, Any]:
    """A copy of `manifest` with new object and agent tables, its recorded scenario config kept in
    step: executing a stored row looks its object up in config["objects"] by the row's code, and
    collect numbered agents in config["agents"] order (execution/simulate.py, collect.py)."""
    out = copy.deepcopy(manifest)
    if objects is not None:
        out["objects"] = copy.deepcopy(objects)
    if agents is not None:
        out["agents"] = copy.deepcopy(agents)
    cfg = out.get("config")
    if isinstance(cfg, dict):
        if isinstance(cfg.get("objects"), list):
            # the inverse of collect.layout's manifest entry: {name, **params, split}
            cfg["objects"] = [{"name": o["name"], **o.get("params", {}), "split": o.get("split", "train")}
                              for o in out["objects"]]
        if isinstance(cfg.get("agents"), list):
            cfg["agents"] = list(out["agents"])
    return out


def source_entry(part: Part) -> dict[str, Any]:
    """What the derived store records of one source: where, which version of it, which rows."""
    m = part.store.manifest
    entry = {
        "path": str(Path(part.store.path).resolve()),
        "config_hash": m.get("config_hash"),
        "manifest_hash": manifest_hash(m),
        "rows": rows_text(part.rows),
        "n": int(len(part.rows)),
    }
    if "derivation" in m:  # a source that was itself derived: its lineage travels along
        entry["derivation"] = m["derivation"]
    return entry


def write_derived(out: str | os.PathLike[str], manifest: dict[str, Any], arrays: dict[str, ArraySpec],
                  parts: list[Part], operation: str, options: dict[str, Any], overwrite: bool = False) -> DatasetStore:
    """Write the rows of `parts`, in order, as a new complete store at `out` (module doc); returns it opened.

    `arrays` are the new store's arrays. A part's source must hold each of them, except the action
    recordings of an agent it does not have (joints/<a>, ...), which are zero padding for its rows."""
    out = Path(out)
    for part in parts:
        source = Path(part.store.path).resolve()
        if out.resolve().is_relative_to(source):  # resolve(): a link to an input counts as the input
            raise InputError(f"--out {out} is (inside) one of the input stores; the inputs are never modified, "
                             "choose another --out")
        missing = [n for n in arrays if n not in part.store.specs and n.split("/")[0] not in ACTION_ARRAYS
                   and n not in part.values]
        if missing:
            raise StoreError(f"{part.store.path} lacks the arrays {missing}")
    n_rows = sum(len(p.rows) for p in parts)
    if n_rows == 0:
        raise InputError("no rollouts selected; refusing to write an empty store")
    manifest = dict(manifest, derivation={"operation": operation, "options": options,
                                          "sources": [source_entry(p) for p in parts]})

    def blocks() -> Iterator[dict[str, np.ndarray]]:
        for part in parts:
            for start in range(0, len(part.rows), COPY_ROWS):
                block = np.arange(start, min(start + COPY_ROWS, len(part.rows)))
                yield {name: _rows(part, name, spec, block) for name, spec in arrays.items()}

    return write_whole(out, manifest, arrays, n_rows, blocks(), f"the dataset {operation}", overwrite)


def write_whole(out: Path, manifest: dict[str, Any], arrays: dict[str, ArraySpec], n_rows: int,
                blocks: Iterable[dict[str, np.ndarray]], what: str, overwrite: bool = False) -> DatasetStore:
    """A new complete store at `out` from row blocks (module doc: all or nothing, under --out's
    writer lock); shared by the derived stores and `affcli dataset import`. Returns it opened."""
    check_output(out, overwrite)  # before any work: an existing --out without --overwrite is refused
    with writer_lock(out, what):
        check_output(out, overwrite)  # again under the lock: another writer may have finished meanwhile
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            store = DatasetStore.create(tmp, manifest, arrays, n_rows, overwrite=True)
            for block in blocks:
                store.append(block)
            store.finalize()  # statistics of the new store's own rows
            _swap_into_place(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return DatasetStore.open(out)


def _rows(part: Part, name: str, spec: ArraySpec, block: np.ndarray) -> np.ndarray:
    """(len(block), *spec.shape) values of array `name` for positions `block` of the part's rows."""
    if name in part.values:
        return part.values[name][block]
    if name not in part.store.specs:  # an agent this source lacks: its rows are another agent's, padding
        return np.zeros((len(block), *spec.shape), spec.dtype)
    values = part.store.read(name, part.rows[block])
    if name in part.codes:
        values = part.codes[name][values.astype(np.int64)]
    return values


def _swap_into_place(tmp: Path, out: Path) -> None:
    """Rename the finished store at tmp to out, replacing what check_output allowed to be replaced."""
    if out.is_dir() and not any(out.iterdir()):
        out.rmdir()  # an empty folder counts as free
    if not out.exists():
        os.rename(tmp, out)
        return
    aside = out.with_name(f".{out.name}.old-{os.getpid()}")
    os.rename(out, aside)
    os.rename(tmp, out)
    shutil.rmtree(aside)
