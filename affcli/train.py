"""`affcli train`: fit the blended CNMP on a dataset's training split, with periodic held-out
evaluation, metrics (metrics.jsonl), latent dumps (latents/) and atomic checkpoints.

One training loop (`fit`) serves a new run, a resumed run and `affcli transfer`: a run is fully
described by its meta (configs, channels, normalisation, data sources with their mixing weights),
so resuming rebuilds the same sampler and continues the same random stream bit for bit.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from affcli import checkpoint
from affcli.data.normalize import Normalizer
from affcli.data.sampler import Batch, Sampler
from affcli.data.tuples import Rollouts, TupleSet, build_tuples, load_rollouts, select_objects
from affcli.errors import ConfigError, InputError
from affcli.io import output_dir
from affcli.lock import writer_lock
from affcli.model.baseline import BaselineConfig
from affcli.model.config import Channels, ModelConfig, TrainConfig, from_dict, to_json
from affcli.model.kinds import TRAINABLE, build_model, check_kind

EVAL_OBS = 5  # observations per given trajectory channel in held-out evaluation
AMBIGUITY_QUANTILE = 0.9  # of the per-tuple predicted std with every channel given (training tuples)
AMBIGUITY_FACTOR = 2.0  # a predicted std above factor x that quantile is flagged ambiguous


@dataclass
class TrainRun:
    dataset: Path
    out: Path | None = None  # run folder; default checkpoints/<dataset name>
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    resume: bool = False
    overwrite: bool = False
    kind: str = "blended-cnmp"  # or a baseline: baseline-concat, knn (affcli/model/kinds.py)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)  # options of baseline-concat
    objects: list[str] | None = None  # train on these objects only (names or families); None = all


def default_run_dir(dataset: Path) -> Path:
    return Path("checkpoints") / Path(dataset).name.removesuffix(".zarr")


# -- data ---------------------------------------------------------------------------------------------
def dataset_hash(ro: Rollouts) -> str:
    from affcli.data.store import config_hash

    return config_hash(ro.manifest)


def source_tuples(src: dict, cache: dict) -> TupleSet:
    """The tuple set of one data source {path, rows: train|test|all, hash[, objects]}, checked
    against its hash. `objects` (indices) restricts the training rows to those objects."""
    path = src["path"]
    if path not in cache:
        cache[path] = load_rollouts(path)
    ro = cache[path]
    if src.get("hash") and dataset_hash(ro) != src["hash"]:
        raise InputError(f"dataset {path} changed since this run started (manifest hash differs); "
                         "train a new run instead of resuming")
    mask = {"train": ro.train_mask(), "test": ~ro.train_mask(), "all": np.ones(ro.n, bool)}[src["rows"]]
    if src["rows"] == "train" and src.get("objects") is not None:
        mask = mask & np.isin(ro.object, src["objects"])
    rows = np.flatnonzero(mask)
    if rows.size == 0:
        raise InputError(f"dataset {path} has no {src['rows']} rollouts")
    return build_tuples(ro, rows)


@dataclass
class Session:
    """Everything the loop needs; built from a run's meta (plus a checkpoint when resuming)."""

    meta: dict
    model: torch.nn.Module  # a model kind of affcli/model/kinds.py
    optimizer: torch.optim.Optimizer | None  # None for the nearest-neighbour index
    sampler: Sampler
    evaluator: Evaluator
    rng: np.random.Generator
    device: torch.device
    step: int = 0


def eval_order(eval_sets: dict) -> list[str]:
    """Evaluation set names in sorted order. Each set's observation draw is seeded by its position,
    and meta.json is written with sorted keys: a run started from memory (insertion order) and the
    same run resumed from disk, or evaluated by `affcli eval`, must see the same positions. Sorted is
    the order every checkpoint ever loaded with, so `affcli eval` tables of existing checkpoints stay
    as they were."""
    return sorted(eval_sets)


