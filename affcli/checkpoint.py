"""Self-describing checkpoints, written atomically, read without pickle.

A run folder (`checkpoints/NAME/`) holds `metrics.jsonl`, `latents/` and checkpoint folders
`ckpt-00004000/`, each with:
  meta.json           the run record (affcli/run_record.py: model kind and config, train config,
                      channels, normalisation, data sources, step, ambiguity thresholds, RNG state)
  model.safetensors   weights (with `[train] ema`, their moving average: the model to use)
  optim.safetensors   Adam state tensors (their structure is in meta.json)
  training.safetensors  with `[train] ema`: the weights training continues from
A checkpoint folder is written under a temporary name and renamed into place, then the run's
`latest` file is replaced (os.replace is atomic): a kill at any moment leaves the previous checkpoint
intact and `latest` pointing to a complete one. A run with validation rows also has `best/` (same
layout, no optimizer state): its lowest validation error so far, which a run folder resolves to
(query, eval, imitate, transfer), while resuming continues from the newest. safetensors holds only tensors, so loading a corrupt
or malicious checkpoint can fail, but never execute code.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import torch

from affcli.errors import InputError
from affcli.run_record import RunRecord, read_meta, write_meta

KEEP = 2  # checkpoint folders kept per run (the newest ones)
LATEST = "latest"
CANDIDATE_PREFIX = "cand-"  # cand-STEP: a candidate for `best` (save(candidate=True))
BEST = "best"  # the checkpoint with the lowest validation error (train.fit); what a run folder means
ENSEMBLE_FILE = "ensemble.json"  # what makes a folder an ensemble of runs (affcli/ensemble.py)


@dataclass
class Checkpoint:
    path: Path  # the checkpoint folder
    record: RunRecord
    weights: dict[str, torch.Tensor]
    optim: dict | None  # torch optimizer state_dict, or None when not stored
    # with [train] ema: the weights being trained (`weights` is their average); None otherwise or
    # when not read (with_optim=False)
    training: dict[str, torch.Tensor] | None = None

    @property
    def run_dir(self) -> Path:
        return self.path.parent

    @property
    def step(self) -> int:
        return self.record.step


def save(run_dir: Path, record: RunRecord, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None,
         best: bool = False, candidate: bool = False, training: dict[str, torch.Tensor] | None = None) -> Path:
    """Write checkpoint folder ckpt-STEP atomically into run_dir; returns its path. best: write the
    run's `best` folder instead (weights only: it is for use, a run resumes from its newest ckpt).
    candidate: a folder cand-STEP (weights only), one of those the run's best is chosen from after
    training (TrainConfig.select = "executed", affcli/selection.py); `latest` does not move.
    training: the weights being trained when `model` holds their average ([train] ema), for resuming."""
    from safetensors.torch import save_file

    run_dir.mkdir(parents=True, exist_ok=True)
    name = BEST if best else f"{CANDIDATE_PREFIX}{record.step:08d}" if candidate else f"ckpt-{record.step:08d}"
    tmp = run_dir / f".{name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        save_file(_stored(model.state_dict()), str(tmp / "model.safetensors"))
        if training is not None:
            save_file(_stored(training), str(tmp / "training.safetensors"))
        structure = None
        if optimizer is not None:
            tensors, structure = _flatten_optim(optimizer.state_dict())
            save_file(tensors, str(tmp / "optim.safetensors"))
        write_meta(tmp, record, structure)
        _fsync_dir(tmp)
    except BaseException:  # disk full, Ctrl-C: no half-written folder is left behind; the last checkpoint stands
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    final = run_dir / name
    if best:
        return _put_best(run_dir, tmp)
    if final.exists():  # a resumed run reached the same step again: replace it as a whole
        shutil.rmtree(final)
    os.rename(tmp, final)
    if candidate:
        return final
    _write_text(run_dir / LATEST, name + "\n")
    for old in sorted(run_dir.glob("ckpt-*"))[:-KEEP]:
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def _stored(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict as safetensors stores it: detached, on the CPU, contiguous."""
    return {k: v.detach().cpu().contiguous() for k, v in state.items()}


def _put_best(run_dir: Path, tmp: Path) -> Path:
    """Move a complete folder `tmp` into place as the run's `best`. The old best is set aside first,
    so that a kill at any point leaves one complete `best` (or the old one beside it)."""
    final = run_dir / BEST
    if final.exists():
        aside = run_dir / f".{BEST}.old-{os.getpid()}"
        shutil.rmtree(aside, ignore_errors=True)
        os.rename(final, aside)
        os.rename(tmp, final)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.rename(tmp, final)
    return final


