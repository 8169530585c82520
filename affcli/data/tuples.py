"""Affordance tuples (docs/architecture.md, "Vocabulary"): rollouts that share object, task and outcome, possibly from several
agents, are equivalent; training samples whole tuples so that the model learns one latent for all of
them. This module loads a dataset store into memory and groups its rows into tuples.

Datasets of this project are small (hundreds to a few thousand rollouts of 64x64 images and
100-step trajectories), so everything is held in memory as numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from affcli.data.manifest import code_table_sizes
from affcli.errors import InputError, StoreError, error_text

ROW_KEYS = ("agent", "action", "object", "outcome")  # int row arrays a tuple key may use


@dataclass
class Rollouts:
    """All committed rows of one dataset store, in memory."""

    path: Path
    manifest: dict
    agents: list[str]  # agent names in the manifest's order (codes of `agent`)
    agent: np.ndarray  # (N,) int agent code
    action: np.ndarray  # (N,) int
    object: np.ndarray  # (N,) int object index into manifest["objects"]
    outcome: np.ndarray  # (N,) int
    effect: np.ndarray  # (N, T, d_effect) physical units
    depth: np.ndarray  # (N, H, W) metres
    joints: dict[str, np.ndarray]  # agent -> (N, T, dof); rows of other agents are zeros
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # scenario arrays, (N, ...)

    @property
    def n(self) -> int:
        return len(self.agent)

    @property
    def duration(self) -> np.ndarray | None:
        """(N,) each rollout's real length in seconds, or None for a store recorded without it (its
        trajectories are on normalised time only)."""
        d = self.extras.get("duration")
        return None if d is None else d.reshape(self.n).astype(np.float64)

    def train_mask(self) -> np.ndarray:
        """(N,) bool: rows of the training split. Object split from the manifest; a scenario may
        also store a per-row `split` extra (0 train, 1 test) for held-out tasks of the same object."""
        splits = np.array([o.get("split", "train") == "train" for o in self.manifest["objects"]], bool)
        mask = splits[self.object]
        if "split" in self.extras:
            mask &= self.extras["split"].reshape(self.n) == 0
        return mask

    def val_mask(self, every: int, objects: list[int] | None = None) -> np.ndarray:
        """(N,) bool: the validation rows carved from the training split for checkpoint selection
        (never the held-out objects). With `objects` (indices): every training row of those objects,
        and `every` is not used. Otherwise training rows are grouped by object, agent and the tuple keys
        other than "rollout"; within each group, in row order, every `every`-th row (the every-th,
        2·every-th, ...) is validation. A group of fewer than `every` rows gives none, so a tuple never
        loses an agent it has only a few rollouts of; a scenario whose tuples are single rollouts
        (move) gives up every `every`-th rollout of each object (unseen targets of seen objects).
        every = 0: no validation rows."""
        if objects:
            return self.train_mask() & np.isin(self.object, objects)
        mask = np.zeros(self.n, bool)
        if every <= 0:
            return mask
        rows = np.flatnonzero(self.train_mask())
        keys = [k for k in tuple_keys(self) if k not in ("rollout", "object")]
        cols = [self.object[rows], self.agent[rows]]
        cols += [key_column(self, k, rows) for k in keys]
        _, group = np.unique(np.stack(cols, axis=1), axis=0, return_inverse=True)
        group = group.reshape(-1)
        rank = np.zeros(len(rows), np.int64)  # position of each row within its group, in row order
        seen: dict[int, int] = {}
        for i, g in enumerate(group):  # once per run, not in the training loop
            rank[i] = seen.get(int(g), 0)
            seen[int(g)] = rank[i] + 1
        mask[rows[rank % every == every - 1]] = True
        return mask


def load_rollouts(path: str | Path) -> Rollouts:
    """Read a complete dataset store into memory (StoreError if it is missing, unfinished or corrupt)."""
    from affcli.data.store import DatasetStore

    store = DatasetStore.open(path)
    if not store.complete:
        raise StoreError(f"{store.path} is not complete (status {store.manifest.get('status')!r}); "
                         "re-run its collect command to finish it")
    manifest = store.manifest
    agents = list(manifest["agents"])  # open() checked that the tables have the right shapes
    needed = [*ROW_KEYS, "effect", "depth", *(f"joints/{a}" for a in agents)]
    missing = [name for name in needed if name not in store.specs]
    if missing:
        raise StoreError(f"{store.path} is not a rollout dataset: it lacks the arrays {missing}")
    try:
        arrays = {name: store.read(name) for name in store.specs}  # StoreError if a chunk is damaged
    except StoreError:
        raise
    except Exception as err:  # anything else zarr may raise for a damaged store
        raise StoreError(
            f"{store.path}: cannot read its arrays ({error_text(err)}); "
            f"run `affcli dataset validate {store.path}`"
        ) from None
    validate = f"run `affcli dataset validate {store.path}`"
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise StoreError(f"{store.path}: array {name} holds NaN or inf values; {validate}")
    if "duration" in arrays and arrays["duration"].size and arrays["duration"].min() <= 0:
        raise StoreError(f"{store.path}: array duration holds a duration ≤ 0 s (each rollout's real length); {validate}")
    if arrays["depth"].size and arrays["depth"].min() < 0:
        raise StoreError(f"{store.path}: array depth holds negative values (metres from the camera); {validate}")
    for name, size in code_table_sizes(manifest).items():
        codes = arrays[name]
        if codes.size and (codes.min() < 0 or codes.max() >= size):
            raise StoreError(
                f"{store.path}: array {name} holds codes {int(codes.min())}..{int(codes.max())}, "
                f"the manifest table has {size} entries; {validate}"
            )
    known = {"seed", "effect", "depth", *ROW_KEYS, *(f"joints/{a}" for a in agents)}
    return Rollouts(
        path=store.path, manifest=manifest, agents=agents,
        **{k: arrays[k].astype(np.int64) for k in ROW_KEYS},
        effect=arrays["effect"], depth=arrays["depth"],
        joints={a: arrays[f"joints/{a}"] for a in agents},
        extras={k: v for k, v in arrays.items() if k not in known},
    )


@dataclass
class TupleSet:
    """Rows grouped into affordance tuples. members[i, a] lists tuple i's rows of agent a."""

    rollouts: Rollouts
    members: np.ndarray  # (n_tuples, n_agents, max_members) row indices, -1 = padding
    counts: np.ndarray  # (n_tuples, n_agents) number of rows per agent
    keys: list[dict]  # per tuple: the values it was grouped by (object, outcome, ...)

    @property
    def n(self) -> int:
        return len(self.keys)

    @property
    def all_members(self) -> tuple[np.ndarray, np.ndarray]:
        """((n_tuples, max_total) rows of any agent, -1 padded; (n_tuples,) counts)."""
        flat = self.members.reshape(self.n, -1)
        order = np.argsort(flat < 0, axis=1, kind="stable")  # valid rows first
        flat = np.take_along_axis(flat, order, axis=1)
        return flat, self.counts.sum(axis=1)


