"""The dataset store: one Zarr v3 group per collected scenario (docs/reliability.md for its guarantees).

Layout on disk (a LocalStore directory, e.g. ``datasets/grasp.zarr``)::

    zarr.json                 root group; attribute "affcli" holds the manifest (JSON)
    rollouts/agent            (N,)             int codes into list(manifest["agents"])
    rollouts/action           (N,)             int codes into manifest["actions"]
    rollouts/object           (N,)             int codes into manifest["objects"]
    rollouts/outcome          (N,)             int codes into manifest["outcomes"]
    rollouts/effect           (N, T, d_effect)
    rollouts/depth            (N, H, W)        float32 metres
    rollouts/joints/<agent>   (N, T, dof)      rows of the other agents are zeros ("padded")
    rollouts/commanded/<agent> or measured/<agent>   (N, T, dof)   the recording joints/ does not hold
    ...                       whatever a scenario adds, one row per rollout

Every array is pre-sized to ``n_rows`` at create and chunked along rows only (whole rows per chunk).

Commit protocol. ``append`` first writes the new rows of every array, then rewrites the root
attributes with ``committed += n``. Zarr >= 3.1's LocalStore writes each key (chunk or zarr.json)
to a temporary file and renames it into place, so every single write is atomic. A process killed
in the middle of an append therefore leaves, at worst, rows at or past ``committed`` with partial
content; nothing ever reads them and the next append overwrites them. A chunk that mixes committed
and new rows is replaced as a whole, so its committed rows are identical in the old and new version.

Single writer only: exactly one process (the collector's main process) may append to a store.
Two writers would race on the read-modify-write of shared chunks and of the manifest.

Self-description for other tools (dimension names, units, padding): affcli/data/manifest.py.
Normalisation statistics: affcli/data/stats.py.
"""

from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import json
import math
import os
import shutil
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.storage import LocalStore

from affcli import __version__
from affcli.data.manifest import ARRAY_SCHEMA, MANIFEST_ATTR, TABLE_KEYS, array_metadata, code_table_sizes, is_int, json_kind, manifest_problems
from affcli.data.schema import check_schema_version, upgrade_manifest
from affcli.data.stats import compute_stats, stats_problems
from affcli.errors import InputError, StoreError, error_text
from affcli.io import nearest_existing

FORMAT = "affcli-dataset"
FORMAT_VERSION = 1

ARRAYS_GROUP = "rollouts"
# Keys of the caller's manifest that define "the same collection run": resume only continues a
# store whose hash over these matches.
HASHED_KEYS = ("scenario", "config", "seed", "T", "image_size")
# Keys the caller must supply; the store reads the tables to turn codes into names.
REQUIRED_KEYS = (
    "scenario", "config", "agents", "objects", "actions", "outcomes",
    "effect", "T", "image_size", "seed", "pybullet_version",
)
# Keys the store owns: whatever the caller puts there is replaced.
OWNED_KEYS = (
    "format", "format_version", "affcli_version", "zarr_version", "created", "status",
    "n_rows", "committed", "arrays", "stats", "config_hash", "schema_version",
)
# Chunking: at most this many rows per chunk, and keep a chunk near or below this many bytes
# (a 128x128 float32 depth row is 64 KiB, so 64 rows make a 4 MiB chunk).
MAX_CHUNK_ROWS = 64
TARGET_CHUNK_BYTES = 8 * 2**20
# Rows per block when scanning a whole array (stats, validate), to bound memory.
SCAN_ROWS = 256
# At most this many problems are spelled out in open()'s one-line refusal.
OPEN_PROBLEMS_SHOWN = 5


@dataclass(frozen=True)
class ArraySpec:
    """Per-row shape and dtype of one array, e.g. ``ArraySpec((T, 3), "float32")`` for effect."""

    shape: tuple[int, ...]
    dtype: str

    def __post_init__(self) -> None:
        # Normalise so that specs compare equal whether they came from code or from JSON
        # (lists vs tuples, "f4" vs "float32").
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))
        try:
            dt = np.dtype(self.dtype)
        except TypeError as err:
            raise InputError(f"unknown dtype {self.dtype!r}") from err
        if dt.kind not in "biuf":
            raise InputError(f"dtype {dt.name!r} is not a plain numeric type (bool, int, uint, float)")
        object.__setattr__(self, "dtype", dt.name)

    def to_json(self) -> dict[str, Any]:
        return {"shape": list(self.shape), "dtype": self.dtype}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> ArraySpec:
        return cls(tuple(obj["shape"]), str(obj["dtype"]))


