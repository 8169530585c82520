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

Self-description (for tools that open the store with plain zarr). Only rows ``[0, committed)`` of
any array hold data, ``committed`` being the root attribute ``affcli.committed`` (the group
``rollouts`` says so in its ``description`` attribute). Every array has zarr v3 ``dimension_names``,
the first always ``"rollout"``::

    agent, action, object, outcome, seed   ("rollout",)
    effect                                 ("rollout", "time", "effect_dim")
    depth                                  ("rollout", "y", "x")
    joints/<agent>                         ("rollout", "time", "joint")
    anything else (scenario extras)        ("rollout", "axis1", "axis2", ...)

and these attributes (schema ``affcli_schema`` = 1; keys not listed are absent)::

    affcli_schema  int        1, the version of this attribute schema
    description    str        what one row holds
    units          str        unit of every value: depth "m"; effect the manifest's effect.units
                              (e.g. "m", "N"); joints "mixed" (see column_units) or "rad"; codes
                              "code into manifest <table>"; absent where unknown (seed, extras)
    code_table     str        codes only: the manifest key that the codes index ("agents": the
                              order of its keys; roll's direction extra: "directions")
    effect_name    str        effect only: the manifest's effect.name (e.g. "object_displacement")
    column_names   list[str]  joints only: one per column, the manifest's agents[a].joints
    column_units   list[str]  joints only: "rad" for each arm joint angle, "1" for the column named
                              gripper_closure (the last one in affcli: 0 open .. 1 commanded fully
                              closed; see sim/robots.py)
    agent          str        joints only: the agent whose rows these are
    agent_code     int        joints only: that agent's code in rollouts/agent
    padding        str        joints only: rows whose rollouts/agent != agent_code are zero padding
                              (another agent acted)

They are written once at create (array metadata is never rewritten) and are pure metadata: data,
chunking and codecs are unchanged, and so is the manifest (no effect on ``config_hash``). Stores
written before they existed have none and are read and validated exactly as before.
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
from affcli.errors import InputError, StoreError

FORMAT = "affcli-dataset"
FORMAT_VERSION = 1

MANIFEST_ATTR = "affcli"  # root attribute that holds the manifest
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
    "n_rows", "committed", "arrays", "stats", "config_hash",
)
# Chunking: at most this many rows per chunk, and keep a chunk near or below this many bytes
# (a 128x128 float32 depth row is 64 KiB, so 64 rows make a 4 MiB chunk).
MAX_CHUNK_ROWS = 64
TARGET_CHUNK_BYTES = 8 * 2**20
STD_FLOOR = 1e-6
# Rows per block when scanning a whole array (stats, validate), to bound memory.
SCAN_ROWS = 256
# Version of the per-array attribute schema (module doc); absent on stores written before it.
ARRAY_SCHEMA = 1
# Row arrays whose values are codes into a manifest table.
CODE_TABLES = {"agent": "agents", "action": "actions", "object": "objects", "outcome": "outcomes"}
# Manifest tables that open() requires (the code arrays index them).
TABLE_KEYS = ("agents", "objects", "actions", "outcomes")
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
        if _occupied(path):
            shutil.rmtree(path)  # only reached for an affcli store with overwrite=True
        path.parent.mkdir(parents=True, exist_ok=True)

        full = dict(caller)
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
                attributes, dimension_names = _array_metadata(name, spec, full)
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
            raise StoreError(f"{path} is not a Zarr v3 group ({_error_text(err)})") from err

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
        store = cls(path, group, manifest, writable=writable)
        if check:
            problems = store._structure_problems() + _manifest_problems(manifest)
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
        self._manifest["committed"] = start + n
        self._write_manifest()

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
                f"{self.path}: array {ARRAYS_GROUP}/{name} cannot be read ({_error_text(err)}); the dataset "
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
        tables = _manifest_problems(self._manifest)  # includes "lacks" for the TABLE_KEYS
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
            problems += _stats_problems(m.get("stats"), self.specs)
        if problems:
            raise StoreError(f"{self.path} is not a valid affcli dataset:\n  - " + "\n  - ".join(problems))

    def _structure_problems(self) -> list[str]:
        """Manifest bookkeeping and on-disk arrays agree (cheap: metadata only)."""
        m = self._manifest
        problems: list[str] = []
        n_rows, committed = m.get("n_rows"), m.get("committed")
        if not _is_int(n_rows) or n_rows < 0:
            problems.append(f"manifest n_rows is {n_rows!r}, not a non-negative integer")
        if not _is_int(committed) or committed < 0 or (_is_int(n_rows) and committed > n_rows):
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
        m = self._manifest
        tables = {
            "agent": len(m.get("agents", {})),
            "action": len(m.get("actions", [])),
            "object": len(m.get("objects", [])),
            "outcome": len(m.get("outcomes", [])),
        }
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
                    if name in tables and block.size:
                        lo, hi = int(block.min()), int(block.max())
                        if lo < 0 or hi >= tables[name]:
                            problems.append(
                                f"{where}: {name} codes span {lo}..{hi}, the manifest table has {tables[name]} entries"
                            )
            except Exception as err:  # a damaged chunk fails to decode
                problems.append(f"array {ARRAYS_GROUP}/{name} cannot be read: {_error_text(err)}")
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
                    f"{self.path}: array {ARRAYS_GROUP}/{name} has unreadable metadata ({_error_text(err)})"
                ) from err
            if not isinstance(array, zarr.Array):
                raise StoreError(f"{self.path}: array {ARRAYS_GROUP}/{name} is missing")
            # Write chunks even when all zeros (e.g. padded joints of another agent), so that a
            # missing chunk file always means damage (see _missing_chunk_problems).
            self._arrays[name] = array.with_config({"write_empty_chunks": True})
        return self._arrays[name]

    def _write_manifest(self) -> None:
        try:
            self._group.attrs.put({MANIFEST_ATTR: self._manifest})
        except OSError as err:
            raise StoreError(f"cannot write the manifest of {self.path}: {err}") from err


