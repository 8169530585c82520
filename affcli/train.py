"""`affcli train`: fit the blended CNMP on a dataset's training split, with periodic held-out
evaluation, metrics (metrics.jsonl), latent dumps (latents/) and atomic checkpoints.

One training loop (`fit`) serves a new run, a resumed run and `affcli transfer`: a run is fully
described by its record (affcli/run_record.py: configs, channels, normalisation, data sources with
their mixing weights), so resuming rebuilds the same sampler and continues the same random stream
bit for bit. A data-parallel run (affcli/distributed.py) is the same loop in every rank: each rank
draws its share of the batch, the gradients are averaged in one all-reduce, and rank 0 alone
evaluates and writes.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from affcli import checkpoint, distributed, threads
from affcli.data.normalize import Normalizer
from affcli.data.sampler import Sampler
from affcli.data.sources import DataSource, source_tuples
from affcli.data.tuples import Rollouts, load_rollouts, select_objects
from affcli.errors import ConfigError, InputError
from affcli.evaluation.calibration import fit_maps
from affcli.evaluation.evaluator import Evaluator, ambiguity_thresholds, feasibility_thresholds, tuple_latents
from affcli.evaluation.loading import pick_device, run_evaluator
from affcli.io import output_dir
from affcli.lock import writer_lock
from affcli.model.baseline import BaselineConfig
from affcli.model.config import EXECUTED_SELECTION, Channels, ModelConfig, TrainConfig, lr_at
from affcli.model.kinds import BLENDED, CONCAT, KNN, build_model, check_kind
from affcli.run_record import RunRecord


@dataclass
class TrainRun:
    dataset: Path
    out: Path | None = None  # run folder; default checkpoints/<dataset name>
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    resume: bool = False
    overwrite: bool = False
    kind: str = BLENDED  # or a baseline: CONCAT, KNN (affcli/model/kinds.py)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)  # options of baseline-concat
    objects: list[str] | None = None  # train on these objects only (names or families); None = all
    threads: int | None = None  # --threads: overrides train.threads, a resumed run's too (it is not part of the model)


def default_run_dir(dataset: Path) -> Path:
    return Path("checkpoints") / Path(dataset).name.removesuffix(".zarr")


@dataclass
class Session:
    """Everything the loop needs; built from a run's record (plus a checkpoint when resuming)."""

    record: RunRecord
    model: torch.nn.Module  # a model kind of affcli/model/kinds.py
    optimizer: torch.optim.Optimizer | None  # None for the nearest-neighbour index
    sampler: Sampler
    evaluator: Evaluator
    rng: np.random.Generator
    device: torch.device
    step: int = 0
    threads: int = 0  # torch CPU threads the run uses (affcli/threads.py)
    world: distributed.World | None = None  # the ranks of a data-parallel run; None: one process
    # with [train] ema: the moving average of model.parameters() (same order), which evaluations and
    # checkpoints use (averaged_weights); None: off
    average: list[torch.Tensor] | None = None
    averaged: bool = False  # the model holds the average now (inside averaged_weights)

    @property
    def main(self) -> bool:
        """The process that evaluates and writes: the only one, or rank 0."""
        return self.world is None or self.world.main


