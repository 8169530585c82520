"""What limits `affcli imitate` on move: the numbers behind docs/results/move.md, apart from the
`imitate --all` tables themselves.

    .venv/bin/python scripts/move_imitation_checks.py [--replay datasets/move.zarr] [--nearest STORE ...]
        [--demos datasets/move-demos.zarr] [--model CKPT=STORE ...] [--out docs/results/move_checks.json]

1. replay: every recorded robot rollout's own joints (T = 100, measured), played like a generated
   action (duration read from the trajectory, velocity feed-forward). The error against its recorded
   end is what execution alone costs, with a perfect action.
2. nearest: for every demo, the training robot rollout of the same object whose final displacement
   is nearest to the demo's, executed from the demo's start. A retrieval baseline without a model.
3. model: per checkpoint, the joint RMS of the generated action (object + final displacement given)
   against the recorded one, on the robot rollouts of the training and the held-out split.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from affcli import imitation as im
from affcli.data.tuples import load_rollouts
from affcli.sim.control import AgentFactory
from affcli.sim.world import World


def _stats(err: np.ndarray) -> dict:
    return {"n": int(len(err)), "success_3cm": int((err < 0.03).sum()), "median_cm": float(np.median(err) * 100),
            "p90_cm": float(np.percentile(err, 90) * 100), "max_cm": float(err.max() * 100)}


def _per_object(names: list[str], err: np.ndarray) -> dict:
    return {n: _stats(err[np.array(names) == n]) for n in dict.fromkeys(names)}


def replay(robot: Path) -> dict:
    rollouts, cfg = im.load_demos(robot)
    joints = load_rollouts(robot).joints[im.AGENT].astype(float)
    err = []
    with World() as world:
        agents = AgentFactory(world)
        for r, q in zip(rollouts, joints):
            ex = im.run_execution(world, agents, r, q, im.playback_duration(q, cfg))
            err.append(np.linalg.norm(ex.final[:2] - (ex.start + r.effect[-1])[:2]))
    return _per_object([r.object for r in rollouts], np.array(err))


def nearest(robot: Path, demos_path: Path) -> dict:
    out = im.imitate(im.ImitateConfig(demo=demos_path, all=True, nearest_rollout=robot))
    return _per_object([r.object for r in out.results], np.array([r.error for r in out.results]))


def model_rms(robot: Path, ckpt: Path) -> dict:
    ro = load_rollouts(robot)
    pred = im.load_predictor(ckpt)
    givens = [{"object": ro.depth[i], "effect": im.effect_observation(ro.effect[i].astype(float), 1)} for i in range(ro.n)]
    mean = np.stack([p[im.AGENT].mean for p in pred.predict_many(givens, want=[im.AGENT])])
    rms = np.sqrt(np.mean((mean[..., :-1] - ro.joints[im.AGENT][..., :-1]) ** 2, axis=(1, 2)))
    train = ro.train_mask()
    return {"checkpoint": str(pred.path), "train_rollouts": int(train.sum()),
            "joint_rms_rad": {"train": float(np.median(rms[train])), "held_out": float(np.median(rms[~train]))}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replay", type=Path, default=Path("datasets/move.zarr"), help="robot store whose rollouts are replayed")
    ap.add_argument("--nearest", type=Path, action="append", default=None,
                    help="robot store(s) the nearest-rollout baseline retrieves from (repeatable; default datasets/move.zarr)")
    ap.add_argument("--demos", type=Path, default=Path("datasets/move-demos.zarr"))
    ap.add_argument("--model", action="append", default=None, metavar="CKPT=STORE",
                    help="a checkpoint and the robot store it was trained on (repeatable; default checkpoints/move=datasets/move.zarr)")
    ap.add_argument("--out", type=Path, default=Path("docs/results/move_checks.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    models = [m.split("=", 1) for m in (args.model or ["checkpoints/move=datasets/move.zarr"])]
    res = {"replay_recorded": {str(args.replay): replay(args.replay)},
           "nearest_training_rollout": {str(s): nearest(s, args.demos) for s in (args.nearest or [Path("datasets/move.zarr")])},
           "model_joint_rms": [model_rms(Path(store), Path(ckpt)) for ckpt, store in models]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text(json.dumps(res, indent=1))
    tmp.replace(args.out)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
