"""Data-parallel training on this machine's cores: is one run in 2 ranks × 1 thread faster than one
process × 2 threads, and is one DDP run a better use of the cores than two seeds trained side by side
with 1 thread each? Prints JSON.

    python benchmarks/bench_ddp.py --dataset datasets/grasp.zarr --steps 1500

Two measurements, each in fresh processes, at the default model and the same global batch:
- throughput: steps/s and tuples/s of the training step alone (affcli.train.train_step), the median
  of `--windows` windows of `--window-steps` steps after a warm-up, for 1 process × 2 threads and
  for 2 ranks × 1 thread (affcli/distributed.py, gloo on 127.0.0.1);
- to a validation error: whole `affcli train` runs (evaluations included, as a user runs them) of
  `--steps` steps, 1 × 2 threads, `--ddp 2` × 1 thread, and two seeds at once with 1 thread each; the
  wall-clock time at which each first reaches the validation score that every run reaches
  (metrics.jsonl: elapsed_s, val_score).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

AFFCLI = str(Path(sys.executable).with_name("affcli"))


def worker(a) -> None:
    """One rank (or the one process): time train_step; rank 0 writes the result to a.result."""
    import torch

    from affcli import distributed
    from affcli.model.config import ModelConfig, TrainConfig
    from affcli.train import build_session, new_record, train_step

    with distributed.joined() as world:
        tcfg = TrainConfig(batch_size=a.batch, seed=0, threads=a.threads)
        s = build_session(new_record(a.dataset, ModelConfig(), tcfg), world=world)
        for _ in range(5):  # warm-up
            train_step(s)
        rates = []
        for _ in range(a.windows):  # every rank runs the same number of steps: they meet in each all-reduce
            t0 = time.perf_counter()
            for _ in range(a.window_steps):
                train_step(s)
            rates.append(a.window_steps / (time.perf_counter() - t0))
        if s.main:
            steps = statistics.median(rates)
            Path(a.result).write_text(json.dumps({
                "ranks": 1 if world is None else world.size, "threads_per_rank": torch.get_num_threads(),
                "steps_per_s": steps, "tuples_per_s": steps * a.batch, "windows_steps_per_s": rates}))


def throughput(dataset: Path, ranks: int, threads: int, a, tmp: Path) -> dict:
    from affcli import distributed

    result = tmp / f"throughput-{ranks}x{threads}.json"
    cmd = [sys.executable, __file__, "--worker", "--dataset", str(dataset), "--threads", str(threads),
           "--batch", str(a.batch), "--windows", str(a.windows), "--window-steps", str(a.window_steps),
           "--result", str(result)]
    rc = distributed.launch(ranks, cmd) if ranks > 1 else subprocess.call(cmd)
    if rc != 0:
        raise SystemExit(f"throughput worker failed ({rc})")
    return json.loads(result.read_text())


def run_args(dataset: Path, out: Path, config: Path, threads: int, seed: int, ddp: int = 1) -> list[str]:
    return [AFFCLI, "train", str(dataset), "--out", str(out), "--config", str(config), "--threads", str(threads),
            "--seed", str(seed), "--ddp", str(ddp), "-q", "--overwrite"]


def curve(out: Path) -> list[tuple[float, float]]:
    """(elapsed s, validation score) of every evaluation row of a run."""
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    return [(r["elapsed_s"], r["val_score"]) for r in rows if "val_score" in r]


def to_error(dataset: Path, a, tmp: Path) -> dict:
    config = tmp / "train.toml"
    config.write_text(f"[train]\nsteps = {a.steps}\nbatch_size = {a.batch}\neval_every = {a.eval_every}\n"
                      "checkpoint_every = 1000000\nlatents_every = 0\n")
    runs: dict[str, list[Path]] = {}
    wall: dict[str, float] = {}
    for name, commands in (("1 process x 2 threads", [run_args(dataset, tmp / "one", config, 2, 0)]),
                           ("ddp 2 ranks x 1 thread", [run_args(dataset, tmp / "ddp", config, 1, 0, ddp=2)]),
                           ("2 seeds side by side x 1 thread", [run_args(dataset, tmp / f"seed{k}", config, 1, k)
                                                                 for k in (0, 1)])):
        t0 = time.perf_counter()
        procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL) for c in commands]
        if any(p.wait() != 0 for p in procs):
            raise SystemExit(f"{name}: a training run failed")
        wall[name] = time.perf_counter() - t0
        runs[name] = [Path(c[c.index("--out") + 1]) for c in commands]
    curves = {name: [curve(out) for out in outs] for name, outs in runs.items()}
    target = max(min(v for _, v in c) for cs in curves.values() for c in cs)  # a score every run reaches
    res = {"target_val_score": target, "steps": a.steps, "eval_every": a.eval_every}
    for name, cs in curves.items():
        reach = [next(t for t, v in c if v <= target) for c in cs]
        res[name] = {"wall_s": wall[name], "models": len(cs), "time_to_target_s": max(reach),
                     "best_val_score": [min(v for _, v in c) for c in cs],
                     "final_elapsed_s": [c[-1][0] for c in cs], "curves": cs}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--batch", type=int, default=64, help="global batch (all ranks together)")
    ap.add_argument("--windows", type=int, default=5)
    ap.add_argument("--window-steps", type=int, default=40)
    ap.add_argument("--steps", type=int, default=0, help="steps of each run to a validation error (0 = skip)")
    ap.add_argument("--eval-every", type=int, default=100)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--result", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        return worker(a)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        one = throughput(a.dataset, 1, 2, a, tmp)
        ddp = throughput(a.dataset, 2, 1, a, tmp)
        res = {"dataset": str(a.dataset), "global_batch": a.batch, "1x2": one, "2x1": ddp,
               "ddp_speedup": ddp["steps_per_s"] / one["steps_per_s"]}
        if a.steps:
            res["to_validation_error"] = to_error(a.dataset, a, tmp)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
