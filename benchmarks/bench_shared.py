"""Training beside a collection: steps/s of a whole `affcli train` run (evaluations and checkpoints
included) alone and with a 2-worker `affcli collect` running on the same cores, for each thread
setting. Every measurement is a fresh process. Prints JSON.

    python benchmarks/bench_shared.py --dataset datasets/insert.zarr --steps 500

The settings: `auto` (affcli's default, affcli/threads.py), `1`, and `torch` (torch's own default,
one thread per core, which is what collapsed). The figure of merit is beside/alone per setting.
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

def measure(setting: str, dataset: Path, steps: int, tmp: Path) -> dict:
    """Wall-clock steps/s of a whole `affcli train` run (its evaluations and checkpoints included),
    and the thread count it chose (metrics.jsonl)."""
    out = tmp / f"run-{setting}"
    cmd = [str(Path(sys.executable).with_name("affcli")), "train", str(dataset), "--out", str(out), "--steps", str(steps),
           "--overwrite", "-q"] + ([] if setting == "torch" else ["--threads", "0" if setting == "auto" else setting])
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    if setting == "torch":  # torch's own default: one thread per core, whatever else runs
        env["OMP_NUM_THREADS"] = str(os.cpu_count())
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    dt = time.perf_counter() - t
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    return {"threads": rows[-1].get("threads"), "seconds": dt, "steps_per_s": steps / dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=500, help="steps of each training run")
    ap.add_argument("--settings", default="auto,1,torch")
    ap.add_argument("--repeats", type=int, default=1, help="measurements per setting and condition (median)")
    a = ap.parse_args()
    settings = a.settings.split(",")
    res: dict = {"dataset": str(a.dataset), "cores": os.cpu_count(), "steps": a.steps, "alone": {}, "beside_collection": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for s in settings:
            res["alone"][s] = [measure(s, a.dataset, a.steps, tmp) for _ in range(a.repeats)]
        # a grasp collection far longer than the measurements: 2 workers, one per core
        coll = subprocess.Popen([str(Path(sys.executable).with_name("affcli")), "collect", "grasp", "--out", str(tmp / "c.zarr"),
                                 "-j", "2", "-k", "400", "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            time.sleep(8.0)  # the workers started and collecting
            for s in settings:
                res["beside_collection"][s] = [measure(s, a.dataset, a.steps, tmp) for _ in range(a.repeats)]
            res["collection_still_running"] = coll.poll() is None
        finally:
            os.killpg(coll.pid, signal.SIGKILL)
            coll.wait()
    med = lambda runs: sorted(r["steps_per_s"] for r in runs)[len(runs) // 2]  # noqa: E731
    res["ratio_beside_vs_alone"] = {s: med(res["beside_collection"][s]) / med(res["alone"][s]) for s in settings}
    res["ratio_vs_torch_alone"] = {s: med(res["beside_collection"][s]) / med(res["alone"]["torch"])
                                   for s in settings if "torch" in settings}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
