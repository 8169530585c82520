"""A checkpoint loaded for evaluation or analysis: its model and its evaluation sets, with no
optimizer and no training sources (so a checkpoint can be evaluated although the training data
moved on; a changed store is reported, not refused)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from affcli import checkpoint
from affcli.data.sources import source_tuples
from affcli.errors import ConfigError
from affcli.evaluation.evaluator import Evaluator
from affcli.model.config import TrainConfig
from affcli.ensemble import is_ensemble, load_ensemble, loaded_model
from affcli.run_record import RunRecord


@dataclass
class EvalSession:
    path: Path  # the checkpoint folder
    record: RunRecord
    model: torch.nn.Module  # in eval mode
    evaluator: Evaluator  # the run's own evaluation sets ("train", "test", "demo")
    device: torch.device


def pick_device(tcfg: TrainConfig) -> torch.device:
    """The torch device (and CPU thread count) a run's config asks for."""
    if tcfg.threads:
        torch.set_num_threads(tcfg.threads)
    device = torch.device("cuda" if tcfg.device in ("auto", "cuda") and torch.cuda.is_available() else "cpu")
    if tcfg.device == "cuda" and device.type != "cuda":
        raise ConfigError("train.device is cuda but no CUDA device is available")
    return device


def run_evaluator(record: RunRecord, cache: dict, strict: bool = True) -> Evaluator:
    """The evaluator of a run's own evaluation sets, seeded like the run (training logs and
    `affcli eval` see the same draws). strict: refuse a store whose manifest changed (training);
    otherwise only report it (evaluation). `cache` (path -> Rollouts) shares loaded stores."""
    return Evaluator({name: source_tuples(src, cache, strict) for name, src in record.eval_sets.items()},
                     record.channels, record.norm, record.train.seed)


def load_for_eval(path: Path) -> EvalSession:
    """A checkpoint, run or ensemble folder (affcli/ensemble.py: evaluated on its first member's sets
    and draws, so that it compares with that member)."""
    if is_ensemble(path):
        ens = load_ensemble(Path(path))
        device = pick_device(ens.record.train)
        return EvalSession(ens.path, ens.record, ens.model().to(device), run_evaluator(ens.record, {}, strict=False), device)
    ck = checkpoint.load(path)
    rec = ck.record
    device = pick_device(rec.train)
    evaluator = run_evaluator(rec, {}, strict=False)
    torch.manual_seed(rec.train.seed)  # as training does before building the model
    model = loaded_model(ck)
    model.to(device)
    return EvalSession(ck.path, rec, model, evaluator, device)
