"""Real durations on move: how well a model trained on a store with each rollout's real duration
predicts it, and what that does to the generated action in real time, against the fixed-length model
of the same data (the same arrays but `duration`, the same seed and settings), whose playback duration
can only be read off its trajectory (when the arm comes to rest, imitation.playback_duration).

    .venv/bin/python scripts/duration_checks.py --timed RUN --store STORE --fixed RUN [--out docs/results/durations]

On the held-out robot rollouts of STORE (every 5th target of each object), the xArm 7's action is
generated from the object image + the effect, given (a) at its final point only (imitation's query)
and (b) at 5 points. Per model and query:
- duration: the predicted (timed model) or rest-based duration against the recorded one, median and
  90th percentile of |predicted / recorded - 1|;
- real-time trajectory error: the generated joints played over that duration against the recorded
  joints over the recorded one, RMS (rad) on a 100 Hz grid up to the later end, each held at its last
  value after it ends (both arms are at rest by then).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from affcli import imitation as im
from affcli.data.tuples import load_rollouts
from affcli.io import atomic_write_text
from affcli.query import load

RATE = 100.0  # Hz of the common real-time grid


def real_time_rms(q_pred: np.ndarray, d_pred: float, q_true: np.ndarray, d_true: float) -> float:
    """RMS (rad) of the arm joints of two trajectories on normalised time, each played over its own
    duration, on a RATE grid up to the later end (a trajectory holds its last value after its end)."""
    t = np.arange(0.0, max(d_pred, d_true) + 1e-9, 1.0 / RATE)
    s = lambda q, d: np.stack([np.interp(np.minimum(t / d, 1.0), np.linspace(0, 1, len(q)), q[:, j])  # noqa: E731
                               for j in range(q.shape[1] - 1)], axis=1)
    return float(np.sqrt(np.mean((s(q_pred, d_pred) - s(q_true, d_true)) ** 2)))


def check(run: Path, store: Path, duration: str, points: int) -> dict:
    ro = load_rollouts(store)
    _, cfg = im.load_demos(store)
    rows = np.flatnonzero(~ro.train_mask())
    pred = load(run)
    givens = [{"object": ro.depth[i], "effect": im.effect_observation(ro.effect[i].astype(float), points)} for i in rows]
    gens = im.generate(pred, givens, cfg, duration=duration)
    d_true = ro.duration[rows]
    rel = np.abs(np.array([g.duration for g in gens]) / d_true - 1)
    rms = np.array([real_time_rms(g.action, g.duration, ro.joints["xarm7"][i].astype(float), d)
                    for g, i, d in zip(gens, rows, d_true)])
    strike = np.isin(np.array([o["name"] for o in ro.manifest["objects"]])[ro.object[rows]], ["sphere", "cylinder_lying"])
    out = {"n": int(len(rows)), "duration_rel_median": float(np.median(rel)), "duration_rel_p90": float(np.percentile(rel, 90)),
           "real_time_rms_rad": float(np.sqrt(np.mean(rms ** 2))),
           "strikes": {"duration_rel_median": float(np.median(rel[strike])), "real_time_rms_rad": float(np.sqrt(np.mean(rms[strike] ** 2)))}}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timed", type=Path, required=True, help="run trained on the store with durations")
    ap.add_argument("--fixed", type=Path, required=True, help="run trained on the same data without durations")
    ap.add_argument("--store", type=Path, required=True, help="the move store with durations (held-out rollouts)")
    ap.add_argument("--out", type=Path, default=Path("docs/results/durations"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    res = {"store": str(args.store), "timed": str(args.timed), "fixed": str(args.fixed), "queries": {}}
    for points, query in ((1, "object + final displacement"), (5, "object + effect (5 points)")):
        res["queries"][query] = {
            "timed, predicted duration": check(args.timed, args.store, "model", points),
            "timed, rest-based duration": check(args.timed, args.store, "rest", points),
            "fixed-length, rest-based duration": check(args.fixed, args.store, "rest", points)}
    lines = ["# Real durations: predicted vs read off the trajectory (move)", "",
             "Regenerate with `.venv/bin/python scripts/duration_checks.py "
             f"--timed {args.timed} --fixed {args.fixed} --store {args.store}`.", "",
             "Held-out robot rollouts; the xArm 7's action generated from the object image and the effect. Duration: "
             "|predicted / recorded - 1|. Real-time error: the generated joints over that duration against the recorded "
             "joints over the recorded duration, RMS on a 100 Hz grid.", "",
             "| query | model, duration | n | duration error, median (p90) | strikes: duration error | real-time RMS (rad) | strikes: real-time RMS |",
             "|---|---|---|---|---|---|---|"]
    for query, rows in res["queries"].items():
        for name, r in rows.items():
            lines.append(f"| {query} | {name} | {r['n']} | {100 * r['duration_rel_median']:.2f} % ({100 * r['duration_rel_p90']:.2f} %) | "
                         f"{100 * r['strikes']['duration_rel_median']:.2f} % | {r['real_time_rms_rad']:.4f} | {r['strikes']['real_time_rms_rad']:.4f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "checks.json", json.dumps(res, indent=1))
    atomic_write_text(args.out / "checks.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