def build_session(meta: dict, ckpt: checkpoint.Checkpoint | None = None, init_weights: checkpoint.Checkpoint | None = None) -> Session:
    where = f"checkpoint {ckpt.path}" if ckpt is not None else "run"
    try:
        mcfg = from_dict(ModelConfig, meta["model"], f"{where}: model config").validate()
        tcfg = from_dict(TrainConfig, meta["train"], f"{where}: train config").validate()
        channels = Channels.from_json(meta["channels"])
        norm = Normalizer.from_json(meta["norm"])
        [(s["path"], s["rows"], float(s["weight"])) for s in meta["sources"]]
        [(s["path"], s["rows"]) for s in meta["eval_sets"].values()]
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise InputError(f"{where}: meta.json is malformed ({type(err).__name__}: {err})") from None
    if tcfg.threads:
        torch.set_num_threads(tcfg.threads)
    device = torch.device("cuda" if tcfg.device in ("auto", "cuda") and torch.cuda.is_available() else "cpu")
    if tcfg.device == "cuda" and device.type != "cuda":
        raise ConfigError("train.device is cuda but no CUDA device is available")
    cache: dict = {}
    sources = [(source_tuples(s, cache), float(s["weight"])) for s in meta["sources"]]
    sampler = Sampler(sources, channels, norm)
    evaluator = Evaluator({name: source_tuples(meta["eval_sets"][name], cache) for name in eval_order(meta["eval_sets"])},
                          channels, norm, tcfg.seed)
    torch.manual_seed(tcfg.seed)
    model = build_model(meta, channels, mcfg, sampler)
    if meta["model_kind"] == "knn":
        meta = {**meta, "knn_size": int(model.image.shape[0])}
    for src in (init_weights, ckpt):
        if src is not None:
            checkpoint.load_weights(model, src)
    model.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=tcfg.lr) if meta["model_kind"] in TRAINABLE else None
    rng = np.random.default_rng(tcfg.seed)
    step = 0
    if ckpt is not None:
        if ckpt.optim is None:
            raise InputError(f"checkpoint {ckpt.path} has no optimizer state: cannot resume from it")
        optimizer.load_state_dict(ckpt.optim)
        rng.bit_generator.state = ckpt.meta["rng"]
        step = ckpt.step
    return Session(meta, model, optimizer, sampler, evaluator, rng, device, step)


def new_meta(dataset: Path, mcfg: ModelConfig, tcfg: TrainConfig, kind: str = "blended-cnmp",
             baseline: BaselineConfig | None = None, objects: list[str] | None = None) -> dict:
    """Meta of a new training run on a dataset's training split (normalisation fitted on it)."""
    check_kind(kind)
    ro = load_rollouts(dataset)
    channels = Channels.from_manifest(ro.manifest)
    mcfg.validate(channels)
    tcfg.validate()
    train_mask = ro.train_mask()
    chosen = None
    if objects:
        chosen = select_objects(ro.manifest["objects"], objects)
        train_mask &= np.isin(ro.object, chosen)
    train_rows = np.flatnonzero(train_mask)
    if train_rows.size == 0:
        raise InputError(f"dataset {dataset} has no training rollouts (every object is in the test split"
                         + (" or not among --objects)" if objects else ")"))
    src = {"path": str(Path(dataset).resolve()), "hash": dataset_hash(ro), "objects": chosen}
    eval_sets = {"train": {**src, "rows": "train"}}
    if (~ro.train_mask()).any():
        eval_sets["test"] = {**src, "rows": "test"}
    train = to_json(tcfg)
    extra = {}
    if kind != "blended-cnmp":
        train["latents_every"] = 0  # no blended latent to dump
    if kind == "baseline-concat":
        extra["baseline"] = to_json((baseline or BaselineConfig()).validate())
    return {
        "model_kind": kind, **extra, "model": to_json(mcfg), "train": train, "channels": channels.to_json(),
        "norm": Normalizer.fit(ro, train_rows).to_json(), "scenario": ro.manifest["scenario"],
        "dataset": src, "sources": [{**src, "rows": "train", "weight": 1.0}], "eval_sets": eval_sets,
        "objects": [o["name"] for o in ro.manifest["objects"]], "outcomes": ro.manifest["outcomes"],
        "parent": None, "step": 0,
    }


