"""`affcli collect`: run a scenario's planned rollouts in worker processes and commit them, in plan
order, to a Zarr dataset store. Re-running the same command on an unfinished store resumes it.

Determinism: rollout i runs in a freshly reset world with its own seed item_seed(seed, i), so its
content does not depend on the worker, on what ran before, or on whether the run was resumed.
"""

from __future__ import annotations

import contextlib
import functools
import json
import multiprocessing as mp
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from affcli.errors import ConfigError, InputError
from affcli.lock import writer_lock
from affcli.sim import scenarios
from affcli.sim.scenarios.common import ACTION_CHANNELS, action_channel, agent_table, check_common, item_seed, resample

COMMIT_EVERY = 8  # rollouts per commit: a crash redoes at most this many


@dataclass
class CollectConfig:
    scenario: str
    out: Path | None = None  # default datasets/SCENARIO.zarr
    seed: int = 0
    workers: int | None = None  # default: number of cores
    rollouts_per_object: int | None = None  # overrides the scenario file
    config_path: Path | None = None  # a user's scenario TOML
    overwrite: bool = False
    objects: list[str] | None = None  # keep only these objects (e.g. a transfer demo)
    agents: list[str] | None = None  # keep only these agents
    overrides: dict = field(default_factory=dict)  # scenario-specific filters (e.g. directions)
    engine: str = "local"  # "local": a process pool here; "ray": Ray tasks on a cluster (affcli/ray_cluster.py)
    address: str | None = None  # the Ray cluster (None: found or started locally; "auto"; "HOST:PORT")


def scenario_config(cc: CollectConfig) -> dict:
    """The scenario config after the command-line overrides, validated."""
    mod = scenarios.module(cc.scenario)
    cfg = scenarios.load_config(cc.scenario, cc.config_path)
    if cc.rollouts_per_object is not None:
        cfg["rollouts_per_object"] = cc.rollouts_per_object
    if cc.agents:
        unknown = [a for a in cc.agents if a not in cfg.get("agents", [])]
        if unknown:
            raise ConfigError(f"agents {unknown} are not in scenario {cc.scenario} (it has {cfg.get('agents')})")
        cfg["agents"] = [a for a in cfg["agents"] if a in cc.agents]
    if cc.objects:
        # an object is selected by its name or by its `family` (roll: "cylinder" = every cylinder)
        from affcli.data.tuples import select_objects

        try:
            chosen = select_objects(cfg.get("objects", []), cc.objects)
        except InputError as err:
            raise ConfigError(f"scenario {cc.scenario}: {err}") from None
        cfg["objects"] = [cfg["objects"][i] for i in chosen]
    for key in cc.overrides:
        if key not in cfg:  # e.g. --directions on a scenario without push directions
            raise ConfigError(f"scenario {cc.scenario} has no {key!r} setting; that option does not apply to it")
    cfg.update(cc.overrides)
    check_common(cfg, mod)
    return cfg


def layout(name: str, cfg: dict, seed: int):
    """(manifest, array specs, planned items) of a collection run."""
    from affcli.data.store import ArraySpec
    from affcli.sim.quiet import import_pybullet

    mod = scenarios.module(name)
    p = import_pybullet()
    items = mod.plan(cfg)
    agents = agent_table(cfg)
    for a, entry in agents.items():
        entry["actions"] = sorted({it["action"] for it in items if it["agent"] == a}, key=mod.ACTIONS.index)
    T, (H, W) = cfg["T"], cfg["image_size"]
    manifest = {
        "scenario": name,
        "config": cfg,
        "agents": agents,
        "objects": [{"name": o["name"], "params": {k: v for k, v in o.items() if k not in ("name", "split")}, "split": o["split"]} for o in cfg["objects"]],
        "actions": list(mod.ACTIONS),
        "outcomes": list(mod.OUTCOMES),
        "effect": dict(mod.EFFECT),
        "T": T,
        "image_size": [H, W],
        # joints/<agent> holds this recording of the action; the other one is kept as <other>/<agent>
        "action_channel": action_channel(cfg),
        "seed": seed,
        "pybullet_version": str(p.getAPIVersion()),
        # which rollouts form one affordance tuple (docs/architecture.md, "Vocabulary"): rollouts that agree on these keys
        # (row arrays such as object/outcome, or 1-element extras such as direction) are equivalent;
        # "rollout" makes every rollout its own tuple (continuous tasks such as move)
        "tuple_by": list(getattr(mod, "TUPLE_BY", ("object", "outcome"))),
        # scenario-specific tables (e.g. roll's direction names, which its `direction` codes index)
        **(mod.manifest_entries(cfg) if hasattr(mod, "manifest_entries") else {}),
    }
    arrays = {
        "agent": ArraySpec((), "int16"),
        "action": ArraySpec((), "int16"),
        "object": ArraySpec((), "int16"),
        "outcome": ArraySpec((), "int16"),
        "seed": ArraySpec((), "int64"),
        # the rollout's real length in seconds: every trajectory is stored on normalised time t in
        # [0, 1] (T samples), and t * duration is the time since its start
        "duration": ArraySpec((), "float32"),
        "effect": ArraySpec((T, mod.EFFECT["dim"]), "float32"),
        "depth": ArraySpec((H, W), "float32"),
        **{f"{name}/{a}": ArraySpec((T, agents[a]["dof"]), "float32") for name in ("joints", other_channel(cfg)) for a in agents},
        **{k: ArraySpec(tuple(shape), "float32") for k, shape in getattr(mod, "EXTRAS", {}).items()},
    }
    return manifest, arrays, items