def build_session(record: RunRecord, ckpt: checkpoint.Checkpoint | None = None,
                  init_weights: checkpoint.Checkpoint | None = None, world: distributed.World | None = None) -> Session:
    tcfg = record.train
    device = pick_device(tcfg)
    if device.type == "cuda" and world is not None:
        device = torch.device("cuda", torch.cuda.current_device())  # the local rank's (distributed.joined)
    n_threads = threads.apply(tcfg.threads, _group(world)) if device.type == "cpu" else torch.get_num_threads()
    cache: dict = {}
    sources = [(source_tuples(s, cache), s.weight) for s in record.sources]
    sampler = Sampler(sources, record.channels, record.norm)
    evaluator = run_evaluator(record, cache)
    torch.manual_seed(tcfg.seed)
    model = build_model(record.model_kind, record.channels, record.model, record.baseline, record.knn_size, sampler)
    if record.model_kind == KNN:
        record = record.copy(knn_size=int(model.image.shape[0]))
    for src in (init_weights, ckpt):
        if src is not None:
            checkpoint.load_weights(model, src, channel_prefixes(new_channels(record, src.record)))
    model.to(device)
    params = list(model.parameters())
    if record.train_only is not None:  # transfer --new-agent, shared space frozen
        trained = channel_prefixes(record.train_only)
        for name, p in model.named_parameters():
            p.requires_grad_(name.startswith(trained))
        params = [p for p in params if p.requires_grad]
    # fused: one kernel for every parameter's update instead of a loop of small ops per parameter
    # (an Adam step was 14 % of a batched step and most of a batch-1 step; docs/performance.md)
    optimizer = torch.optim.Adam(params, lr=tcfg.lr, fused=True) if record.trainable else None
    rng = np.random.default_rng(distributed.rank_seed(tcfg.seed, world))
    step = 0
    if ckpt is not None:
        states = [ckpt.record.rng, *(ckpt.record.rank_rngs or [])]  # by rank
        rank = 0 if world is None else world.rank
        if ckpt.optim is None or len(states) <= rank or states[rank] is None:
            raise InputError(f"checkpoint {ckpt.path} has no optimizer or RNG state: cannot resume from it")
        optimizer.load_state_dict(ckpt.optim)
        rng.bit_generator.state = states[rank]
        step = ckpt.step
    average = None
    if tcfg.ema and optimizer is not None:
        # the average starts from the weights loaded (a checkpoint's model.safetensors is the
        # average; its training.safetensors the weights trained), else from the initialisation
        average = [p.detach().clone() for p in model.parameters()]
        if ckpt is not None and ckpt.training is not None:
            model.load_state_dict({k: v.to(device) for k, v in ckpt.training.items()})
    return Session(record, model, optimizer, sampler, evaluator, rng, device, step, n_threads, world, average)


@contextmanager
def averaged_weights(s: Session):
    """Inside: the model holds the weights' moving average ([train] ema), and this yields the
    trained weights (a state dict, for the checkpoint to keep); they are put back on leaving.
    Without an average, or when already inside, the model is left as it is and this yields None."""
    if s.average is None or s.averaged:
        yield None
        return
    params = list(s.model.parameters())
    trained = {k: v.detach().clone() for k, v in s.model.state_dict().items()}
    with torch.no_grad():
        for p, a in zip(params, s.average):
            p.copy_(a)
    s.averaged = True
    try:
        yield trained
    finally:
        s.model.load_state_dict(trained)
        s.averaged = False


def new_channels(record: RunRecord, source: RunRecord) -> list[str]:
    """The trajectory channels of `record` that the checkpoint of `source` has no weights for."""
    return [c for c in record.channels.traj if c not in source.channels.traj]


def channel_prefixes(channels: list[str]) -> tuple[str, ...]:
    """Parameter-name prefixes of the per-channel parts of the blended CNMP: encoder, decoder and
    duration head of each trajectory channel."""
    return tuple(f"{part}.{c}." for c in channels for part in ("encoders", "decoders", "durations"))


def _group(world: distributed.World | None) -> tuple[int, ...]:
    """The run's processes on this machine, which split its free cores (affcli/threads.py)."""
    return () if world is None else world.local_pids


