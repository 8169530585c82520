"""`affcli transfer`: continued training from a checkpoint with a new demonstration (e.g. one object
pushed by one robot) mixed with replay of the original training data, so that the old affordances
are not forgotten (paper §III-B, last paragraph).

The new run keeps the parent's channels, model config and normalisation (the latent space must stay
the same), counts its own steps from 0 and records its parent. Each batch takes `replay_ratio` of
its tuples from the replay data and the rest from the demo; every rollout of the demo dataset is
used, whatever its split (a held-out object is the point of a transfer demo).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from affcli import checkpoint
from affcli.data.tuples import load_rollouts
from affcli.errors import ConfigError, InputError
from affcli.lock import writer_lock
from affcli.model.config import Channels
from affcli.model.kinds import TRAINABLE
from affcli.train import build_session, check_run_dir, dataset_hash, fit, make_run_dir


@dataclass
class TransferRun:
    checkpoint: Path
    demo: Path
    replay: Path | None = None  # default: the parent's own training dataset
    replay_ratio: float = 0.5  # share of each batch drawn from the replay data
    steps: int = 1500
    out: Path | None = None  # default checkpoints/<parent run>-<demo name>
    seed: int | None = None  # default: the parent's seed
    resume: bool = False
    overwrite: bool = False


def default_out(parent: checkpoint.Checkpoint, demo: Path) -> Path:
    parent_name, demo_name = parent.run_dir.name, Path(demo).name.removesuffix(".zarr")
    # roll + roll-cone-kuka-left -> roll-cone-kuka-left, not roll-roll-cone-kuka-left
    return Path("checkpoints") / (demo_name if demo_name.startswith(f"{parent_name}-") else f"{parent_name}-{demo_name}")


def transfer_meta(parent: checkpoint.Checkpoint, run: TransferRun) -> dict:
    if not 0 <= run.replay_ratio < 1:
        raise ConfigError(f"--replay-ratio must be in [0, 1), got {run.replay_ratio}")
    if run.steps < 1:
        raise ConfigError(f"--steps must be ≥ 1, got {run.steps}")
    meta = parent.meta
    if meta.get("model_kind", "blended-cnmp") not in TRAINABLE:
        raise InputError(f"checkpoint {parent.path} is a {meta.get('model_kind')!r} model, which has nothing to train")
    channels = Channels.from_json(meta["channels"])
    demo = load_rollouts(run.demo)
    if demo.manifest["scenario"] != meta["scenario"]:
        raise InputError(f"demo {run.demo} is a {demo.manifest['scenario']!r} dataset; the checkpoint was trained on {meta['scenario']!r}")
    demo_channels = Channels.from_manifest(demo.manifest)
    model_agents = dict(channels.agents)
    for a, dof in demo_channels.agents:
        if model_agents.get(a) != dof:
            raise InputError(f"demo agent {a} ({dof} dof) is not a channel of the checkpoint ({channels.agents})")
    replay = Path(run.replay) if run.replay is not None else Path(meta["dataset"]["path"])
    replay_ro = load_rollouts(replay)
    demo_src = {"path": str(Path(run.demo).resolve()), "hash": dataset_hash(demo)}
    replay_src = {"path": str(replay.resolve()), "hash": dataset_hash(replay_ro),
                  # replay what the parent trained on: the same objects when it used a subset
                  "objects": meta["dataset"].get("objects") if run.replay is None else None}
    sources = [{**demo_src, "rows": "all", "weight": 1.0 - run.replay_ratio}]
    if run.replay_ratio > 0:
        sources.append({**replay_src, "rows": "train", "weight": run.replay_ratio})
    # the latent dumps and the ambiguity calibration use the "train" set (by name; see train.eval_order)
    eval_sets = {"train": {**replay_src, "rows": "train"}, "demo": {**demo_src, "rows": "all"}}
    if (~replay_ro.train_mask()).any():
        eval_sets["test"] = {**replay_src, "rows": "test"}
    train = {**meta["train"], "steps": int(run.steps)}
    if run.seed is not None:
        train["seed"] = int(run.seed)
    train["checkpoint_every"] = min(train["checkpoint_every"], run.steps)
    return {**{k: v for k, v in meta.items() if k not in ("rng", "ambiguity", "optim_structure", "saved")},
            "train": train, "sources": sources, "eval_sets": eval_sets, "step": 0,
            "parent": {"path": str(parent.path.resolve()), "step": parent.step},
            "demo": demo_src, "replay_ratio": run.replay_ratio}


def transfer(run: TransferRun, progress: bool = True) -> Path:
    """Continued training; returns the final checkpoint folder of the new run."""
    parent = checkpoint.load(run.checkpoint)
    out = Path(run.out) if run.out is not None else default_out(parent, run.demo)
    if out.resolve() == parent.run_dir.resolve():
        raise ConfigError(f"--out {out} is the parent's own run folder; choose another")
    meta = transfer_meta(parent, run)
    with writer_lock(out, "the run (with --resume)"):
        resume_from, clear = check_run_dir(out, run.resume, run.overwrite)
        if resume_from is not None:
            return fit(build_session(resume_from.meta, resume_from), out, progress)
        session = build_session(meta, init_weights=parent)  # checks the demo and replay data first
        make_run_dir(out, clear)
        return fit(session, out, progress)
