"""`affcli dataset merge`: the rows of several stores of one scenario in one new store.

Stores merge when they are the same experiment: the same scenario, schema (T, image size, effect,
outcome table, tuple keys, recorded action channel, arrays) and scenario config,
except for what `affcli collect` filters (objects, agents, rollouts per object, roll's directions) and
the per-agent tables a new robot brings (grasp's [agent_params.NAME], roll's [actions.NAME]). Anything
else is refused with the first difference named. The object, agent and action tables of the merged
store are the union of the sources' in order of first appearance, and every code is remapped to it;
an agent one source lacks gets zero (padding) rows there, as in a collected store.

Two collections with the same seed and overlapping plans hold the same rollouts (collection is
deterministic to the bit), which training would then weigh twice. A row whose agent, object, depth
image and effect equal an earlier row's is such a duplicate: the merge refuses them, or with
`dedupe` keeps the first copy.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
import numpy as np

from affcli.data.derive import COPY_ROWS, Part, with_tables, write_derived
from affcli.data.manifest import ACTION_ARRAYS
from affcli.data.schema import upgrade_manifest
from affcli.data.store import OWNED_KEYS, DatasetStore
from affcli.errors import InputError, StoreError

# Scenario-config keys that `affcli collect` options change (--objects, --agents, -k, --directions):
# stores that differ only there are parts of one experiment.
COLLECT_FILTERS = ("objects", "agents", "rollouts_per_object", "directions")
# config tables of named entries that belong to agents (grasp's [agent_params.AGENT], roll's
# [actions.ACTION], each with its `agent`): stores of different agents may bring their own; an entry
# both stores have must be the same. The merged config holds their union
PER_AGENT = ("agent_params", "actions")
# Manifest keys compared apart (tables, config) or allowed to differ (the run's seed, its pybullet build).
NOT_COMPARED = {*OWNED_KEYS, "config", "agents", "objects", "actions", "seed", "pybullet_version", "derivation"}
# the code arrays whose tables the merge unites and remaps: array -> manifest table
TABLES = {"object": "objects", "agent": "agents", "action": "actions"}


def merge_stores(paths: list[Path], out: Path, dedupe: bool = False, overwrite: bool = False) -> tuple[DatasetStore, int]:
    """Merge the stores at `paths` into a new store at `out`; returns (it, number of duplicates dropped)."""
    if len(paths) < 2:
        raise InputError("merge needs at least two stores")
    stores = [DatasetStore.open(p) for p in paths]
    for store in stores:
        if not store.complete:
            raise StoreError(f"{store.path} is not complete; finish its collection before merging it")
    first = stores[0]
    for other in stores[1:]:
        reason = mismatch(first, other)
        if reason:
            raise StoreError(f"cannot merge {other.path} with {first.path}: {reason}")
    objects, agents, actions = _union_tables(stores)
    names = {"object": [o["name"] for o in objects], "agent": list(agents), "action": actions}
    parts = []
    for store in stores:
        codes = {k: np.array([names[k].index(n) for n in _names(store.manifest[table])], np.int64) for k, table in TABLES.items()}
        parts.append(Part(store, np.arange(store.committed), codes))
    dropped = _drop_duplicates(parts, names, dedupe)

    manifest = with_tables(first.manifest, objects, agents)
    manifest["actions"] = actions
    for key in PER_AGENT:  # every source's entries (mismatch checked that shared agents agree)
        union = {n: e for store in stores for n, e in ((store.manifest.get("config") or {}).get(key) or {}).items()}
        if union:
            manifest["config"][key] = union
    seeds = [s.manifest["seed"] for s in stores]
    manifest["seed"] = seeds[0] if all(s == seeds[0] for s in seeds) else seeds  # each row keeps its own seed
    arrays = {}
    for store in stores:  # the union of the arrays: the agents' recordings of every source
        arrays.update({n: spec for n, spec in store.specs.items() if n not in arrays})
    merged = write_derived(out, manifest, arrays, parts, "merge", {"dedupe": dedupe, "duplicates_dropped": dropped},
                           overwrite=overwrite)
    return merged, dropped


def mismatch(a: DatasetStore, b: DatasetStore) -> str | None:
    """Why `b` cannot merge with `a` (the first difference found), or None."""
    ma, mb = upgrade_manifest(a.manifest), upgrade_manifest(b.manifest)  # a version-1 store's defaults stated
    if ma["scenario"] != mb["scenario"]:
        return f"scenario {mb['scenario']!r} is not {ma['scenario']!r}"
    for key in sorted((set(ma) | set(mb)) - NOT_COMPARED):
        if ma.get(key) != mb.get(key):
            return f"manifest {key} differs ({mb.get(key)!r} vs {ma.get(key)!r})"
    ca, cb = ma.get("config") or {}, mb.get("config") or {}
    differ = sorted(k for k in set(ca) | set(cb) if k not in COLLECT_FILTERS + PER_AGENT and ca.get(k) != cb.get(k))
    if differ:
        return f"the scenario config differs in {', '.join(differ)} (only objects, agents, rollouts_per_object, directions and other agents' agent_params may)"
    for key in PER_AGENT:
        ta, tb = ca.get(key) or {}, cb.get(key) or {}
        clash = sorted(n for n in set(ta) & set(tb) if ta[n] != tb[n])
        if clash:
            return f"the scenario config's [{key}.{clash[0]}] differs"
    for name in set(ma["agents"]) & set(mb["agents"]):
        ea = {k: v for k, v in ma["agents"][name].items() if k != "actions"}
        eb = {k: v for k, v in mb["agents"][name].items() if k != "actions"}
        if ea != eb:
            keys = sorted(k for k in set(ea) | set(eb) if ea.get(k) != eb.get(k))
            return f"agent {name} differs in {', '.join(keys)}"
    oa = {o["name"]: o for o in ma["objects"]}
    for obj in mb["objects"]:
        same = oa.get(obj["name"])
        if same is not None and (same.get("params"), same.get("split")) != (obj.get("params"), obj.get("split")):
            return f"object {obj['name']} has other parameters or another split"
    sa, sb = a.specs, b.specs
    for name in sorted(set(sa) | set(sb)):
        agent_array = name.split("/")[0] in ACTION_ARRAYS
        if name in sa and name in sb:
            if sa[name] != sb[name]:
                return f"array {name} is {sb[name]} vs {sa[name]}"
        elif not agent_array:  # an agent's recordings exist only where the agent does
            return f"array {name} is in {a.path if name in sa else b.path} only"
    return None


def _names(table) -> list[str]:
    """The entry names of a manifest table, in code order (objects: dicts; agents: a dict; actions: names)."""
    return [e["name"] if isinstance(e, dict) else e for e in table]


def _union_tables(stores: list[DatasetStore]) -> tuple[list[dict], dict[str, dict], list[str]]:
    """(objects, agents, actions) of all stores, in order of first appearance; an agent's actions united."""
    objects: list[dict] = []
    agents: dict[str, dict] = {}
    actions: list[str] = []
    for store in stores:
        m = store.manifest
        actions += [a for a in m["actions"] if a not in actions]
        objects += [o for o in m["objects"] if o["name"] not in {p["name"] for p in objects}]
        for name, entry in m["agents"].items():
            if name not in agents:
                agents[name] = dict(entry)
            elif "actions" in entry:
                both = set(agents[name].get("actions", [])) | set(entry["actions"])
                agents[name]["actions"] = sorted(both, key=actions.index)
    return objects, agents, actions