def new_record(dataset: Path, mcfg: ModelConfig, tcfg: TrainConfig, kind: str = BLENDED,
               baseline: BaselineConfig | None = None, objects: list[str] | None = None) -> RunRecord:
    """The record of a new training run on a dataset's training split (normalisation fitted on it)."""
    check_kind(kind)
    ro = load_rollouts(dataset)
    channels = Channels.from_manifest(ro.manifest)
    mcfg = mcfg.for_scenario(ro.manifest["scenario"], blended=kind == BLENDED).validate(channels)  # a copy
    tcfg = tcfg.for_scenario(ro.manifest["scenario"], blended=kind == BLENDED).validate()  # a copy
    if tcfg.select == "executed" and ro.manifest["scenario"] not in EXECUTED_SELECTION:
        raise ConfigError(f"train.select = \"executed\" executes the validation rows' imitation query, which only "
                          f"{', '.join(EXECUTED_SELECTION)} has; {ro.manifest['scenario']} selects by the validation error")
    if tcfg.query_share and set(tcfg.query_given) - set(channels.names):
        raise ConfigError(f"train.query_given {list(tcfg.query_given)}: not channels of this dataset ({channels.names})")
    train_mask = ro.train_mask()
    chosen = None
    if objects:
        chosen = select_objects(ro.manifest["objects"], objects)
        train_mask &= np.isin(ro.object, chosen)
    train_rows = np.flatnonzero(train_mask)
    if train_rows.size == 0:
        raise InputError(f"dataset {dataset} has no training rollouts (every object is in the test split"
                         + (" or not among --objects)" if objects else ")"))
    src = DataSource.of(ro, chosen)
    fit = "train"
    # carve validation rows for checkpoint selection (whole objects, or every val_every-th rollout
    # when the split has enough); the nearest-neighbour index is not trained, so there is nothing to
    # select, and it indexes every training rollout
    carved = None
    if tcfg.val_objects and kind != KNN:
        carved = replace(src, val_objects=validation_objects(ro, tcfg.val_objects, chosen))
    elif tcfg.val_every and kind != KNN:
        carved = replace(src, val_every=tcfg.val_every)
    if carved is not None:
        val_rows = ro.val_mask(carved.val_every, carved.val_objects) & train_mask  # as source_tuples reads it
        if tcfg.val_objects and not (train_mask & ~val_rows).any():  # the user named them: an error, not a skip
            raise InputError(f"train.val_objects {list(tcfg.val_objects)} leave no object to train on")
        if val_rows.any() and (train_mask & ~val_rows).any():
            src, fit = carved, "fit"
            train_rows = np.flatnonzero(train_mask & ~val_rows)
    eval_sets = {"train": src.with_rows(fit)}
    if fit == "fit":
        eval_sets["val"] = src.with_rows("val")
    if (~ro.train_mask()).any():
        eval_sets["test"] = src.with_rows("test")
    # a copy (the caller keeps its config); a baseline has no blended latent to dump
    tcfg = replace(tcfg, latents_every=tcfg.latents_every if kind == BLENDED else 0)
    # through JSON and back: a fresh run uses exactly the float32 statistics a resumed one reads
    norm = Normalizer.from_json(Normalizer.fit(ro, train_rows).to_json())
    return RunRecord(
        model_kind=kind, model=mcfg, train=tcfg, channels=channels, norm=norm, scenario=ro.manifest["scenario"],
        dataset=src, sources=[src.with_rows(fit, 1.0)], eval_sets=eval_sets,
        objects=[o["name"] for o in ro.manifest["objects"]], outcomes=list(ro.manifest["outcomes"]),
        baseline=(baseline or BaselineConfig()).validate() if kind == CONCAT else None,
    )


def validation_objects(ro: Rollouts, names: tuple[str, ...], chosen: list[int] | None) -> list[int]:
    """Indices of the validation objects `names` (names or families): training objects of the store,
    and among the run's --objects when it has them."""
    idx = select_objects(ro.manifest["objects"], list(names))
    train = ro.train_mask()
    test = [ro.manifest["objects"][i]["name"] for i in idx if not train[ro.object == i].any()]
    if test:
        raise InputError(f"train.val_objects: {test} have no training rollouts (held-out objects are the test split)")
    if chosen is not None and not set(idx) <= set(chosen):
        raise InputError(f"train.val_objects {list(names)} must be among --objects")
    return idx