def config_hash(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of the keys that identify a collection run (HASHED_KEYS)."""
    subset = {key: manifest.get(key) for key in HASHED_KEYS}
    text = json.dumps(_plain_json(subset), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class DatasetStore:
    """A dataset store on disk. Build one with ``create``, ``open`` or ``open_or_resume``."""

    def __init__(self, path: Path, group: zarr.Group, manifest: dict[str, Any], writable: bool) -> None:
        # Private: the classmethods check the store before handing it out.
        self.path = path
        self._group = group
        self._manifest = manifest
        self._writable = writable
        self._arrays: dict[str, zarr.Array] = {}

    # ------------------------------------------------------------------ construction

    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        manifest: dict[str, Any],
        arrays: dict[str, ArraySpec],
        n_rows: int,
        overwrite: bool = False,
    ) -> DatasetStore:
        """Create a new, empty store (status "writing", committed 0) with every array pre-sized."""
        path = Path(path)
        caller = _check_manifest_input(manifest)
        arrays = _check_arrays_input(arrays)
        if not isinstance(n_rows, int | np.integer) or isinstance(n_rows, bool) or n_rows < 0:
            raise InputError(f"n_rows must be a non-negative integer, got {n_rows!r}")
        n_rows = int(n_rows)

        check_output(path, overwrite)
        if _occupied(path):
            shutil.rmtree(path)  # only reached for an affcli store with overwrite=True
        path.parent.mkdir(parents=True, exist_ok=True)

        full = upgrade_manifest(caller)  # new stores state the current schema (data/schema.py)
        full.update(
            format=FORMAT,
            format_version=FORMAT_VERSION,
            affcli_version=__version__,
            zarr_version=zarr.__version__,
            created=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            status="writing",
            n_rows=n_rows,
            committed=0,
            arrays={name: spec.to_json() for name, spec in arrays.items()},
            config_hash=config_hash(caller),
        )
        full.pop("stats", None)

        try:
            group = zarr.open_group(LocalStore(path), mode="w-", zarr_format=3)
            # The manifest goes first: a crash while creating arrays leaves a store that is
            # recognisably ours (committed 0), which open_or_resume simply recreates.
            group.attrs.put({MANIFEST_ATTR: full})
            group.create_group(ARRAYS_GROUP, attributes={
                "affcli_schema": ARRAY_SCHEMA,
                "description": (
                    "one row per rollout along axis 0 of every array; only rows [0, committed) hold data, "
                    f"committed being the root attribute {MANIFEST_ATTR}.committed"
                ),
            })
            for name, spec in arrays.items():
                row_bytes = max(1, math.prod(spec.shape) * np.dtype(spec.dtype).itemsize)
                chunk_rows = max(1, min(MAX_CHUNK_ROWS, TARGET_CHUNK_BYTES // row_bytes, n_rows or 1))
                attributes, dimension_names = array_metadata(name, spec, full)
                group.create_array(
                    f"{ARRAYS_GROUP}/{name}",
                    shape=(n_rows, *spec.shape),
                    chunks=(chunk_rows, *spec.shape),  # whole rows per chunk
                    dtype=spec.dtype,
                    fill_value=0,
                    dimension_names=dimension_names,  # metadata only: data and chunks are unaffected
                    attributes=attributes,
                )
        except OSError as err:
            raise StoreError(f"cannot create dataset at {path}: {err}") from err
        return cls(path, group, full, writable=True)

    @classmethod
    def open(cls, path: str | os.PathLike[str], writable: bool = False, check: bool = True) -> DatasetStore:
        """Open an existing store. StoreError if missing, not Zarr v3, not ours, or broken.

        The checks are cheap (metadata and file sizes, no chunk is decoded): the manifest's shape
        (tables, counters), every array against the manifest, and every chunk file of the committed
        rows exists and is not empty (zarr would read a missing chunk as zeros). Damage inside a chunk
        shows when it is read: ``read`` raises StoreError. ``check=False`` skips all of this, for
        ``validate``, which lists every problem instead of the first few.
        """
        path = Path(path)
        if not path.exists():
            raise StoreError(f"no dataset at {path}")
        if not path.is_dir():
            raise StoreError(f"{path} is not a dataset (a Zarr v3 directory store); it is a file")
        _check_root_json(path)
        try:
            group = zarr.open_group(
                LocalStore(path, read_only=not writable),
                mode="r+" if writable else "r",
                zarr_format=3,
                use_consolidated=False,
            )
            attrs = dict(group.attrs)
        except Exception as err:  # zarr raises several types for "not a group here"
            raise StoreError(f"{path} is not a Zarr v3 group ({error_text(err)})") from err

        manifest = attrs.get(MANIFEST_ATTR)
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise StoreError(f"{path} is not an affcli dataset (no {MANIFEST_ATTR!r} manifest in its root attributes)")
        manifest = copy.deepcopy(manifest)
        version = manifest.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
            raise StoreError(
                f"{path}: dataset format version {version!r} is not supported "
                f"(this affcli {__version__} reads version {FORMAT_VERSION})"
            )
        check_schema_version(path, manifest)
        store = cls(path, group, manifest, writable=writable)
        if check:
            problems = store._structure_problems() + manifest_problems(manifest)
            if not problems:  # the chunk check needs arrays that match the manifest
                problems = store._missing_chunk_problems()
            if problems:
                shown = problems[:OPEN_PROBLEMS_SHOWN]
                if len(problems) > len(shown):
                    shown.append(f"and {len(problems) - len(shown)} more")
                raise StoreError(
                    f"{path} is a corrupt affcli dataset: {'; '.join(shown)}; "
                    f"run `affcli dataset validate {path}` for a full report"
                )
        return store

    @classmethod
    def open_or_resume(
        cls,
        path: str | os.PathLike[str],
        manifest: dict[str, Any],
        arrays: dict[str, ArraySpec],
        n_rows: int,
        overwrite: bool = False,
    ) -> DatasetStore:
        """Create the store, or reopen an interrupted run of the same collection to append from ``committed``."""
        path = Path(path)
        if not _occupied(path):
            return cls.create(path, manifest, arrays, n_rows)
        held = _read_manifest_or_none(path)
        if held is None:
            # Never delete something we did not write, whatever the flags say.
            raise StoreError(f"{path} exists and is not an affcli dataset; refusing to overwrite it")
        if overwrite:
            return cls.create(path, manifest, arrays, n_rows, overwrite=True)

        caller = _check_manifest_input(manifest)
        arrays = _check_arrays_input(arrays)
        if held.get("status") == "complete":
            raise StoreError(f"{path} is already complete; use --overwrite to replace it")
        same_run = (
            held.get("config_hash") == config_hash(caller)
            and held.get("arrays") == {name: spec.to_json() for name, spec in arrays.items()}
            and held.get("n_rows") == n_rows
        )
        if not same_run:
            raise StoreError(
                f"{path} holds an unfinished dataset of scenario {held.get('scenario')!r} collected with a "
                f"different configuration (config, seed, T, image size, arrays or row count differ); "
                f"use --overwrite to replace it or choose another --out"
            )
        if held.get("committed") == 0:
            # Nothing to keep, and a crash during create may have left arrays missing: start afresh.
            return cls.create(path, manifest, arrays, n_rows, overwrite=True)
        _check_writable(path)
        return cls.open(path, writable=True)

    # ------------------------------------------------------------------ manifest views

    @property
    def manifest(self) -> dict[str, Any]:
        return copy.deepcopy(self._manifest)

    @property
    def committed(self) -> int:
        return int(self._manifest["committed"])

    @property
    def n_rows(self) -> int:
        return int(self._manifest["n_rows"])

    @property
    def complete(self) -> bool:
        return self._manifest.get("status") == "complete"

    @property
    def specs(self) -> dict[str, ArraySpec]:
        """Array name -> per-row spec, as recorded in the manifest."""
        return {name: ArraySpec.from_json(obj) for name, obj in self._manifest["arrays"].items()}

    # ------------------------------------------------------------------ writing

    def append(self, rows: dict[str, np.ndarray]) -> None:
        """Write rows [committed, committed + n) of every array, then commit them (see module doc)."""
        if not self._writable:
            raise StoreError(f"{self.path} was opened read-only")
        if self.complete:
            raise StoreError(f"{self.path} is complete; it takes no more rows")
        specs = self.specs
        missing = sorted(set(specs) - set(rows))
        extra = sorted(set(rows) - set(specs))
        if missing or extra:
            raise InputError(
                f"append needs exactly the store's arrays; missing {missing}, unexpected {extra}"
            )
        data = {name: _check_rows(name, rows[name], spec) for name, spec in specs.items()}
        counts = {name: len(block) for name, block in data.items()}
        n = next(iter(counts.values()), 0)
        if len(set(counts.values())) > 1:
            raise InputError(f"append got different row counts per array: {counts}")
        if n == 0:
            return
        start = self.committed
        if start + n > self.n_rows:
            raise StoreError(
                f"{self.path}: appending {n} rows to {start} committed would exceed the planned {self.n_rows}"
            )
        for name, block in data.items():
            self._array(name)[start : start + n] = block
        # Only now the marker: until this single atomic write lands, the rows above do not exist.
        # The in-memory count follows only once it has landed: a Ctrl-C between the two then leaves
        # this object behind the disk, never ahead of it, and the caller's retry of the same rows
        # rewrites them in place (affcli/collect.py:_commit) instead of skipping rows never committed.
        manifest = {**self._manifest, "committed": start + n}
        self._write_manifest(manifest)
        self._manifest = manifest

    def finalize(self, stats: dict[str, Any] | None = None) -> None:
        """Mark the store complete and record the normalisation stats (default: ``compute_stats``)."""
        if not self._writable:
            raise StoreError(f"{self.path} was opened read-only")
        if self.committed != self.n_rows:
            raise StoreError(
                f"{self.path}: cannot finalize with {self.committed} of {self.n_rows} rows committed"
            )
        stats = compute_stats(self) if stats is None else stats
        self._manifest["stats"] = _plain_json(stats)
        self._manifest["status"] = "complete"
        self._write_manifest()

    def upgrade(self) -> None:
        """Rewrite the manifest as the current schema version (data/schema.py) in one atomic write:
        until it lands the store is the old version, after it the new one; no row is touched."""
        if not self._writable:
            raise StoreError(f"{self.path} was opened read-only")
        self._manifest = upgrade_manifest(self._manifest)
        self._write_manifest()

    # ------------------------------------------------------------------ reading

    def read(self, name: str, rows: slice | np.ndarray | list[int] | None = None) -> np.ndarray:
        """Committed rows of one array: all of them, a slice, or an index array (in range(committed)).

        StoreError (one line, naming the array) if a chunk holding them cannot be decoded."""
        try:
            return self._read(name, rows)
        except (StoreError, InputError):
            raise
        except Exception as err:  # zarr / numcodecs: a truncated or overwritten chunk fails to decode
            raise StoreError(
                f"{self.path}: array {ARRAYS_GROUP}/{name} cannot be read ({error_text(err)}); the dataset "
                f"is damaged, run `affcli dataset validate {self.path}`"
            ) from err

    def _read(self, name: str, rows: slice | np.ndarray | list[int] | None = None) -> np.ndarray:
        """``read`` without turning decode errors into StoreError."""
        array = self._array(name)
        committed = self.committed
        if rows is None:
            return array[:committed]
        if isinstance(rows, slice):
            start, stop, step = rows.indices(committed)
            if step == 1:
                return array[start:max(start, stop)]
            rows = np.arange(start, stop, step)
        index = np.asarray(rows)
        if index.dtype == bool:
            if index.shape != (committed,):
                raise InputError(f"a boolean row mask must have shape ({committed},), got {index.shape}")
            index = np.flatnonzero(index)
        if index.ndim != 1 or (index.size and index.dtype.kind not in "iu"):
            raise InputError(f"rows must be a slice or a 1-d integer index array, got {rows!r}")
        index = index.astype(np.int64)
        bad = index[(index < 0) | (index >= committed)]
        if bad.size:
            raise InputError(f"row {int(bad[0])} is out of range: {self.path} has {committed} committed rows")
        if index.size == 0:
            return np.zeros((0, *array.shape[1:]), dtype=array.dtype)
        return array.oindex[index]

    def blocks(self, name: str, block_rows: int = SCAN_ROWS) -> Iterator[tuple[int, np.ndarray]]:
        """(first_row, rows) blocks of the committed rows of one array, to scan without loading it all."""
        for start in range(0, self.committed, block_rows):
            yield start, self.read(name, slice(start, start + block_rows))

    # ------------------------------------------------------------------ checking

    def validate(self) -> None:
        """Check everything; one StoreError that lists every problem found."""
        structure = self._structure_problems()
        tables = manifest_problems(self._manifest)  # includes "lacks" for the TABLE_KEYS
        problems = structure + tables
        m = self._manifest
        if m.get("status") != "complete":
            problems.append(f"status is {m.get('status')!r}, not 'complete' (collection unfinished?)")
        if m.get("committed") != m.get("n_rows"):
            problems.append(f"{m.get('committed')} of {m.get('n_rows')} planned rows committed")
        for key in REQUIRED_KEYS:
            if key not in m and key not in TABLE_KEYS:
                problems.append(f"manifest lacks {key!r}")
        if not structure and not tables:  # content checks need arrays and tables that match the manifest
            problems += self._missing_chunk_problems()
            problems += self._content_problems()
            problems += stats_problems(m.get("stats"), self.specs)
        if problems:
            raise StoreError(f"{self.path} is not a valid affcli dataset:\n  - " + "\n  - ".join(problems))

    def _structure_problems(self) -> list[str]:
        """Manifest bookkeeping and on-disk arrays agree (cheap: metadata only)."""
        m = self._manifest
        problems: list[str] = []
        n_rows, committed = m.get("n_rows"), m.get("committed")
        if not is_int(n_rows) or n_rows < 0:
            problems.append(f"manifest n_rows is {n_rows!r}, not a non-negative integer")
        if not is_int(committed) or committed < 0 or (is_int(n_rows) and committed > n_rows):
            problems.append(f"manifest committed is {committed!r}, not an integer in 0..n_rows ({n_rows!r})")
        if m.get("status") not in ("writing", "complete"):
            problems.append(f"manifest status is {m.get('status')!r}")
        arrays = m.get("arrays")
        if not isinstance(arrays, dict) or not arrays:
            return problems + ["manifest has no 'arrays' table"]
        for name, obj in arrays.items():
            try:
                spec = ArraySpec.from_json(obj)
            except Exception:
                problems.append(f"manifest entry for array {name!r} is malformed: {obj!r}")
                continue
            try:
                array = self._array(name)
            except StoreError as err:
                problems.append(str(err).removeprefix(f"{self.path}: "))
                continue
            want_shape = (n_rows, *spec.shape)
            if tuple(array.shape) != want_shape or array.dtype != np.dtype(spec.dtype):
                problems.append(
                    f"array {ARRAYS_GROUP}/{name} is {tuple(array.shape)} {array.dtype}, "
                    f"manifest says {want_shape} {spec.dtype}"
                )
            elif array.chunks[1:] != spec.shape:
                problems.append(f"array {ARRAYS_GROUP}/{name} is not chunked by whole rows: {array.chunks}")
        return problems

    def _missing_chunk_problems(self) -> list[str]:
        """Every chunk file of the committed rows exists and is not empty (one stat per chunk)."""
        # Zarr reads a missing chunk as fill values without complaint, so look for the files.
        # An encoded chunk (bytes + zstd) is never empty: a zero-byte file is a truncated one.
        problems = []
        for name, spec in self.specs.items():
            if math.prod(spec.shape) == 0:
                continue  # rows without elements: zarr writes no chunks
            array = self._array(name)
            chunk_rows = array.chunks[0]
            zeros = (0,) * (array.ndim - 1)
            for c in range(math.ceil(self.committed / chunk_rows)):
                key = array.metadata.encode_chunk_key((c, *zeros))
                rows = f"{c * chunk_rows}..{min(self.committed, (c + 1) * chunk_rows) - 1}"
                try:
                    info = (self.path / ARRAYS_GROUP / name / key).stat()
                except OSError:
                    info = None
                if info is None or not stat.S_ISREG(info.st_mode):
                    problems.append(f"array {ARRAYS_GROUP}/{name}: chunk {key} (rows {rows}) is missing")
                elif info.st_size == 0:
                    problems.append(f"array {ARRAYS_GROUP}/{name}: chunk {key} (rows {rows}) is empty (0 bytes)")
        return problems

    def _content_problems(self) -> list[str]:
        """Values are readable, finite, and codes index their tables."""
        tables = code_table_sizes(self._manifest)
        problems = []
        for name in self.specs:
            try:
                for start in range(0, self.committed, SCAN_ROWS):
                    block = self._read(name, slice(start, start + SCAN_ROWS))
                    where = f"array {ARRAYS_GROUP}/{name} rows {start}..{start + len(block) - 1}"
                    if block.dtype.kind == "f" and not np.isfinite(block).all():
                        problems.append(f"{where}: non-finite values")
                    if name == "depth" and block.size and block.min() < 0:
                        problems.append(f"{where}: negative depth {float(block.min()):g} (metres from the camera)")
                    if name == "duration" and block.size and block.min() <= 0:
                        problems.append(f"{where}: a duration of {float(block.min()):g} s (a rollout's real length is > 0)")
                    if name in tables and block.size:
                        lo, hi = int(block.min()), int(block.max())
                        if lo < 0 or hi >= tables[name]:
                            problems.append(
                                f"{where}: {name} codes span {lo}..{hi}, the manifest table has {tables[name]} entries"
                            )
            except Exception as err:  # a damaged chunk fails to decode
                problems.append(f"array {ARRAYS_GROUP}/{name} cannot be read: {error_text(err)}")
        return problems

    # ------------------------------------------------------------------ internals

    def _array(self, name: str) -> zarr.Array:
        if name not in self._arrays:
            try:
                array = self._group[f"{ARRAYS_GROUP}/{name}"]
            except KeyError:
                array = None
            except Exception as err:  # e.g. its zarr.json is not valid array metadata
                raise StoreError(
                    f"{self.path}: array {ARRAYS_GROUP}/{name} has unreadable metadata ({error_text(err)})"
                ) from err
            if not isinstance(array, zarr.Array):
                raise StoreError(f"{self.path}: array {ARRAYS_GROUP}/{name} is missing")
            # Write chunks even when all zeros (e.g. padded joints of another agent), so that a
            # missing chunk file always means damage (see _missing_chunk_problems).
            self._arrays[name] = array.with_config({"write_empty_chunks": True})
        return self._arrays[name]

    def _write_manifest(self, manifest: dict[str, Any] | None = None) -> None:
        try:
            self._group.attrs.put({MANIFEST_ATTR: self._manifest if manifest is None else manifest})
        except OSError as err:
            raise StoreError(f"cannot write the manifest of {self.path}: {err}") from err


# ---------------------------------------------------------------------- helpers


def check_output(path: Path, overwrite: bool) -> None:
    """StoreError unless a new store may be written at path: free, or (with overwrite) an affcli
    store holding nothing affcli did not write; and its folder is writable. Nothing is changed."""
    path = Path(path)
    if _occupied(path):
        if _read_manifest_or_none(path) is None:
            raise StoreError(f"{path} exists and is not an affcli dataset; refusing to overwrite it")
        if not overwrite:
            raise StoreError(f"{path} already exists; use --overwrite to replace it")
        foreign = _foreign_entries(path)
        if foreign:
            raise StoreError(f"{path} holds files that affcli did not write ({', '.join(foreign[:3])}); "
                             "refusing to delete them: move them out or choose another --out")
    _check_writable(path)


def _check_manifest_input(manifest: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(manifest, dict):
        raise InputError(f"the manifest must be a dict, got {type(manifest).__name__}")
    missing = [key for key in REQUIRED_KEYS if key not in manifest]
    if missing:
        raise InputError(f"the manifest lacks {missing}")
    caller = {key: value for key, value in manifest.items() if key not in OWNED_KEYS}
    try:
        return _plain_json(caller)
    except TypeError as err:
        raise InputError(f"the manifest is not JSON-serialisable: {err}") from err


def _check_arrays_input(arrays: dict[str, ArraySpec]) -> dict[str, ArraySpec]:
    if not arrays:
        raise InputError("a dataset needs at least one array")
    out = {}
    for name, spec in arrays.items():
        if not name or any(part in ("", ".", "..") for part in name.split("/")):
            raise InputError(f"bad array name {name!r}")
        out[name] = spec if isinstance(spec, ArraySpec) else ArraySpec(*spec)
    return out


def _check_rows(name: str, rows: Any, spec: ArraySpec) -> np.ndarray:
    """One array's new rows as (n, *spec.shape) of spec.dtype; InputError if they do not fit."""
    block = np.asarray(rows)
    if block.ndim != 1 + len(spec.shape) or block.shape[1:] != spec.shape:
        raise InputError(
            f"array {name!r}: rows have shape {block.shape}, expected (n, {', '.join(map(str, spec.shape))})"
            if spec.shape
            else f"array {name!r}: rows have shape {block.shape}, expected (n,)"
        )
    dtype = np.dtype(spec.dtype)
    if block.size and block.dtype.kind == "f" and not np.isfinite(block).all():
        raise InputError(f"array {name!r}: rows contain NaN or infinite values")
    # Accept e.g. float64 for a float32 array or int64 for int16, but never float -> int.
    if not np.can_cast(block.dtype, dtype, casting="same_kind"):
        raise InputError(f"array {name!r}: rows of dtype {block.dtype} cannot be stored as {dtype}")
    if dtype.kind in "iu" and block.size:
        info = np.iinfo(dtype)
        if block.min() < info.min or block.max() > info.max:
            raise InputError(f"array {name!r}: values {block.min()}..{block.max()} do not fit {dtype}")
    return block.astype(dtype, copy=False)


def _plain_json(obj: Any) -> Any:
    """A deep copy with numpy scalars/arrays turned into Python numbers/lists (TypeError otherwise)."""
    return json.loads(json.dumps(obj, default=_json_default))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic | np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _occupied(path: Path) -> bool:
    """Something is at path (an empty directory counts as free)."""
    if path.is_dir():
        return any(path.iterdir())
    return path.exists() or path.is_symlink()


def _foreign_entries(path: Path) -> list[str]:
    """Entries of a store folder that a store does not consist of: a group (the root, rollouts/,
    rollouts/joints/) holds only its zarr.json and child nodes (folders with a zarr.json); an
    array's folder (zarr.json + chunks) is not looked into."""
    foreign: list[str] = []

    def walk(group: Path, prefix: str) -> None:
        for entry in sorted(group.iterdir()):
            meta = entry / "zarr.json"
            if entry.name == "zarr.json":
                continue
            if entry.is_dir() and meta.is_file():
                try:
                    kind = json.loads(meta.read_text()).get("node_type")
                except (OSError, ValueError, AttributeError):
                    kind = None
                if kind == "group":
                    walk(entry, f"{prefix}{entry.name}/")
                continue
            foreign.append(prefix + entry.name)

    walk(path, "")
    return foreign


def _read_manifest_or_none(path: Path) -> dict[str, Any] | None:
    """The manifest if path is an affcli store, else None (foreign file or directory)."""
    meta = path / "zarr.json"
    if not path.is_dir() or not meta.is_file():
        return None
    try:
        root = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(root, dict) or root.get("zarr_format") != 3 or root.get("node_type") != "group":
        return None
    attributes = root.get("attributes", {})
    manifest = attributes.get(MANIFEST_ATTR) if isinstance(attributes, dict) else None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        return None
    return manifest


def _check_root_json(path: Path) -> None:
    """StoreError if the root zarr.json exists but is not a JSON object (zarr would fail obscurely)."""
    meta = path / "zarr.json"
    if not meta.is_file():
        return  # zarr.open_group reports "not a group here"
    try:
        root = json.loads(meta.read_bytes())
    except (OSError, ValueError) as err:
        raise StoreError(f"{path} is not a Zarr v3 group (zarr.json is not readable JSON: {error_text(err)})") from err
    if not isinstance(root, dict):
        raise StoreError(
            f"{path} is not a Zarr v3 group (zarr.json holds a JSON {json_kind(root)}, not an object)"
        )


def _check_writable(path: Path) -> None:
    """Fail before writing anything if path (or its nearest existing ancestor) is not writable."""
    parent = nearest_existing(path.absolute().parent)
    if not parent.is_dir():
        raise StoreError(f"cannot create {path}: {parent} is not a directory")
    # The parent must take new entries (create, overwrite); an existing store must take new chunks.
    for target in (parent, path) if path.is_dir() else (parent,):
        if not os.access(target, os.W_OK | os.X_OK):
            raise StoreError(f"cannot write {path}: {target} is not writable")