# -- worker side ------------------------------------------------------------------------------------
_W: dict = {}


def _worker_init(name: str, cfg: dict, pool_worker: bool = False, learnt: dict | None = None) -> None:
    """A worker's world, agents and scenario; `learnt`: what the collection's preflight computed
    that the scenario's `adopt` takes instead of computing it again."""
    from affcli.sim.control import AgentFactory
    from affcli.sim.world import World

    if pool_worker:
        # Ctrl-C reaches the whole process group: the main process alone handles it (it commits
        # the finished rollouts, stops the pool and exits 130); a worker would print a traceback
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _W["world"] = World()
    _W["agents"] = AgentFactory(_W["world"])
    _W["mod"] = scenarios.module(name)
    _W["cfg"] = cfg
    if learnt:
        _W["mod"].adopt(learnt)


def _worker_run(job: tuple[int, dict, int]) -> dict[str, np.ndarray]:
    from affcli.sim.control import CONTROL_HZ

    index, item, seed = job
    world, cfg, mod = _W["world"], _W["cfg"], _W["mod"]
    world.reset()
    rng = np.random.default_rng(seed)
    ro = mod.run(world, cfg, item, rng, _W["agents"].load)
    _W["agents"].release()
    T = cfg["T"]
    names = list(cfg["agents"])
    row = {
        "agent": np.array([names.index(item["agent"])], np.int16),
        "action": np.array([mod.ACTIONS.index(item["action"])], np.int16),
        "object": np.array([item["object"]], np.int16),
        "outcome": np.array([ro.outcome], np.int16),
        "seed": np.array([seed], np.int64),
        "duration": np.array([len(ro.action) / CONTROL_HZ], np.float32),
        "effect": resample(ro.effect, T)[None].astype(np.float32),
        "depth": ro.depth[None].astype(np.float32),
    }
    recorded = {"commanded": ro.action, "measured": ro.measured}
    for name, channel in (("joints", action_channel(cfg)), (other_channel(cfg), other_channel(cfg))):
        action = resample(recorded[channel], T)  # (T, dof) of the acting agent; the other agents' rows stay zero
        for a in names:
            row[f"{name}/{a}"] = (action if a == item["agent"] else np.zeros((T, _dof(a))))[None].astype(np.float32)
    for k, v in ro.extras.items():
        row[k] = np.asarray(v, np.float32)[None]
    return row


def _ray_rollout(name: str, cfg: dict, job: tuple[int, dict, int], learnt: dict | None = None) -> dict[str, np.ndarray]:
    """One rollout as a Ray task. A Ray worker process runs many tasks, perhaps of several
    collections: it builds its world once per (scenario, config) and keeps it for the next task."""
    key = (name, json.dumps(cfg, sort_keys=True, default=str))
    if _W.get("key") != key:
        if "world" in _W:
            _W.pop("world").close()
        _worker_init(name, cfg, learnt=learnt)
        _W["key"] = key
    return _worker_run(job)


def other_channel(cfg: dict) -> str:
    """The recording of the action that joints/<agent> does not hold (kept beside it under this name)."""
    return next(c for c in ACTION_CHANNELS if c != action_channel(cfg))


@functools.cache
def _dof(agent: str) -> int:
    from affcli.sim.robots import get_agent

    return get_agent(agent).dof


# -- main side --------------------------------------------------------------------------------------
def default_out(name: str) -> Path:
    return Path("datasets") / f"{name}.zarr"


