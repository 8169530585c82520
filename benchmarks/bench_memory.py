"""Peak memory of `affcli collect`, `affcli train` and `affcli query` at their defaults, as whole
processes: the resident set of the process tree (collect's workers included) is sampled from /proc
every 20 ms; prints one JSON object with the peak of the tree and of its largest single process.

    python benchmarks/bench_memory.py                    # defaults: insert, 100 rollouts, 2 workers
    python benchmarks/bench_memory.py -k 1 --steps 5     # the smoke-test setting
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PAGE_KIB = os.sysconf("SC_PAGE_SIZE") // 1024


def _tree(root: int) -> list[int]:
    """root and all its descendants (from /proc/*/stat parent ids)."""
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
                parents.setdefault(int(fields[1]), []).append(int(entry))
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += parents.get(pid, [])
    return out


def _rss_mib(pid: int) -> float:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_KIB / 1024
    except (OSError, IndexError, ValueError):
        return 0.0


def peak_rss(args: list[str]) -> dict:
    """Run `affcli ARGS`; the peak RSS (MiB) of its whole tree and of its largest process, and wall time."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", "from affcli.cli.app import main; main()", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    tree_peak = single_peak = 0.0
    while proc.poll() is None:
        sizes = [_rss_mib(p) for p in _tree(proc.pid)]
        tree_peak, single_peak = max(tree_peak, sum(sizes)), max(single_peak, max(sizes, default=0.0))
        time.sleep(0.02)
    if proc.returncode != 0:
        raise SystemExit(f"affcli {' '.join(args)} failed: {proc.stderr.read()}")
    return {"tree_peak_mib": round(tree_peak, 1), "largest_process_mib": round(single_peak, 1),
            "wall_s": round(time.perf_counter() - t0, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", "--rollouts-per-object", type=int, default=None, help="insert collection size (default: the scenario's 10)")
    ap.add_argument("--steps", type=int, default=60, help="training steps (the peak is reached at the first evaluation + checkpoint)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data, run, query = tmp / "insert.zarr", tmp / "run", tmp / "query"
        collect = ["collect", "insert", "--out", str(data), "--workers", str(a.workers), "-q"]
        if a.rollouts_per_object:
            collect += ["-k", str(a.rollouts_per_object)]
        res = {"collect": peak_rss(collect)}
        res["train"] = peak_rss(["train", str(data), "--out", str(run), "--steps", str(a.steps), "-q"])
        subprocess.run([sys.executable, "-c", "from affcli.cli.app import main; main()", "dataset", "export", str(data),
                        "--rollout", "0", "--out", str(tmp / "in")], check=True, capture_output=True)
        res["query"] = peak_rss(["query", "-c", str(run), "--object", str(tmp / "in" / "object.png"),
                                 "--effect", str(tmp / "in" / "effect.npy"), "--want", "all", "--out", str(query)])
    res["settings"] = {"rollouts_per_object": a.rollouts_per_object or "default", "train_steps": a.steps, "workers": a.workers}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