def promote(run_dir: Path, source: Path) -> Path:
    """Make a copy of checkpoint folder `source` (a candidate) the run's `best`, atomically."""
    tmp = run_dir / f".{BEST}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        shutil.copytree(source, tmp)
        _fsync_dir(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return _put_best(run_dir, tmp)


def resolve(path: Path, newest: bool = False) -> Path:
    """The checkpoint folder a user means: a checkpoint folder itself, or of a run folder its `best`
    (lowest validation error) when it has one, else its latest. newest: the latest in any case
    (resuming, and checking how far a run got)."""
    path = Path(path)
    if (path / "meta.json").is_file():
        return path
    if not path.exists():
        raise InputError(f"checkpoint {path} does not exist")
    if not path.is_dir():
        raise InputError(f"checkpoint {path} is not a folder (give a run folder such as checkpoints/NAME)")
    if not newest and (path / BEST / "meta.json").is_file():
        return path / BEST
    latest = path / LATEST
    if latest.is_file():
        cand = path / latest.read_text().strip()
        if (cand / "meta.json").is_file():
            return cand
    complete = sorted(p for p in path.glob("ckpt-*") if (p / "meta.json").is_file())
    if not complete and (path / ENSEMBLE_FILE).is_file():
        raise InputError(f"{path} is an ensemble of runs (affcli ensemble): query, eval, imitate and execute take it, "
                         "this command takes one run (give one of its members)")
    if not complete:
        raise InputError(f"{path} holds no checkpoint (no ckpt-*/meta.json)")
    return complete[-1]


def newest_run(root: Path = Path("checkpoints"), scenario: str | None = None) -> Path:
    """The run folder under root whose latest checkpoint was written last (of that scenario, if given)."""
    found = []
    for run in Path(root).glob("*/"):
        try:
            folder = resolve(run)
            if scenario is None or load_record(folder).scenario == scenario:
                found.append(((folder / "meta.json").stat().st_mtime, run))
        except (InputError, OSError):
            continue
    if not found:
        what = f"{scenario} checkpoint" if scenario else "checkpoint"
        raise InputError(f"no {what} under {root}/: train one with `affcli train DATASET` or pass --checkpoint")
    return max(found)[1]


def load(path: Path, with_optim: bool = False, newest: bool = False) -> Checkpoint:
    """Read a checkpoint (folder or run folder, see resolve); InputError if anything in it is corrupt."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    folder = resolve(path, newest)
    record, structure = read_meta(folder)
    try:
        weights = load_file(str(folder / "model.safetensors"))
        optim = training = None
        if with_optim and structure is not None:
            optim = _unflatten_optim(load_file(str(folder / "optim.safetensors")), structure)
            if record.train.ema:
                training = load_file(str(folder / "training.safetensors"))
    except (OSError, SafetensorError, KeyError, ValueError) as err:
        raise InputError(f"checkpoint {folder}: weights are unreadable or corrupt ({err})") from None
    return Checkpoint(folder, record, weights, optim, training)


def load_record(path: Path) -> RunRecord:
    """The run record of a checkpoint (folder or run folder) without reading its weights."""
    return read_meta(resolve(path))[0]


def load_weights(model: torch.nn.Module, ckpt: Checkpoint, new: tuple[str, ...] = ()) -> None:
    """The checkpoint's weights into `model`, every one of them; `new`: prefixes of the model's
    parameters that the checkpoint may lack (a channel added to it: transfer --new-agent), which keep
    their fresh initialisation."""
    try:
        missing, unexpected = model.load_state_dict(ckpt.weights, strict=not new)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise InputError(f"checkpoint {ckpt.path}: weights do not match its model config ({first})") from None
    stray = [k for k in missing if not k.startswith(new)] + list(unexpected)
    if stray:
        raise InputError(f"checkpoint {ckpt.path}: weights do not match its model config ({stray[0]} missing or unexpected)")


def _flatten_optim(state: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """Optimizer state_dict -> (flat tensors, JSON structure)."""
    tensors, per_param = {}, {}
    for pid, entries in state["state"].items():
        per_param[str(pid)] = {}
        for k, v in entries.items():
            if torch.is_tensor(v):
                tensors[f"{pid}.{k}"] = v.detach().cpu().contiguous()
                per_param[str(pid)][k] = "tensor"
            else:
                per_param[str(pid)][k] = v
    return tensors, {"state": per_param, "param_groups": state["param_groups"]}


def _unflatten_optim(tensors: dict[str, torch.Tensor], structure: dict) -> dict:
    state = {}
    for pid, entries in structure["state"].items():
        state[int(pid)] = {k: tensors[f"{pid}.{k}"] if v == "tensor" else v for k, v in entries.items()}
    return {"state": state, "param_groups": structure["param_groups"]}


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync_dir(folder: Path) -> None:
    for p in folder.iterdir():
        with open(p, "rb") as f:
            os.fsync(f.fileno())
