"""Collection speed: rollouts/s of `affcli collect` with 1 and 2 worker processes (scaling ratio),
against the raw physics cost of the same rollouts. The reference is the same number of
stepSimulation calls and depth renders, with the same bodies loaded and nothing else. The
overhead ratio is therefore what affcli adds: IK, motion planning, recording, URDF loading and
Zarr writes. Prints one JSON object.

    python benchmarks/bench_collect.py --scenario insert -k 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def collect_rate(scenario: str, k: int, workers: int, seed: int) -> dict:
    from affcli.collect import CollectConfig, collect

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        store = collect(CollectConfig(scenario, Path(tmp) / "b.zarr", seed, workers, k), progress=False)
        dt = time.perf_counter() - t
        return {"workers": workers, "rollouts": store.committed, "seconds": dt, "rollouts_per_s": store.committed / dt}


def raw_reference(scenario: str, k: int, seed: int) -> dict:
    """Run each planned rollout once in-process, counting its physics steps and renders, then time
    exactly that many steps and renders on the world the rollout left behind (same bodies)."""
    from affcli import collect as C
    from affcli.sim.camera import render_depth
    from affcli.sim.quiet import import_pybullet
    from affcli.sim.scenarios.common import camera, item_seed
    from affcli.sim.world import World

    cfg = C.scenario_config(C.CollectConfig(scenario, None, seed, 1, k))
    _, _, items = C.layout(scenario, cfg, seed)
    C._worker_init(scenario, cfg)  # the same per-process set-up a collect worker does
    world = C._W["world"]
    counts = {"steps": 0, "renders": 0}
    pb = import_pybullet()
    step, grab = World.step, pb.getCameraImage  # scenarios import render_depth by name: count below it

    def counting_step(self, n: int = 1) -> None:
        counts["steps"] += n
        step(self, n)

    def counting_grab(*a, **kw):
        counts["renders"] += 1
        return grab(*a, **kw)

    raw = steps = renders = 0.0
    cam = camera(cfg)
    for i, item in enumerate(items):
        counts.update(steps=0, renders=0)
        World.step, pb.getCameraImage = counting_step, counting_grab
        try:
            C._worker_run((i, item, item_seed(seed, i)))
        finally:
            World.step, pb.getCameraImage = step, grab
        n_steps, n_renders = counts["steps"], counts["renders"]
        t = time.perf_counter()
        step(world, n_steps)
        for _ in range(n_renders):
            render_depth(world, cam)
        raw += time.perf_counter() - t
        steps += n_steps
        renders += n_renders
    n = len(items)
    return {"rollouts": n, "seconds": raw, "rollouts_per_s": n / raw, "steps_per_rollout": steps / n,
            "renders_per_rollout": renders / n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="insert")
    ap.add_argument("-k", "--rollouts-per-object", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    one = collect_rate(a.scenario, a.rollouts_per_object, 1, a.seed)
    two = collect_rate(a.scenario, a.rollouts_per_object, 2, a.seed)
    ref = raw_reference(a.scenario, a.rollouts_per_object, a.seed)
    print(json.dumps({
        "scenario": a.scenario, "collect_1_worker": one, "collect_2_workers": two, "raw_physics_reference": ref,
        "overhead_ratio_1_worker": ref["rollouts_per_s"] / one["rollouts_per_s"],
        "scaling_2_vs_1": two["rollouts_per_s"] / one["rollouts_per_s"],
    }, indent=1))


if __name__ == "__main__":
    main()