# -- evaluation ----------------------------------------------------------------------------------------
class Evaluator:
    """RMS reconstruction errors on fixed tuple sets, every channel given (physical units; the image
    in normalised depth), with a fixed observation draw so numbers are comparable across steps."""

    def __init__(self, sets: dict[str, TupleSet], channels: Channels, norm: Normalizer, seed: int):
        self.names = list(sets)
        self.sampler = Sampler([(ts, 1.0) for ts in sets.values()], channels, norm)
        self.channels, self.norm, self.seed = channels, norm, seed
        self._batches: dict[tuple, Batch] = {}

    def batch(self, name: str, given: list[str] | None = None, n_obs: int = EVAL_OBS, draw: int = 0) -> Batch:
        """The fixed evaluation batch of one set, input configuration and observation count
        (built once: its observation draw is seeded, so every call would give the same batch).
        Draws differ in the rollouts picked per tuple and in the observation times."""
        given = tuple(given or self.channels.names)
        key = (name, given, n_obs, draw)
        if key not in self._batches:
            rng = np.random.default_rng([self.seed, 7, self.names.index(name)] + ([draw] if draw else []))
            self._batches[key] = self.sampler.fixed(self.names.index(name), list(given), rng, n_obs)
        return self._batches[key]

    def n_obs(self, model: torch.nn.Module) -> int:
        """Observations per given channel for a model kind: the baselines read whole trajectories."""
        return self.channels.T if model.full_trajectories else EVAL_OBS

    @torch.no_grad()
    def errors(self, model: torch.nn.Module, device) -> dict[str, dict[str, float]]:
        out = {}
        for name in self.names:
            batch = self.batch(name, n_obs=self.n_obs(model)).to(device)
            pred = predict_batch(model, batch)
            out[name] = rms_errors(pred, batch, self.channels, self.norm)
        return out


def predict_batch(model: torch.nn.Module, batch: Batch) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    return model.predict(batch)


def rms_errors(pred: dict, batch: Batch, channels: Channels, norm: Normalizer, rows: np.ndarray | None = None) -> dict[str, float]:
    """Per channel RMS of the predicted mean over the samples that have the channel (and are
    among `rows`, a (B,) bool mask, when given)."""
    out = {}
    for c, name in enumerate(channels.names):
        mask = batch.present[:, c].bool().cpu().numpy()
        if rows is not None:
            mask = mask & rows
        if not mask.any():
            continue
        mean = pred[name][0].cpu().numpy()[mask]
        true = (batch.image if name == "object" else batch.tgt_y[name]).cpu().numpy()[mask]
        if name != "object":  # trajectories in physical units, the image in normalised depth
            mean, true = norm.denorm(name, mean), norm.denorm(name, true)
        out[name] = float(np.sqrt(np.mean((mean - true) ** 2)))
    return out


@torch.no_grad()
def ambiguity_thresholds(model: torch.nn.Module, evaluator: Evaluator, device) -> dict[str, float]:
    """Per channel: AMBIGUITY_FACTOR x the AMBIGUITY_QUANTILE of the per-tuple mean predicted std
    (normalised units) on training tuples with every channel given: a query whose std is far above
    what a fully conditioned training tuple gets has more than one plausible answer."""
    if not model.has_std:
        return {}
    batch = evaluator.batch("train", n_obs=evaluator.n_obs(model)).to(device)
    pred = predict_batch(model, batch)
    out = {}
    for c, name in enumerate(model.names):
        mask = batch.present[:, c].bool()
        if mask.any():
            std = pred[name][1][mask].flatten(1).mean(dim=1)
            out[name] = float(AMBIGUITY_FACTOR * torch.quantile(std, AMBIGUITY_QUANTILE))
    return out


@torch.no_grad()
def tuple_latents(model: torch.nn.Module, evaluator: Evaluator, device) -> np.ndarray:
    batch = evaluator.batch("train").to(device)
    return model.encode(batch.image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights).cpu().numpy()


