"""Query speed: in-process latency (median, p95) of a trajectory and an image query, throughput of
a batch through `Predictor.predict_many`, and whole-process cold starts of `affcli --help` and
`affcli query`, with the peak RSS of the query process. Prints one JSON object.

    python benchmarks/bench_query.py --checkpoint checkpoints/roll --dataset datasets/roll.zarr
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def timed(fn, repeats: int) -> dict:
    fn()  # warm-up: first call allocates
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return {"median_ms": 1e3 * float(np.median(ts)), "p95_ms": 1e3 * float(np.quantile(ts, 0.95)), "repeats": repeats}


def cold(args: list[str], repeats: int) -> dict:
    """Median wall time of a fresh `affcli ARGS` process, and the largest peak RSS of one."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "from affcli.cli.app import main; main()", *args],
                       check=True, capture_output=True)
        ts.append(time.perf_counter() - t)
    rss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"median_s": float(np.median(ts)), "repeats": repeats, "peak_rss_mib_any_child": rss_kib / 1024}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--dataset", type=Path, required=True, help="where the query inputs come from")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--cold-repeats", type=int, default=3)
    a = ap.parse_args()

    from affcli import query
    from affcli.data.tuples import load_rollouts

    ro = load_rollouts(a.dataset)
    p = query.load(a.checkpoint)
    agent = p.names[-1]
    i = 0
    res = {
        "checkpoint": str(a.checkpoint),
        "trajectory_query": timed(lambda: p.predict({"effect": ro.effect[i]}, want=[agent]), a.repeats),
        "image_query": timed(lambda: p.predict({"object": ro.depth[i]}, want=["object"]), max(10, a.repeats // 4)),
    }
    batch = [{"effect": ro.effect[j % ro.n]} for j in range(a.batch)]
    rates = []
    for _ in range(3):
        t = time.perf_counter()
        p.predict_many(batch, want=[agent])
        rates.append(a.batch / (time.perf_counter() - t))
    res["batch"] = {"queries": a.batch, "queries_per_s_median": float(np.median(rates))}
    with tempfile.TemporaryDirectory() as tmp:
        np.save(Path(tmp) / "effect.npy", ro.effect[i])
        res["cold_help"] = cold(["--help"], a.cold_repeats)
        res["cold_query"] = cold(["query", "-c", str(a.checkpoint), "--effect", str(Path(tmp) / "effect.npy"),
                                  "--want", agent, "--json"], a.cold_repeats)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