# -- the loop ------------------------------------------------------------------------------------------
def train_step(s: Session) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """One optimiser step on a fresh training batch (the loop's and the training benchmark's). In a
    data-parallel run: on this rank's share of the batch, with the gradients averaged over the ranks;
    the loss and its terms returned are those of the whole batch."""
    tcfg = s.record.train
    size = distributed.share(tcfg.batch_size, s.world)
    batch = s.sampler.draw(s.rng, size, tcfg.max_obs, tcfg.n_targets, tcfg.keep_prob,
                           full=s.model.full_trajectories, final_obs_prob=tcfg.final_obs_prob,
                           image_of_object=tcfg.image_of_object, image_targets=tcfg.image_targets,
                           share_images=tcfg.share_images, speed_targets=tcfg.speed_targets,
                           speed_targets_on=tcfg.speed_targets_on,
                           target_pairs=bool(s.record.model.velocity_loss), image_target=tcfg.image_target,
                           query_share=tcfg.query_share, query_given=tcfg.query_given).to(s.device)
    loss, per = s.model.loss(batch)
    for group in s.optimizer.param_groups:
        group["lr"] = lr_at(tcfg, s.step)
    s.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if s.world is not None:
        terms = distributed.average_gradients(s.world, list(s.model.parameters()), size / tcfg.batch_size,
                                              [loss, *per.values()])  # (1 + n_channels,)
        loss, per = terms[0], dict(zip(per, terms[1:]))
    s.optimizer.step()
    if s.average is not None:  # avg <- ema * avg + (1 - ema) * weights
        with torch.no_grad():
            for a, p in zip(s.average, s.model.parameters()):
                a.lerp_(p, 1 - tcfg.ema)
    s.step += 1
    return loss, per


def fit(s: Session, run_dir: Path, progress: bool = True) -> Path | None:
    """Train from s.step to train.steps; returns the final checkpoint folder (None on the ranks but
    0 of a data-parallel run: rank 0 alone evaluates and writes metrics, latents and checkpoints)."""
    tcfg = s.record.train
    if s.main:
        _trim_logs(run_dir, s.step)
    metrics = open(run_dir / "metrics.jsonl", "a") if s.main else None
    last = None
    best = _best_score(run_dir) if s.main else float("inf")
    t0 = time.perf_counter()
    saved_at = time.monotonic()
    governor = threads.Governor(tcfg.threads, s.threads, group=_group(s.world)) if s.device.type == "cpu" else None
    with _progress(progress and s.main, s.step, tcfg.steps) as bar, _DeferredInterrupt() as interrupt:
        task = bar.add_task("train", total=tcfg.steps, completed=s.step, loss="-", info="")
        s.model.train()
        if s.step == 0 and tcfg.latents_every and s.model.has_latent and s.main:
            _save_latents(s, run_dir)  # the initial latents: where the PCA figure's trajectories start
        while s.step < tcfg.steps:
            loss, per = train_step(s)
            if governor is not None:
                s.threads = governor.update()  # another process may have taken (or left) cores
            done = s.step == tcfg.steps
            if s.main and (s.step % tcfg.eval_every == 0 or done):
                rec, best = _evaluate(s, run_dir, loss, per, time.perf_counter() - t0, best)
                metrics.write(json.dumps(rec) + "\n")
                metrics.flush()
                bar.update(task, info=_summary(rec["rms"]))
            if s.main and tcfg.latents_every and s.model.has_latent and (s.step % tcfg.latents_every == 0 or done):
                _save_latents(s, run_dir)
            # a checkpoint every checkpoint_every steps, at the end, after checkpoint_seconds of wall
            # clock since the last one, and on Ctrl-C (after the step in flight, so that it is whole).
            # The flag is read once: a Ctrl-C between two reads would stop without the checkpoint.
            # The ranks of a data-parallel run agree on both (the signal or the clock may reach one first).
            stop, due = distributed.any_rank(s.world, interrupt.hit, time.monotonic() - saved_at >= tcfg.checkpoint_seconds)
            if s.step % tcfg.checkpoint_every == 0 or done or stop or due:
                last = save_session(s, run_dir)
                saved_at = time.monotonic()
            bar.update(task, completed=s.step, loss=f"{loss.item():.3f}")
            if stop:
                if s.main:
                    metrics.close()
                    print(f"affcli: saved {last} (step {s.step})", file=sys.stderr)
                raise KeyboardInterrupt
    if not s.main:
        return None
    metrics.close()
    return last if last is not None else checkpoint.resolve(run_dir, newest=True)