# ---------------------------------------------------------------------- statistics


def compute_stats(store: DatasetStore) -> dict[str, Any]:
    """Per-channel mean/std/min/max over committed rows, for normalisation.

    effect: per dim over rows x time; joints/<agent>: per dof over that agent's rows only;
    depth: scalars over all pixels. std is floored at 1e-6 so that dividing by it is safe.
    """
    specs = store.specs
    agents = list(store.manifest["agents"])
    stats: dict[str, Any] = {}
    if "effect" in specs:
        dim = specs["effect"].shape[-1]
        stats["effect"] = _channel_stats((block for _, block in store.blocks("effect")), dim)
    if "depth" in specs:
        pixels = (block.reshape(-1, 1) for _, block in store.blocks("depth"))
        stats["depth"] = _channel_stats(pixels, 1, scalar=True)
    for code, agent in enumerate(agents):
        name = f"joints/{agent}"
        if name not in specs:
            continue

        def own_rows(name: str = name, code: int = code) -> Iterator[np.ndarray]:
            # Padded layout: keep only this agent's rows; the others are zeros.
            for start, block in store.blocks(name):
                codes = store.read("agent", slice(start, start + len(block)))
                yield block[codes == code]

        stats[name] = _channel_stats(own_rows(), specs[name].shape[-1])
    return stats


def _channel_stats(blocks: Iterator[np.ndarray], channels: int, scalar: bool = False) -> dict[str, Any]:
    """Stats per channel (last axis) over a stream of blocks (..., C); float64 sums keep precision."""
    count, total, total_sq = 0, None, None
    lo, hi = None, None
    for block in blocks:
        if block.size == 0:
            continue
        flat = block.reshape(-1, block.shape[-1]).astype(np.float64)  # (rows*time, C)
        count += len(flat)
        total = flat.sum(0) if total is None else total + flat.sum(0)
        total_sq = (flat**2).sum(0) if total_sq is None else total_sq + (flat**2).sum(0)
        lo = flat.min(0) if lo is None else np.minimum(lo, flat.min(0))
        hi = flat.max(0) if hi is None else np.maximum(hi, flat.max(0))
    if count == 0:
        # No rows (e.g. an agent that never acted): identity normalisation.
        mean, std = np.zeros(channels), np.ones(channels)
        lo, hi = np.zeros(channels), np.zeros(channels)
    else:
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean**2, 0.0))
    std = np.maximum(std, STD_FLOOR)

    def out(v: np.ndarray) -> Any:
        return float(v[0]) if scalar else [float(x) for x in v]

    return {"mean": out(mean), "std": out(std), "min": out(lo), "max": out(hi), "count": int(count)}


def _stats_problems(stats: Any, specs: dict[str, ArraySpec]) -> list[str]:
    if not isinstance(stats, dict) or not stats:
        return ["stats are missing (finalize computes them)"]
    problems = []
    for name in specs:
        if (name == "effect" or name == "depth" or name.startswith("joints/")) and name not in stats:
            problems.append(f"stats lack {name!r}")
    for name, entry in stats.items():
        values = _numbers(entry)
        if not values or not all(math.isfinite(v) for v in values):
            problems.append(f"stats for {name!r} are empty or not finite")
    return problems


