"""`affcli transfer`: continued training from a checkpoint with a new demonstration (e.g. one object
pushed by one robot) mixed with replay of the original training data, so that the old affordances
are not forgotten (paper §III-B, last paragraph).

The new run keeps the parent's channels, model config and normalisation (the latent space must stay
the same), counts its own steps from 0 and records its parent. Each batch takes `replay_ratio` of
its tuples from the replay data and the rest from the demo; every rollout of the demo dataset is
used, whatever its split (a held-out object is the point of a transfer demo).

With `new_agent`, the demo brings a robot the checkpoint has no channel for (the paper's conclusion:
"the only way [to introduce more robots] is to retrain the whole system"). The run adds that agent's
encoder and decoder (freshly initialised; its normalisation fitted on the demo's rollouts of it) and
trains them on the demo, with the shared affordance space fine-tuned with replay of the parent's data
(`shared = "finetune"`, the default) or frozen (`shared = "frozen"`: every other weight stays the
parent's, so the old agents answer exactly as before; no replay is needed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from affcli import checkpoint
from affcli.data.sources import DataSource
from affcli.data.tuples import load_rollouts
from affcli.errors import ConfigError, InputError
from affcli.data.normalize import Normalizer, duration_key
from affcli.lock import writer_lock
from affcli.model.config import Channels
from affcli.model.kinds import BLENDED
from affcli.run_record import RunRecord
from affcli.train import build_session, check_run_dir, fit, make_run_dir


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
    new_agent: str | None = None  # the demo's agent to add as a new channel (module doc)
    # with new_agent: "finetune" (every weight, with replay) or "frozen" (only the new agent's) the
    # shared space. Fine-tuning is the default: frozen, the new encoder is never asked to agree with
    # the old agents (the demo's tuples hold only the newcomer), and grasp's UR10 generated from
    # Baxter's action came out 5-7x worse (docs/results/new-agent.md)
    shared: str = "finetune"


SHARED_MODES = ("frozen", "finetune")


def default_out(parent: checkpoint.Checkpoint, demo: Path) -> Path:
    parent_name, demo_name = parent.run_dir.name, Path(demo).name.removesuffix(".zarr")
    # roll + roll-cone-kuka-left -> roll-cone-kuka-left, not roll-roll-cone-kuka-left
    return Path("checkpoints") / (demo_name if demo_name.startswith(f"{parent_name}-") else f"{parent_name}-{demo_name}")


def parent_ref(path: Path, step: int) -> dict:
    """How a transfer run records its parent checkpoint folder (RunRecord.parent): its path and step."""
    return {"path": str(Path(path).resolve()), "step": step}


def transfer_record(parent: checkpoint.Checkpoint, run: TransferRun) -> RunRecord:
    if not 0 <= run.replay_ratio < 1:
        raise ConfigError(f"--replay-ratio must be in [0, 1), got {run.replay_ratio}")
    if run.steps < 1:
        raise ConfigError(f"--steps must be ≥ 1, got {run.steps}")
    rec = parent.record
    if not rec.trainable:
        raise InputError(f"checkpoint {parent.path} is a {rec.model_kind!r} model, which has nothing to train")
    demo = load_rollouts(run.demo)
    if demo.manifest["scenario"] != rec.scenario:
        raise InputError(f"demo {run.demo} is a {demo.manifest['scenario']!r} dataset; the checkpoint was trained on {rec.scenario!r}")
    model_agents = dict(rec.channels.agents)
    channels, norm, replay_ratio = rec.channels, rec.norm, run.replay_ratio
    if run.new_agent is not None:
        channels, norm = _with_new_agent(rec, demo, run)
        model_agents = dict(channels.agents)
        replay_ratio = 0.0 if run.shared == "frozen" else run.replay_ratio  # frozen: nothing to keep
    for a, dof in Channels.from_manifest(demo.manifest).agents:
        if model_agents.get(a) != dof:
            raise InputError(f"demo agent {a} ({dof} dof) is not a channel of the checkpoint ({rec.channels.agents})"
                             + ("" if run.new_agent else "; add a new robot with --new-agent NAME"))
    replay = Path(run.replay) if run.replay is not None else Path(rec.dataset.path)
    replay_ro = load_rollouts(replay)
    demo_src = DataSource.of(demo)
    # replay what the parent trained on: the same objects when it used a subset
    replay_src = DataSource.of(replay_ro, rec.dataset.objects if run.replay is None else None)
    sources = [demo_src.with_rows("all", 1.0 - replay_ratio)]
    if replay_ratio > 0:
        sources.append(replay_src.with_rows("train", replay_ratio))
    # the latent dumps and the ambiguity calibration use the "train" set (by name); a new agent's
    # thresholds come from the demo, the only rows that have it (the parent's agents keep theirs)
    eval_sets = {"train": replay_src.with_rows("train"), "demo": demo_src.with_rows("all")}
    if run.new_agent is not None:
        eval_sets = {"train": demo_src.with_rows("all"), "replay": replay_src.with_rows("train")}
    if (~replay_ro.train_mask()).any():
        eval_sets["test"] = replay_src.with_rows("test")
    train = replace(rec.train, steps=int(run.steps), checkpoint_every=min(rec.train.checkpoint_every, run.steps),
                    seed=rec.train.seed if run.seed is None else int(run.seed))
    kept = {"ambiguity": rec.ambiguity, "calibration": rec.calibration, "feasibility": rec.feasibility} if run.new_agent else \
        {"ambiguity": {}, "calibration": {}, "feasibility": {}}
    return rec.copy(train=train.validate(), sources=sources, eval_sets=eval_sets, step=0, rng=None, **kept,
                    channels=channels, norm=norm, val_score=None,
                    train_only=[run.new_agent] if run.new_agent is not None and run.shared == "frozen" else None,
                    parent=parent_ref(parent.path, parent.step),
                    demo=demo_src, replay_ratio=replay_ratio)


def _with_new_agent(rec: RunRecord, demo, run: TransferRun) -> tuple[Channels, Normalizer]:
    """The parent's channels with the demo's agent `run.new_agent` appended (the other channels keep
    their order, so every weight of the parent keeps its place), and the parent's normalisation with
    that agent's statistics fitted on the demo's rollouts of it."""
    name = run.new_agent
    if run.shared not in SHARED_MODES:
        raise ConfigError(f"--shared must be one of {', '.join(SHARED_MODES)}, got {run.shared!r}")
    if rec.model_kind != BLENDED:
        raise InputError(f"--new-agent needs a blended CNMP checkpoint; {rec.label} has no shared latent space to add a robot to")
    if name in dict(rec.channels.agents):
        raise InputError(f"--new-agent {name}: the checkpoint already has an agent {name!r} "
                         f"({', '.join(a for a, _ in rec.channels.agents)}); continue it without --new-agent")
    if name not in demo.agents or not (demo.agent == demo.agents.index(name)).any():
        raise InputError(f"--new-agent {name}: demo {run.demo} has no rollouts of {name!r} (it has {', '.join(demo.agents)})")
    # the demo's image size, effect and T are checked with every source's when the run is built (data/sampler.py)
    channels = replace(rec.channels, agents=(*rec.channels.agents, (name, dict(Channels.from_manifest(demo.manifest).agents)[name])))
    fitted = Normalizer.fit(demo, np.flatnonzero(demo.agent == demo.agents.index(name)))
    keys = [k for k in (name, duration_key(name)) if k in fitted.mean and (k == name or channels.timed)]
    norm = Normalizer({**rec.norm.mean, **{k: fitted.mean[k] for k in keys}}, {**rec.norm.std, **{k: fitted.std[k] for k in keys}})
    return channels, norm


def transfer(run: TransferRun, progress: bool = True) -> Path:
    """Continued training; returns the final checkpoint folder of the new run."""
    parent = checkpoint.load(run.checkpoint)
    out = Path(run.out) if run.out is not None else default_out(parent, run.demo)
    if out.resolve() == parent.run_dir.resolve():
        raise ConfigError(f"--out {out} is the parent's own run folder; choose another")
    record = transfer_record(parent, run)
    with writer_lock(out, "the run (with --resume)"):
        resume_from, clear = check_run_dir(out, run.resume, run.overwrite)
        if resume_from is not None:
            was = resume_from.record.parent or {}
            if was != parent_ref(parent.path, parent.step):  # continuing it would train on from another checkpoint than asked
                raise InputError(f"--resume: {out} was transferred from {was.get('path')} (step {was.get('step')}), not from "
                                 f"{parent.path.resolve()} (step {parent.step}); give that checkpoint, or --overwrite to start again")
            return fit(build_session(resume_from.record, resume_from), out, progress)
        session = build_session(record, init_weights=parent)  # checks the demo and replay data first
        make_run_dir(out, clear)
        return fit(session, out, progress)