def _evaluate(s: Session, run_dir: Path, loss: torch.Tensor, per: dict, elapsed: float, best: float) -> tuple[dict, float]:
    """One held-out evaluation, of the weights' average with [train] ema: its metrics record, and
    the `best` or candidate checkpoint it earns; returns the record and the best validation score."""
    tcfg = s.record.train
    with averaged_weights(s):
        s.model.eval()
        rms = s.evaluator.errors(s.model, s.device)
        rec = {"step": s.step, "loss": loss.item(), "nll": {k: float(v) for k, v in per.items()},
               "rms": rms, "elapsed_s": round(elapsed, 2), "threads": s.threads}
        if "val" in s.evaluator.names:  # checkpoint selection on the validation rows
            rec["val_score"] = score = s.evaluator.selection_score(s.model, s.device)
            is_best = score < best
            candidate = tcfg.select == "executed" and s.step >= CANDIDATES_FROM * tcfg.steps
            if is_best or candidate:  # one record (its thresholds and maps) for both folders
                save_session(s, run_dir, val_score=score, best=is_best, candidate=candidate)
            best = min(best, score)
        s.model.train()
    return rec, best


class _DeferredInterrupt:
    """Ctrl-C while training: finish the optimiser step in flight, then checkpoint and stop (an
    interrupt in the middle of a step would leave weights half-updated). A second Ctrl-C stops at once."""

    def __enter__(self):
        self.hit = False
        self._old = None
        if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        if self.hit:
            raise KeyboardInterrupt
        self.hit = True

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def index_only(s: Session, run_dir: Path) -> Path:
    """A model without training (nearest neighbour): one metrics line and one checkpoint."""
    rms = s.evaluator.errors(s.model, s.device)
    with open(run_dir / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"step": 0, "rms": rms}) + "\n")
    return save_session(s, run_dir)


def save_session(s: Session, run_dir: Path, val_score: float | None = None, best: bool = False,
                 candidate: bool = False) -> Path | None:
    """A checkpoint of the session. Without val_score the periodic one: written by rank 0 with every
    rank's generator state, which each rank sends here (the other ranks return None). With val_score
    (rank 0 alone, no optimizer state): the run's `best` (best), a candidate for it (candidate), or
    both from the same record; returns the last folder written. With [train] ema every folder's
    weights are the average, and the periodic one keeps the weights being trained beside them."""
    states = [s.rng.bit_generator.state] if val_score is not None else distributed.gather(s.world, s.rng.bit_generator.state)
    if not s.main:
        return None
    with averaged_weights(s) as trained:  # trained: None inside an evaluation (which saves no optimizer)
        s.model.eval()
        # a channel the training set cannot calibrate (a transfer --new-agent run's parent agents, absent
        # from its demo) keeps the value its record came with (the parent's)
        rec = s.record
        record = rec.copy(step=s.step, rng=states[0], rank_rngs=states[1:] or None, val_score=val_score,
                          ambiguity={**rec.ambiguity, **ambiguity_thresholds(s.model, s.evaluator, s.device)},
                          calibration={**rec.calibration, **{c: m.to_json() for c, m in fit_maps(s.model, s.evaluator, s.device).items()}},
                          feasibility={**rec.feasibility, **feasibility_thresholds(s.model, s.evaluator, s.device)})
        s.model.train()
        if val_score is None:
            return checkpoint.save(run_dir, record, s.model, s.optimizer, training=trained)
        path = checkpoint.save(run_dir, record, s.model, None, best=True) if best else None
        if candidate:
            path = checkpoint.save(run_dir, record, s.model, None, candidate=True)
        return path


def _best_score(run_dir: Path) -> float:
    """The validation score of the run's `best` checkpoint (inf when it has none yet)."""
    try:
        score = checkpoint.load_record(run_dir / checkpoint.BEST).val_score
    except InputError:
        return float("inf")
    return float("inf") if score is None else score