def collect(cc: CollectConfig, progress: bool = True):
    """Collect (or resume) the dataset; returns the finalized DatasetStore."""
    from affcli.data.store import DatasetStore

    from affcli.ray_cluster import check_engine, session

    check_engine(cc.engine, cc.address)  # Ray missing or --address without it: refused before anything is written
    cfg = scenario_config(cc)
    manifest, arrays, items = layout(cc.scenario, cfg, cc.seed)
    learnt = _preflight(cc.scenario, cfg)  # what can refuse the collection does so before the store is touched
    # demonstrations (move --demos) default to their own store, never over the robot rollouts
    out = Path(cc.out) if cc.out is not None else default_out(cc.scenario + ("-demos" if cfg.get("demos") else ""))
    # the engine is reached before the store is touched: an unreachable cluster leaves nothing behind
    with writer_lock(out, "the collection"), session(cc.engine, cc.address) as ray:  # one writer per store (affcli/lock.py)
        store = DatasetStore.open_or_resume(out, manifest, arrays, len(items), overwrite=cc.overwrite)
        start = store.committed
        jobs = [(i, items[i], item_seed(cc.seed, i)) for i in range(start, len(items))]
        if jobs:
            with _results(cc, cfg, jobs, ray, learnt) as results:
                _commit(store, cc.scenario, results, progress, start, len(items))
        if not store.complete:
            store.finalize()
    return store


def _preflight(name: str, cfg: dict) -> dict | None:
    """A scenario's checks that need the simulator (e.g. move: whether its calibrated strikes reach
    every target), run here in a world of their own: a refusal (ConfigError) then leaves no store
    behind and never replaces one (--overwrite). Scenarios without `preflight` need none. Returns
    what the checks learnt that the workers can adopt (move: its calibrations)."""
    from affcli.sim.control import AgentFactory
    from affcli.sim.world import World

    mod = scenarios.module(name)
    if not hasattr(mod, "preflight"):
        return None
    with World() as world:
        return mod.preflight(world, cfg, AgentFactory(world).load)


@contextlib.contextmanager
def _results(cc: CollectConfig, cfg: dict, jobs: list[tuple[int, dict, int]], ray=None, learnt: dict | None = None):
    """An iterator over the jobs' rows in plan order: Ray tasks when `ray` is given, else local worker
    processes, which are stopped when the block exits."""
    if ray is not None:
        from affcli.ray_cluster import cluster_cpus, ordered_map

        # --workers caps the rollouts running at once; by default twice the cluster's CPUs are
        # queued, so no CPU idles while a late result holds up the plan-order commit
        in_flight = cc.workers or 2 * cluster_cpus(ray)
        yield ordered_map(ray, _ray_rollout, ((cc.scenario, cfg, job, learnt) for job in jobs), in_flight)
        return
    workers = max(1, min(cc.workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        _worker_init(cc.scenario, cfg, learnt=learnt)
        try:
            yield map(_worker_run, jobs)
        finally:  # the in-process worker: disconnect its PyBullet client
            _W.pop("world").close()
            _W.clear()
        return
    pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init, initargs=(cc.scenario, cfg, True, learnt))
    try:
        yield pool.imap(_worker_run, jobs, chunksize=1)  # results arrive in plan order
    finally:
        pool.terminate()
        pool.join()


def _commit(store, name: str, results, progress: bool, start: int, total: int) -> None:
    """Append the rows as they come, COMMIT_EVERY at a time, with a progress bar."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from rich.console import Console

    columns = (TextColumn(f"collect {name}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[rate]} rollouts/s"), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    buffer: list[dict] = []  # the rows of plan items first, first + 1, ... not yet committed
    first = start

    def flush() -> None:
        # Idempotent, so that a Ctrl-C anywhere in it loses and duplicates nothing: rows the store
        # already counts as committed (an interrupted earlier flush got that far) are dropped, and
        # rows it does not count are (re)written at their own positions.
        nonlocal first
        done = store.committed - first
        if done > 0:
            del buffer[:done]
            first += done
        if buffer:
            n = len(buffer)
            store.append({k: np.concatenate([r[k] for r in buffer]) for k in buffer[0]})
            del buffer[:n]
            first += n

    with Progress(*columns, console=Console(stderr=True), disable=not progress, transient=False) as bar:
        task = bar.add_task("", total=total, completed=start, rate="-")
        try:
            for k, row in enumerate(results, 1):
                buffer.append(row)
                if len(buffer) >= COMMIT_EVERY:
                    flush()
                elapsed = bar.tasks[0].elapsed or 1e-9
                bar.update(task, advance=1, rate=f"{k / elapsed:.2f}")
            flush()
        except KeyboardInterrupt:
            flush()  # keep the rollouts that finished before the interrupt; resume starts after them
            raise