def _numbers(obj: Any) -> list[float]:
    if isinstance(obj, bool):
        return []
    if isinstance(obj, int | float):
        return [float(obj)]
    if isinstance(obj, dict):
        return [v for value in obj.values() for v in _numbers(value)]
    if isinstance(obj, list):
        return [v for value in obj for v in _numbers(value)]
    return []


# ---------------------------------------------------------------------- helpers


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


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _error_text(err: BaseException, limit: int = 200) -> str:
    """``Type: message`` on one line (zarr and numcodecs messages may span lines), at most ~limit chars."""
    text = " ".join(str(err).split())
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _check_root_json(path: Path) -> None:
    """StoreError if the root zarr.json exists but is not a JSON object (zarr would fail obscurely)."""
    meta = path / "zarr.json"
    if not meta.is_file():
        return  # zarr.open_group reports "not a group here"
    try:
        root = json.loads(meta.read_bytes())
    except (OSError, ValueError) as err:
        raise StoreError(f"{path} is not a Zarr v3 group (zarr.json is not readable JSON: {_error_text(err)})") from err
    if not isinstance(root, dict):
        raise StoreError(
            f"{path} is not a Zarr v3 group (zarr.json holds a JSON {_json_kind(root)}, not an object)"
        )


def _json_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "object"
    if isinstance(value, list):
        return "list"
    if isinstance(value, str):
        return "string"
    if isinstance(value, bool) or value is None:
        return "literal"
    if isinstance(value, int | float):
        return "number"
    return type(value).__name__


def _manifest_problems(m: dict[str, Any]) -> list[str]:
    """The manifest tables have the shapes that readers rely on (cheap: the manifest only).

    agents: {name: {"dof": int >= 1, ...}} (codes index its key order); objects: [{"name": str, ...}];
    actions, outcomes: [str]; effect (if present): {...}; tuple_by (if present): [str].
    """
    problems: list[str] = []
    for key in TABLE_KEYS:
        if key not in m:
            problems.append(f"manifest lacks {key!r}")
    agents = m.get("agents")
    if "agents" in m:
        if not isinstance(agents, dict):
            problems.append(
                f"manifest agents is a JSON {_json_kind(agents)}, expected an object name -> {{dof, joints, ...}}"
            )
        else:
            arrays = m.get("arrays") if isinstance(m.get("arrays"), dict) else {}
            for name, entry in agents.items():
                if not isinstance(entry, dict) or not _is_int(entry.get("dof")) or entry["dof"] < 1:
                    dof = entry.get("dof") if isinstance(entry, dict) else None
                    problems.append(f"manifest agents[{name!r}] has no positive integer dof (got {dof!r})")
                    continue
                spec = arrays.get(f"joints/{name}")
                shape = spec.get("shape") if isinstance(spec, dict) else None
                if isinstance(shape, list) and shape and shape[-1] != entry["dof"]:
                    problems.append(
                        f"manifest agents[{name!r}] has dof {entry['dof']}, array joints/{name} has {shape[-1]} columns"
                    )
    objects = m.get("objects")
    if "objects" in m:
        if not isinstance(objects, list):
            problems.append(f"manifest objects is a JSON {_json_kind(objects)}, expected a list of {{name, ...}}")
        else:
            bad = [i for i, obj in enumerate(objects) if not isinstance(obj, dict) or not isinstance(obj.get("name"), str)]
            if bad:
                problems.append(f"manifest objects[{bad[0]}] is not an object with a string name")
    for key in ("actions", "outcomes"):
        table = m.get(key)
        if key in m and (not isinstance(table, list) or not all(isinstance(x, str) for x in table)):
            problems.append(f"manifest {key} is not a list of names")
    if "effect" in m and not isinstance(m["effect"], dict):
        problems.append(f"manifest effect is a JSON {_json_kind(m['effect'])}, expected an object {{name, units, dim}}")
    elif "effect" in m and "dim" in m["effect"] and not (_is_int(m["effect"]["dim"]) and m["effect"]["dim"] >= 1):
        problems.append(f"manifest effect dim is {m['effect']['dim']!r}, expected a positive integer")
    if "T" in m and not (_is_int(m["T"]) and m["T"] >= 1):
        problems.append(f"manifest T is {m['T']!r}, expected a positive integer (time points per trajectory)")
    size = m.get("image_size")
    if "image_size" in m and not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) and v >= 1 for v in size)):
        problems.append(f"manifest image_size is {size!r}, expected [H, W] of positive integers")
    if "tuple_by" in m and (not isinstance(m["tuple_by"], list) or not all(isinstance(x, str) for x in m["tuple_by"])):
        problems.append("manifest tuple_by is not a list of key names")
    return problems