def _save_latents(s: Session, run_dir: Path) -> None:
    """latents/step-N.npz: L^F of every training tuple (all channels given) and the tuple keys."""
    with averaged_weights(s):
        s.model.eval()
        latent = tuple_latents(s.model, s.evaluator, s.device)
        s.model.train()
    ts = s.evaluator.tuples("train")  # the tuples tuple_latents encodes
    folder = run_dir / "latents"
    folder.mkdir(exist_ok=True)
    keys = {k: np.array([d.get(k, -1) for d in ts.keys]) for k in ts.keys[0]}
    tmp = folder / f".step-{s.step:08d}.tmp-{os.getpid()}.npz"
    np.savez(tmp, latent=latent, step=np.array(s.step), **{f"key_{k}": v for k, v in keys.items()})
    os.replace(tmp, folder / f"step-{s.step:08d}.npz")


def _trim_logs(run_dir: Path, step: int) -> None:
    """Drop metrics logged after the checkpoint a run resumes from, so that none is duplicated."""
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return
    kept = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["step"] <= step:
                kept.append(line)
        except (json.JSONDecodeError, KeyError, TypeError):
            continue  # a line cut by a kill
    tmp = path.with_name(".metrics.jsonl.tmp")
    tmp.write_text("".join(line + "\n" for line in kept))
    os.replace(tmp, path)


def _summary(rms: dict) -> str:
    split = "test" if "test" in rms else next(iter(rms))
    return f"{split} rms " + " ".join(f"{k}={v:.3g}" for k, v in rms[split].items())


def _progress(enabled: bool, start: int, total: int):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("loss {task.fields[loss]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[info]}"),
                    console=Console(stderr=True), disable=not enabled)


# -- entry point ---------------------------------------------------------------------------------------
# TrainConfig.select = "executed": the evaluations from this share of the run's steps on each keep a
# candidate checkpoint (cand-STEP); by then move's validation error has flattened out (within 10 % of
# its best from about step 3000 of 4000), while how its strikes land still changes from one to the next
CANDIDATES_FROM = 0.75


# What a run folder holds (written by fit/save_session/checkpoint.save): only these may be deleted
# by --overwrite; a folder with anything else in it is not ours to empty.
RUN_ENTRIES = ("metrics.jsonl", "latents", checkpoint.LATEST, "ckpt-*", ".ckpt-*.tmp-*", ".metrics.jsonl.tmp",
               f"{checkpoint.CANDIDATE_PREFIX}*", f".{checkpoint.CANDIDATE_PREFIX}*.tmp-*", "selection.json", ".selection.json.tmp",
               f".{checkpoint.LATEST}.tmp-*", checkpoint.BEST, f".{checkpoint.BEST}.tmp-*", f".{checkpoint.BEST}.old-*",
               # the results `affcli report` caches beside a run, each keyed by the checkpoint's step (so a
               # resumed run recomputes them): report/runs.py, report/execution.py, report/scenarios/move.py
               "eval-test-*.json", "execution-*.json", "imitation-*.json")


def foreign_entries(out: Path) -> list[str]:
    """Names in a run folder that affcli does not write (empty for a run folder or an empty one)."""
    return sorted(p.name for p in out.iterdir() if not any(p.match(pat) for pat in RUN_ENTRIES))