def _drop_duplicates(parts: list[Part], names: dict[str, list[str]], dedupe: bool) -> int:
    """Remove (dedupe) or refuse rows identical to an earlier row; returns how many were removed."""
    seen: dict[bytes, tuple[Path, int]] = {}
    dropped: list[tuple[Part, int, tuple[Path, int]]] = []
    for part in parts:
        keep = np.ones(len(part.rows), bool)
        for i, key in enumerate(_row_digests(part, names)):
            if key in seen:
                keep[i] = False
                dropped.append((part, int(part.rows[i]), seen[key]))
            else:
                seen[key] = (part.store.path, int(part.rows[i]))
        part.rows = part.rows[keep]
    if dropped and not dedupe:
        part, row, (path, earlier) = dropped[0]
        raise StoreError(
            f"{len(dropped)} rollouts occur twice (e.g. row {row} of {part.store.path} is row {earlier} of {path}: "
            "same agent, object, depth image and effect; collected with the same --seed and overlapping plans?); "
            "pass --dedupe to keep the first copy of each"
        )
    return len(dropped)


def _row_digests(part: Part, names: dict[str, list[str]]) -> list[bytes]:
    """One digest per row of the part: its agent and object names (after remapping), depth and effect."""
    store, out = part.store, []
    for start in range(0, len(part.rows), COPY_ROWS):  # the same bounded blocks the copy reads
        rows = part.rows[start:start + COPY_ROWS]
        code = {k: part.codes[k][store.read(k, rows).astype(np.int64)] for k in names}
        depth, effect = store.read("depth", rows), store.read("effect", rows)
        for i in range(len(rows)):
            h = hashlib.sha256(f"{names['agent'][code['agent'][i]]}|{names['object'][code['object'][i]]}|".encode())
            h.update(np.ascontiguousarray(depth[i]).tobytes())
            h.update(np.ascontiguousarray(effect[i]).tobytes())
            out.append(h.digest())
    return out