# -- the loop ------------------------------------------------------------------------------------------
def fit(s: Session, run_dir: Path, progress: bool = True) -> Path:
    """Train from s.step to train.steps; returns the final checkpoint folder."""
    tcfg = from_dict(TrainConfig, s.meta["train"], "train config")
    _trim_logs(run_dir, s.step)
    metrics = open(run_dir / "metrics.jsonl", "a")
    last = None
    t0 = time.perf_counter()
    saved_at = time.monotonic()
    with _progress(progress, s.step, tcfg.steps) as bar, _DeferredInterrupt() as interrupt:
        task = bar.add_task("train", total=tcfg.steps, completed=s.step, loss="-", info="")
        s.model.train()
        if s.step == 0 and tcfg.latents_every and s.model.has_latent:
            _save_latents(s, run_dir)  # the initial latents: where the PCA figure's trajectories start
        while s.step < tcfg.steps:
            batch = s.sampler.draw(s.rng, tcfg.batch_size, tcfg.max_obs, tcfg.n_targets, tcfg.keep_prob,
                                   full=s.model.full_trajectories).to(s.device)
            loss, per = s.model.loss(batch)
            s.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            s.optimizer.step()
            s.step += 1
            done = s.step == tcfg.steps
            if s.step % tcfg.eval_every == 0 or done:
                s.model.eval()
                rms = s.evaluator.errors(s.model, s.device)
                s.model.train()
                rec = {"step": s.step, "loss": loss.item(), "nll": {k: float(v) for k, v in per.items()},
                       "rms": rms, "elapsed_s": round(time.perf_counter() - t0, 2)}
                metrics.write(json.dumps(rec) + "\n")
                metrics.flush()
                bar.update(task, info=_summary(rms))
            if tcfg.latents_every and s.model.has_latent and (s.step % tcfg.latents_every == 0 or done):
                _save_latents(s, run_dir)
            # a checkpoint every checkpoint_every steps, at the end, after checkpoint_seconds of wall
            # clock since the last one, and on Ctrl-C (after the step in flight, so that it is whole)
            if (s.step % tcfg.checkpoint_every == 0 or done or interrupt.hit
                    or time.monotonic() - saved_at >= tcfg.checkpoint_seconds):
                last = save_session(s, run_dir)
                saved_at = time.monotonic()
            bar.update(task, completed=s.step, loss=f"{loss.item():.3f}")
            if interrupt.hit:
                metrics.close()
                print(f"affcli: saved {last} (step {s.step})", file=sys.stderr)
                raise KeyboardInterrupt
    metrics.close()
    return last if last is not None else checkpoint.resolve(run_dir)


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


def save_session(s: Session, run_dir: Path) -> Path:
    s.model.eval()
    meta = {**s.meta, "step": s.step, "rng": s.rng.bit_generator.state,
            "ambiguity": ambiguity_thresholds(s.model, s.evaluator, s.device)}
    s.model.train()
    return checkpoint.save(run_dir, meta, s.model, s.optimizer)


def _save_latents(s: Session, run_dir: Path) -> None:
    """latents/step-N.npz: L^F of every training tuple (all channels given) and the tuple keys."""
    s.model.eval()
    latent = tuple_latents(s.model, s.evaluator, s.device)
    s.model.train()
    ts = s.evaluator.sampler.sources[s.evaluator.names.index("train")][0].ts  # the tuples tuple_latents encodes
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
# What a run folder holds (written by fit/save_session/checkpoint.save): only these may be deleted
# by --overwrite; a folder with anything else in it is not ours to empty.
RUN_ENTRIES = ("metrics.jsonl", "latents", checkpoint.LATEST, "ckpt-*", ".ckpt-*.tmp-*", ".metrics.jsonl.tmp",
               f".{checkpoint.LATEST}.tmp-*")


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
        return checkpoint.load(out, with_optim=True), False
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


def train(run: TrainRun, progress: bool = True, steps_override: int | None = None) -> Path:
    """Train (or resume) a run; returns the final checkpoint folder."""
    out = Path(run.out) if run.out is not None else default_run_dir(run.dataset)
    # a fresh run checks its dataset before make_run_dir may clear an old run (--overwrite)
    fresh = lambda: new_meta(run.dataset, run.model, run.train, run.kind, run.baseline, run.objects)  # noqa: E731
    meta = None if run.resume else fresh()
    with writer_lock(out, "the run (with --resume)"):
        ckpt, clear = check_run_dir(out, run.resume, run.overwrite)
        if ckpt is None:
            s = build_session(meta or fresh())
            make_run_dir(out, clear)
            if s.optimizer is None:  # the nearest-neighbour index: built, evaluated once, saved
                return index_only(s, out)
            return fit(s, out, progress)
        meta = dict(ckpt.meta)
        if Path(run.dataset).resolve() != Path(meta["dataset"]["path"]).resolve():
            raise InputError(f"--resume: {out} was trained on {meta['dataset']['path']}, not {run.dataset}; "
                             "give that dataset, or train a new run with another --out")
        if steps_override is not None:
            meta["train"] = {**meta["train"], "steps": steps_override}
        if meta["train"]["steps"] <= ckpt.step:
            print(f"affcli: {out} is already at step {ckpt.step} of {meta['train']['steps']}", file=sys.stderr)
            return ckpt.path
        return fit(build_session(meta, ckpt), out, progress)
