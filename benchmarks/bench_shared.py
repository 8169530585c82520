"""Training beside a collection: steps/s of a whole `affcli train` run (evaluations and checkpoints
included) alone and with a 2-worker `affcli collect` running on the same cores, for each thread
setting. Every measurement is a fresh process. Prints JSON.

    python benchmarks/bench_shared.py --dataset datasets/insert.zarr --steps 500

The settings: `auto` (affcli's default, affcli/threads.py) and fixed counts (`2` on a 2-core machine
is torch's own default, one thread per core). The figure of merit is beside/alone; `auto` is also
measured with the collection starting while the run goes on.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

AFFCLI = str(Path(sys.executable).with_name("affcli"))


def start_collection(tmp: Path) -> subprocess.Popen:
    """A grasp collection far longer than any measurement: 2 workers, one per core."""
    return subprocess.Popen([AFFCLI, "collect", "grasp", "--out", str(tmp / "c.zarr"), "-j", "2", "-k", "400", "-q",
                             "--overwrite"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def measure(setting: str, dataset: Path, steps: int, tmp: Path, collection_after: float | None = None) -> dict:
    """Wall-clock steps/s of a whole `affcli train` run (its evaluations and checkpoints included)
    and the thread counts it used (metrics.jsonl). setting: auto (the default), or a count given
    with --threads. collection_after: a collection starts this many seconds into the run."""
    out = tmp / f"run-{setting}"
    cmd = [AFFCLI, "train", str(dataset), "--out", str(out), "--steps", str(steps), "--overwrite", "-q",
           "--threads", "0" if setting == "auto" else setting]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    t = time.perf_counter()
    run = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    coll = None
    if collection_after is not None:
        time.sleep(collection_after)
        coll = start_collection(tmp)
    try:
        if run.wait() != 0:
            raise SystemExit(f"training failed: {' '.join(cmd)}")
    finally:
        if coll is not None:
            stop(coll)
    dt = time.perf_counter() - t
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    return {"threads": [r.get("threads") for r in rows], "seconds": dt, "steps_per_s": steps / dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=500, help="steps of each training run")
    ap.add_argument("--settings", default="auto,1,2", help="thread settings: auto and/or counts")
    ap.add_argument("--later-s", type=float, default=10.0, help="auto only: a collection starting this far into the run")
    ap.add_argument("--later-steps", type=int, default=1000, help="steps of that run")
    a = ap.parse_args()
    settings = a.settings.split(",")
    res: dict = {"dataset": str(a.dataset), "cores": os.cpu_count(), "steps": a.steps}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        res["alone"] = {s: measure(s, a.dataset, a.steps, tmp) for s in settings}
        coll = start_collection(tmp)
        try:
            time.sleep(8.0)  # the workers started and collecting
            res["beside_collection"] = {s: measure(s, a.dataset, a.steps, tmp) for s in settings}
        finally:
            stop(coll)
        if "auto" in settings:  # against a run of as many steps alone (the start-up is a share of each)
            res["alone_long"] = {"auto": measure("auto", a.dataset, a.later_steps, tmp)}
            res["collection_starts_during"] = {"auto": measure("auto", a.dataset, a.later_steps, tmp, a.later_s)}
    base = res["alone"]
    res["ratio_beside_vs_alone_same_setting"] = {s: res["beside_collection"][s]["steps_per_s"] / base[s]["steps_per_s"]
                                                 for s in settings}
    if "auto" in settings:  # what a user gets by default, against the default alone
        res["ratio_auto_vs_auto_alone"] = {
            "beside_collection": res["beside_collection"]["auto"]["steps_per_s"] / base["auto"]["steps_per_s"],
            "collection_starts_during": res["collection_starts_during"]["auto"]["steps_per_s"]
            / res["alone_long"]["auto"]["steps_per_s"]}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
