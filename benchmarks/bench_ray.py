"""Collection on Ray vs the local process pool, on the same cores: seconds per collection, medians of
alternating repeats, and the ratio ray / local, twice: with the local Ray cluster started by the
command (what `affcli collect --engine ray` costs on a machine without a cluster) and on a cluster
that is already up (what a cluster user pays). Asserts that every store is bit-identical to the
local pool's (and to bench_collect's reference digest where it has one). Prints one JSON object.

    python benchmarks/bench_ray.py --scenario grasp -k 4 --repeats 3

With --train DATASET it measures the report's training runs instead: `--seeds` runs of `--steps`
steps one after another with the automatic thread count (the local engine) vs at once as Ray tasks
of one thread each (--engine ray), wall time of each and their ratio.

    python benchmarks/bench_ray.py --train datasets/insert.zarr --seeds 2 --steps 500
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_collect import REFERENCE_DIGESTS, store_digest  # noqa: E402


def timed_collect(scenario: str, k: int, seed: int, out: Path, engine: str, workers: int | None) -> tuple[float, str]:
    from affcli.collect import CollectConfig, collect

    t0 = time.perf_counter()
    store = collect(CollectConfig(scenario, out, seed, workers=workers, rollouts_per_object=k, engine=engine), progress=False)
    return time.perf_counter() - t0, store_digest(store)


def train_runs_seconds(dataset: Path, seeds: int, steps: int) -> dict:
    from affcli.report.pipeline import train_runs
    from affcli.report.plan import ReportPlan

    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for engine in ("local", "ray"):
            plan = ReportPlan(Path(dataset).stem, seeds=seeds, baselines=(), dataset=Path(dataset), steps=steps,
                              runs=Path(tmp) / engine, out=Path(tmp) / "out", engine=engine).validate()
            t0 = time.perf_counter()
            train_runs(plan)
            times[engine] = time.perf_counter() - t0
    return {"dataset": str(dataset), "seeds": seeds, "steps": steps, "seconds": times,
            "ratio_ray_vs_local": times["ray"] / times["local"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="grasp")
    ap.add_argument("-k", "--rollouts-per-object", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--train", type=Path, help="measure the report's training runs on this dataset instead")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=500)
    args = ap.parse_args()
    if args.train:
        print(json.dumps(train_runs_seconds(args.train, args.seeds, args.steps), indent=1))
        return
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import ray

    from affcli.ray_cluster import connect

    cores = len(os.sched_getaffinity(0))
    times: dict[str, list[float]] = {"local": [], "ray_cold": [], "ray_warm": []}
    digests = set()
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for mode in times:
                out = Path(tmp) / f"{mode}-{r}.zarr"
                if mode == "ray_warm":  # a cluster already up: started (and timed) outside the collection
                    with connect(None):
                        sec, digest = timed_collect(args.scenario, args.rollouts_per_object, args.seed, out, "ray", None)
                else:
                    assert not ray.is_initialized()
                    engine = "ray" if mode == "ray_cold" else "local"
                    sec, digest = timed_collect(args.scenario, args.rollouts_per_object, args.seed, out, engine,
                                                cores if engine == "local" else None)
                times[mode].append(sec)
                digests.add(digest)
    assert len(digests) == 1, f"the engines wrote different data: {digests}"
    key = f"{args.scenario} -k {args.rollouts_per_object} --seed {args.seed}"
    reference = REFERENCE_DIGESTS.get(key)
    if reference is not None:
        assert digests == {reference}, f"{key}: data differ from bench_collect's reference digest"
    med = {m: statistics.median(v) for m, v in times.items()}
    print(json.dumps({
        "scenario": args.scenario, "k": args.rollouts_per_object, "seed": args.seed, "cores": cores,
        "repeats": args.repeats, "seconds": times, "median_s": med,
        "ratio_ray_cold_vs_local": med["ray_cold"] / med["local"],
        "ratio_ray_warm_vs_local": med["ray_warm"] / med["local"],
        "bit_identical": True, "reference_digest_checked": reference is not None,
    }, indent=1))


if __name__ == "__main__":
    main()