def tuple_keys(ro: Rollouts) -> list[str]:
    keys = list(ro.manifest.get("tuple_by", ["object", "outcome"]))
    for k in keys:
        if k != "rollout" and k not in ROW_KEYS and k not in ro.extras:
            raise StoreError(f"{ro.path}: manifest groups tuples by {k!r}, which the dataset does not store")
    return keys


def key_column(ro: Rollouts, key: str, rows: np.ndarray) -> np.ndarray:
    """(len(rows),) int values of one tuple key: the row index ("rollout"), a row array, or the
    first value of a scenario extra, rounded (extras are stored as floats)."""
    if key == "rollout":
        return rows
    if key in ROW_KEYS:
        return getattr(ro, key)[rows]
    return np.round(ro.extras[key][rows].reshape(len(rows), -1)[:, 0]).astype(np.int64)


def build_tuples(ro: Rollouts, rows: np.ndarray | None = None) -> TupleSet:
    """Group the given rows (default: all) into tuples by the manifest's `tuple_by` keys."""
    rows = np.arange(ro.n) if rows is None else np.asarray(rows, np.int64)
    if rows.size == 0:
        raise InputError(f"{ro.path}: no rollouts to build tuples from (empty split?)")
    keys = tuple_keys(ro)
    table = np.stack([key_column(ro, k, rows) for k in keys], axis=1)  # (n_rows, n_keys)
    uniq, inverse = np.unique(table, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n_agents = len(ro.agents)
    counts = np.zeros((len(uniq), n_agents), np.int64)
    np.add.at(counts, (inverse, ro.agent[rows]), 1)
    members = np.full((len(uniq), n_agents, max(1, counts.max())), -1, np.int64)
    fill = np.zeros_like(counts)
    for r, g in zip(rows, inverse):  # once per dataset, not in the training loop
        a = ro.agent[r]
        members[g, a, fill[g, a]] = r
        fill[g, a] += 1
    key_dicts = [{k: int(v) for k, v in zip(keys, u)} for u in uniq]
    return TupleSet(ro, members, counts, key_dicts)


def object_family(obj: dict) -> str | None:
    """An object's family (roll: every cylinder is "cylinder"): a scenario config has it at the top
    level, a manifest in the object's params."""
    return obj.get("family") or obj.get("params", {}).get("family")


def select_objects(objects: list[dict], names: list[str]) -> list[int]:
    """Indices of the objects named by `names`: an object's name or its family."""
    known = {o["name"] for o in objects} | {f for o in objects if (f := object_family(o))}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(f"unknown object(s) {unknown}; the dataset has {sorted(known)}")
    return [i for i, o in enumerate(objects) if o["name"] in names or object_family(o) in names]