def _array_metadata(name: str, spec: ArraySpec, manifest: dict[str, Any]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """(attributes, dimension_names) of one array, per the schema in the module doc."""
    ndim = len(spec.shape)
    dims: tuple[str, ...] = ("rollout", *(f"axis{i}" for i in range(1, ndim + 1)))
    attrs: dict[str, Any] = {"affcli_schema": ARRAY_SCHEMA}
    agents = manifest.get("agents") if isinstance(manifest.get("agents"), dict) else {}
    tuple_by = manifest.get("tuple_by") if isinstance(manifest.get("tuple_by"), list) else []
    table = CODE_TABLES.get(name)
    if table is None and name in tuple_by and isinstance(manifest.get(f"{name}s"), list):
        table = f"{name}s"  # a scenario's task code, e.g. roll's direction -> manifest["directions"]
    if table is not None:
        if ndim == 0:
            dims = ("rollout",)
        order = " (the order of its keys)" if table == "agents" else ""
        attrs.update(
            description=f"per-rollout {name} code: index into the manifest table {table!r}{order}, "
            f"root attribute {MANIFEST_ATTR}.{table}",
            units=f"code into manifest {table}",
            code_table=table,
        )
    elif name == "seed" and ndim == 0:
        attrs["description"] = "per-rollout RNG seed (derived from the manifest seed and the row index)"
    elif name == "effect" and ndim == 2:
        dims = ("rollout", "time", "effect_dim")
        info = manifest.get("effect") if isinstance(manifest.get("effect"), dict) else {}
        effect_name = info.get("name") if isinstance(info.get("name"), str) else "effect"
        attrs["description"] = (
            f"effect trajectory {effect_name!r}: {spec.shape[0]} samples evenly spread over each rollout "
            f"(normalised time 0..1), {spec.shape[1]} components"
        )
        attrs["effect_name"] = effect_name
        if isinstance(info.get("units"), str):
            attrs["units"] = info["units"]
    elif name == "depth" and ndim == 2:
        dims = ("rollout", "y", "x")
        attrs.update(
            description="depth image of the scene before the action, metres along the camera's optical axis "
            "(rendered without the robot)",
            units="m",
        )
    elif name.startswith("joints/") and ndim == 2:
        dims = ("rollout", "time", "joint")
        agent = name.removeprefix("joints/")
        dof = spec.shape[1]
        entry = agents.get(agent) if isinstance(agents.get(agent), dict) else {}
        names = entry.get("joints")
        if not (isinstance(names, list) and len(names) == dof and all(isinstance(n, str) for n in names)):
            # affcli's convention (sim/robots.py): arm joints, then the gripper closure
            names = [*(f"joint{i}" for i in range(dof - 1)), "gripper_closure"][:dof]
        # every affcli arm joint is revolute (rad); the closure is a fraction (0 open .. 1 closed)
        units = ["1" if n == "gripper_closure" else "rad" for n in names]
        closure = " and the gripper closure (0 open .. 1 commanded fully closed)" if "1" in units else ""
        attrs.update(
            description=(
                f"action trajectory of {agent}: {spec.shape[0]} samples evenly spread over each rollout "
                f"(normalised time 0..1) of the measured arm joint angles (rad){closure}, one column each "
                f"(see column_names)"
            ),
            units="mixed" if len(set(units)) > 1 else units[0] if units else "rad",
            column_names=list(names),
            column_units=units,
            agent=agent,
        )
        if agent in agents:
            code = list(agents).index(agent)
            attrs.update(
                agent_code=code,
                padding=f"rows whose rollouts/agent != {code} are zero padding (another agent acted)",
            )
    else:
        scenario = manifest.get("scenario")
        attrs["description"] = f"scenario-specific per-rollout array {name!r} (scenario {scenario!r})"
    return attrs, dims


def _check_writable(path: Path) -> None:
    """Fail before writing anything if path (or its nearest existing ancestor) is not writable."""
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise StoreError(f"cannot create {path}: {parent} is not a directory")
    # The parent must take new entries (create, overwrite); an existing store must take new chunks.
    for target in (parent, path) if path.is_dir() else (parent,):
        if not os.access(target, os.W_OK | os.X_OK):
            raise StoreError(f"cannot write {path}: {target} is not writable")
