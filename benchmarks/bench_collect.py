"""Collection speed: rollouts/s of `affcli collect` with 1 and 2 worker processes (scaling ratio),
against the raw physics cost of the same rollouts. The reference is the same number of
stepSimulation calls and depth renders, with the same bodies loaded and nothing else. The
overhead ratio is therefore what affcli adds: IK, motion planning, recording, URDF loading and
Zarr writes. Prints one JSON object.

A second ratio, `overhead_ratio_in_place`, divides the 1-worker collection's time by the time its own
stepSimulation calls and renders took in that run: no reference state to bias it, and the same load
on the machine for both terms (the end-state reference runs at another time, on states that may cost
more or less to step than the rollout's average).

Speed-ups must not change the data where the physics did not change: the benchmark asserts that
the 1-worker and the 2-worker stores are bit-identical, and that both match the digest recorded in
REFERENCE_DIGESTS for this scenario, -k and seed (print a digest with --print-digest).

    python benchmarks/bench_collect.py --scenario insert -k 2
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import tempfile
import time
from pathlib import Path

# sha256 over every array of the store (store_digest), collected by the code before the collection
# speed-ups of issue 17 (commit ab8a5f6), with pybullet API version 202010061 and numpy 2.4 on x86-64.
# Another pybullet or numpy may round differently: the check is then skipped, not failed.
REFERENCE_PLATFORM = {"pybullet_api": 202010061, "numpy": "2.4"}
REFERENCE_DIGESTS = {
    "grasp -k 4 --seed 0": "f40013274487d0c6c01c03bb2e5d6852612ba9e8281f85efc725bbb55702871f",
    "roll -k 1 --seed 0": "e5b6f982df7d5e62d57c4025e81eec4806b03f6d0c4edf282c61b79ba8f35c16",
    "insert -k 4 --seed 0": "1d183af56c4f7da56c475ef230812a575ae3f502c2007b0d407a879a35daef4e",
    "grasp -k 2 --seed 3": "cd53efccaed3ee4b6422b680549cf089c2cc447b33dfdb5e21eced8b216f7257",
    "roll -k 1 --seed 3": "3e9ed733fb487a4a2db27193309d825627dfbd2efadf4ed7c377a00166a0f396",
    "insert -k 2 --seed 3": "7c42913f7d3cc4b9665140ac2e8e98ce2d89e7187c4c17f3825f66b0e1c9b1cb",
    "move -k 2 --seed 3": "7dc63b26f6b1950ecf6316aa85b68c65d0d01a596ac25b5f26d3525861b6a878",
}


# arrays a store gained after the reference digests were recorded: not physics that could have
# changed (the `duration` of a rollout is its recorded sample count over the control rate)
ADDED_SINCE_REFERENCE = {"duration"}


def store_digest(store) -> str:
    """sha256 over every array of a DatasetStore but ADDED_SINCE_REFERENCE: its name, dtype, shape
    and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(set(store.specs) - ADDED_SINCE_REFERENCE):
        a = store.read(name)
        h.update(f"{name} {a.dtype.str} {a.shape}\n".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class PhysicsMeter:
    """While active (a context manager), counts and times every World.step and camera render in
    this process: the raw physics of what runs meanwhile, measured in place."""

    def __init__(self) -> None:
        self.steps = self.renders = 0
        self.seconds = 0.0

    def __enter__(self) -> "PhysicsMeter":
        from affcli.sim.quiet import import_pybullet
        from affcli.sim.world import World

        self._pb, self._world_cls = import_pybullet(), World
        self._step, self._grab = World.step, self._pb.getCameraImage  # scenarios import render_depth by name: patch below it

        def timed_step(world, n: int = 1) -> None:
            self.steps += n
            t = time.perf_counter()
            self._step(world, n)
            self.seconds += time.perf_counter() - t

        def timed_grab(*a, **kw):
            self.renders += 1
            t = time.perf_counter()
            try:
                return self._grab(*a, **kw)
            finally:
                self.seconds += time.perf_counter() - t

        World.step, self._pb.getCameraImage = timed_step, timed_grab
        return self

    def __exit__(self, *exc) -> None:
        self._world_cls.step, self._pb.getCameraImage = self._step, self._grab


def collect_rate(scenario: str, k: int, workers: int, seed: int) -> dict:
    """Time `collect`. With 1 worker (in this process) its steps and renders are timed as well
    (`physics_seconds`): the physics inside the same run, under the same load on the machine."""
    from affcli.collect import CollectConfig, collect

    meter = PhysicsMeter()
    with tempfile.TemporaryDirectory() as tmp, meter if workers == 1 else contextlib.nullcontext():
        t = time.perf_counter()
        store = collect(CollectConfig(scenario, Path(tmp) / "b.zarr", seed, workers, k), progress=False)
        dt = time.perf_counter() - t
        out = {"workers": workers, "rollouts": store.committed, "seconds": dt, "rollouts_per_s": store.committed / dt,
               "digest": store_digest(store)}
    if workers == 1:
        out["physics_seconds"] = meter.seconds
    return out


def raw_reference(scenario: str, k: int, seed: int) -> dict:
    """Run each planned rollout once in-process, counting its physics steps and renders, then time
    exactly that many steps and renders on the world the rollout left behind (same bodies)."""
    from affcli import collect as C
    from affcli.sim.camera import render_depth
    from affcli.sim.scenarios.common import camera, item_seed

    cfg = C.scenario_config(C.CollectConfig(scenario, None, seed, 1, k))
    _, _, items = C.layout(scenario, cfg, seed)
    C._worker_init(scenario, cfg)  # the same per-process set-up a collect worker does
    world = C._W["world"]
    raw = steps = renders = 0.0
    cam = camera(cfg)
    for i, item in enumerate(items):
        with PhysicsMeter() as meter:
            C._worker_run((i, item, item_seed(seed, i)))
        t = time.perf_counter()
        world.step(meter.steps)  # (the meter is off again)
        for _ in range(meter.renders):
            render_depth(world, cam)
        raw += time.perf_counter() - t
        steps += meter.steps
        renders += meter.renders
    n = len(items)
    return {"rollouts": n, "seconds": raw, "rollouts_per_s": n / raw, "steps_per_rollout": steps / n,
            "renders_per_rollout": renders / n}


def check_digests(key: str, one: dict, two: dict) -> str:
    """'match', or 'not recorded' / 'other platform' (nothing to compare with); raises SystemExit
    when the data changed."""
    import numpy as np

    from affcli.sim.quiet import import_pybullet

    if one["digest"] != two["digest"]:
        raise SystemExit(f"{key}: the 1-worker and 2-worker stores differ ({one['digest']} vs {two['digest']})")
    here = {"pybullet_api": import_pybullet().getAPIVersion(), "numpy": ".".join(np.__version__.split(".")[:2])}
    if key not in REFERENCE_DIGESTS:
        return "not recorded"
    if here != REFERENCE_PLATFORM:
        return "other platform"
    if one["digest"] != REFERENCE_DIGESTS[key]:
        raise SystemExit(f"{key}: the collected data changed: digest {one['digest']}, recorded {REFERENCE_DIGESTS[key]}")
    return "match"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="insert")
    ap.add_argument("-k", "--rollouts-per-object", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--print-digest", action="store_true", help="print the REFERENCE_DIGESTS entry of this run and stop")
    a = ap.parse_args()
    key = f"{a.scenario} -k {a.rollouts_per_object} --seed {a.seed}"
    one = collect_rate(a.scenario, a.rollouts_per_object, 1, a.seed)
    if a.print_digest:
        print(f'    "{key}": "{one["digest"]}",')
        return
    two = collect_rate(a.scenario, a.rollouts_per_object, 2, a.seed)
    identical = check_digests(key, one, two)
    ref = raw_reference(a.scenario, a.rollouts_per_object, a.seed)
    print(json.dumps({
        "scenario": a.scenario, "collect_1_worker": one, "collect_2_workers": two, "raw_physics_reference": ref,
        "overhead_ratio_1_worker": ref["rollouts_per_s"] / one["rollouts_per_s"],
        "overhead_ratio_in_place": one["seconds"] / one["physics_seconds"],
        "scaling_2_vs_1": two["rollouts_per_s"] / one["rollouts_per_s"],
        "bit_identical_to_reference": identical,
    }, indent=1))


if __name__ == "__main__":
    main()
