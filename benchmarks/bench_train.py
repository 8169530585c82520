"""Training speed: steps/s and tuples/s of the batched default loop against a batch-size-1 loop of
the same model (the way the original CNMP/DMBN code trains), timed in the same run, and the time
each needs to reach the same held-out error. Optionally the top ops of a torch profile. Prints JSON.

    python benchmarks/bench_train.py --dataset datasets/insert.zarr --budget 120 --profile
    python benchmarks/bench_train.py --dataset datasets/insert.zarr --budget 120 --lr 3e-3   # a larger step for the batch
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch


def session(dataset: Path, batch_size: int, seed: int = 0, model: dict | None = None, **train):
    """A training session at the defaults (the batch-1 reference: every sample's image decoded);
    `model`: [model] settings that differ from them (e.g. {"hidden": 256, "layers": 4})."""
    from affcli.model.config import ModelConfig, TrainConfig
    from affcli.train import build_session, new_record

    tcfg = TrainConfig(batch_size=batch_size, seed=seed, **train)
    if batch_size == 1:
        tcfg.image_targets = 0
    return build_session(new_record(dataset, ModelConfig(**(model or {})), tcfg)), tcfg


def step(s, tcfg) -> None:
    from affcli.train import train_step

    train_step(s)


def held_out(s, channel: str) -> float:
    s.model.eval()
    errs = s.evaluator.errors(s.model, s.device)
    s.model.train()
    return errs["test" if "test" in errs else "train"][channel]


def throughput(s, tcfg, seconds: float) -> dict:
    step(s, tcfg)  # warm-up
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step(s, tcfg)
        n += 1
    dt = time.perf_counter() - t0
    return {"steps_per_s": n / dt, "tuples_per_s": n * tcfg.batch_size / dt, "steps": n}


def curve(s, tcfg, budget: float, channel: str, every_s: float) -> list[tuple[float, float]]:
    """(training seconds, held-out RMS) every `every_s` of training time (evaluation not counted)."""
    out, trained, next_eval = [], 0.0, every_s
    while trained < budget:
        t = time.perf_counter()
        step(s, tcfg)
        trained += time.perf_counter() - t
        if trained >= next_eval:
            out.append((trained, held_out(s, channel)))
            next_eval += every_s
    return out


def compare_shapes(dataset: Path, shapes: list[str], seconds: float, repeats: int) -> dict:
    """Batched steps/s at each trajectory-MLP shape ("WIDTH" or "WIDTHxLAYERS", e.g. 256x4; an
    omitted depth is the scenario's), measured in turn (s1, s2, ..., s1, s2, ...) so that a change of
    the machine's load falls on every shape alike; medians, and each one's ratio to the first."""
    def parse(shape: str) -> dict:  # "256x4" -> {"hidden": 256, "layers": 4}; "256" -> {"hidden": 256}
        width, _, layers = shape.partition("x")
        return {"hidden": int(width), **({"layers": int(layers)} if layers else {})}

    sessions = {k: session(dataset, 64, model=parse(k)) for k in shapes}
    runs: dict[str, list[float]] = {k: [] for k in shapes}
    for _ in range(repeats):
        for k, (s, tcfg) in sessions.items():
            runs[k].append(throughput(s, tcfg, seconds)["steps_per_s"])
    med = {k: statistics.median(v) for k, v in runs.items()}
    return {"dataset": str(dataset), "torch_threads": torch.get_num_threads(), "steps_per_s": runs,
            "median_steps_per_s": med, "time_per_step_vs_first": {k: med[shapes[0]] / m for k, m in med.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--seconds", type=float, default=20.0, help="per throughput measurement")
    ap.add_argument("--budget", type=float, default=0.0, help="training seconds per loop for time-to-error (0 = skip)")
    ap.add_argument("--channel", default="effect", help="held-out channel for time-to-error")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--image-targets", type=int, default=None, help="batched loop: [train] image_targets (default: the default)")
    ap.add_argument("--share-images", type=int, choices=(0, 1), default=None, help="batched loop: [train] share_images")
    ap.add_argument("--lr", type=float, default=None, help="batched loop: [train] lr (the batch-1 reference keeps the default)")
    ap.add_argument("--widths", default=None, help="only the batched loop at these [model] hidden widths, each with an "
                    "optional xLAYERS depth (e.g. 128,256 or 256x3,256x4), interleaved --repeats times in one run: "
                    "steps/s per shape (medians) and their ratio to the first")
    ap.add_argument("--repeats", type=int, default=3, help="with --widths: measurements per shape")
    a = ap.parse_args()
    if a.widths:
        print(json.dumps(compare_shapes(a.dataset, a.widths.split(","), a.seconds, a.repeats), indent=1))
        return
    opts = {k: v for k, v in (("image_targets", a.image_targets), ("lr", a.lr),
                              ("share_images", None if a.share_images is None else bool(a.share_images))) if v is not None}

    res: dict = {"dataset": str(a.dataset), "torch_threads": torch.get_num_threads(), "batched_options": opts}
    batched, tb = session(a.dataset, 64, **opts)
    single, t1 = session(a.dataset, 1)
    res["batched"] = throughput(batched, tb, a.seconds)
    res["batch1_reference"] = throughput(single, t1, a.seconds)
    res["tuples_per_s_ratio"] = res["batched"]["tuples_per_s"] / res["batch1_reference"]["tuples_per_s"]
    if a.budget > 0:
        # the batched loop is evaluated 4x as often: the time at which it reaches the reference's
        # best is what is read off its curve
        cb = curve(session(a.dataset, 64, **opts)[0], tb, a.budget, a.channel, a.budget / 40)
        c1 = curve(session(a.dataset, 1)[0], t1, a.budget, a.channel, a.budget / 10)
        best1 = min(e for _, e in c1)
        reach = next((t for t, e in cb if e <= best1), None)
        res["time_to_error"] = {"channel": a.channel, "budget_s": a.budget, "batch1_best": best1,
                                "batch1_time_s": next(t for t, e in c1 if e == best1),
                                "batched_time_to_same_s": reach, "batched_best": min(e for _, e in cb),
                                "batched_curve": cb, "batch1_curve": c1}
    if a.profile:
        from torch.profiler import ProfilerActivity, profile

        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(10):
                step(batched, tb)
        total = sum(e.self_cpu_time_total for e in prof.key_averages())
        top = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:8]
        res["profile_top_self_cpu"] = [{"op": e.key, "share": e.self_cpu_time_total / total} for e in top]
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