def check_run_dir(out: Path, resume: bool, overwrite: bool) -> tuple[checkpoint.Checkpoint | None, bool]:
    """(the checkpoint to resume from or None, whether an old run must be cleared first). Changes
    nothing: a command builds its session (checking every input) before make_run_dir touches `out`.
    Never lets a run write into, or clear, a folder holding anything that is not part of a run."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a run folder")
    foreign = foreign_entries(out) if out.exists() else []
    if foreign:
        raise InputError(f"--out {out} is not empty and is not an affcli run folder (it holds {', '.join(foreign[:3])}"
                         f"{', …' if len(foreign) > 3 else ''}); choose another --out")
    if resume and any(out.glob("ckpt-*/meta.json")):
        return checkpoint.load(out, with_optim=True, newest=True), False
    if out.exists() and any(out.iterdir()) and not resume:
        if not overwrite:
            raise InputError(f"{out} already holds a run; use --resume to continue it or --overwrite to replace it")
        return None, True
    output_dir(out, create=False)
    return None, False


def make_run_dir(out: Path, clear: bool) -> None:
    """Create the run folder; clear=True first deletes an old run's entries (check_run_dir has made
    sure that nothing else is there)."""
    if clear:
        for entry in out.iterdir():
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    output_dir(out)


@dataclass
class _Start:
    """What a run does, decided by rank 0 (or the one process) and sent to every rank."""

    record: RunRecord | None  # the run to train (None: nothing left to do)
    ckpt: Path | None = None  # the checkpoint it resumes from
    clear: bool = False  # an old run's entries must be deleted first (--overwrite)
    done: Path | None = None  # already at its last step: this checkpoint


def train(run: TrainRun, progress: bool = True, steps_override: int | None = None) -> Path | None:
    """Train (or resume) a run; returns the final checkpoint folder. Run by every rank of a
    data-parallel run (torchrun or --ddp: affcli/distributed.py): the others return None."""
    out = Path(run.out) if run.out is not None else default_run_dir(run.dataset)
    tcfg = run.train if run.threads is None else replace(run.train, threads=run.threads)
    fresh = lambda: new_record(run.dataset, run.model, tcfg, run.kind, run.baseline, run.objects)  # noqa: E731
    with distributed.joined() as world, ExitStack() as held:
        size = 1 if world is None else world.size
        resumed: list[checkpoint.Checkpoint] = []  # rank 0's checkpoint, read once

        def start() -> _Start:
            """Rank 0: check every input, take the run folder's writer lock (held until training
            ends) and decide whether to start, resume or stop."""
            if size > 1 and run.kind == KNN:
                raise InputError("--model knn builds an index and trains nothing: run it in one process (no --ddp, no torchrun)")
            # a fresh run checks its dataset before make_run_dir may clear an old run (--overwrite)
            record = None if run.resume else fresh()
            held.enter_context(writer_lock(out, "the run (with --resume)"))
            ckpt, clear = check_run_dir(out, run.resume, run.overwrite)
            if ckpt is None:
                return _Start((record or fresh()).copy(world_size=size), clear=clear)
            record = ckpt.record
            if not record.same_dataset(run.dataset):
                raise InputError(f"--resume: {out} was trained on {record.dataset.path}, not {run.dataset}; "
                                 "give that dataset, or train a new run with another --out")
            if record.world_size != size:  # each rank continues its own random stream: as many are needed
                n = record.world_size
                how = f"with --ddp {n} (or torchrun --nproc-per-node {n})" if n > 1 else "without --ddp or torchrun"
                raise InputError(f"--resume: {out} was trained by {n} process(es), this command runs {size}; resume it {how}")
            if steps_override is not None:
                record = record.copy(train=replace(record.train, steps=steps_override).validate())
            if run.threads is not None:
                record = record.copy(train=replace(record.train, threads=run.threads))
            if record.train.steps <= ckpt.step:
                print(f"affcli: {out} is already at step {ckpt.step} of {record.train.steps}", file=sys.stderr)
                return _Start(None, done=ckpt.path)
            resumed.append(ckpt)
            return _Start(record, ckpt.path)

        plan = distributed.from_main(world, start)
        if plan.record is None:
            return plan.done if world is None or world.main else None
        ckpt = None
        if plan.ckpt is not None:
            ckpt = resumed[0] if resumed else checkpoint.load(plan.ckpt, with_optim=True)
        s = build_session(plan.record, ckpt, world=world)
        if ckpt is None:
            if s.main:
                make_run_dir(out, plan.clear)
            if s.optimizer is None:  # the nearest-neighbour index: built, evaluated once, saved
                return index_only(s, out)
        return fit(s, out, progress)
