"""Reconstruction errors per input configuration (DESIGN §6): for every non-empty subset of the
channels, condition on it and report the RMS error of every generated channel."""

from __future__ import annotations

import itertools

import torch

from affcli import checkpoint
from affcli.train import Session, build_session, predict_batch, rms_errors


def input_configurations(names: list[str]) -> list[tuple[str, ...]]:
    """Every non-empty subset of the channels, the largest first (the paper's table order)."""
    return [c for r in range(len(names), 0, -1) for c in itertools.combinations(names, r)]


def session_for(path) -> Session:
    """The model of a checkpoint with its evaluation sets (training and held-out tuples)."""
    ck = checkpoint.load(path)
    s = build_session(ck.meta, init_weights=ck)
    s.model.eval()
    return s


@torch.no_grad()
def errors_by_configuration(s: Session, split: str, configs=None) -> dict[str, dict[str, float]]:
    """{"object+effect": {channel: RMS}, ...} on one evaluation set ("train", "test", ...);
    trajectories in physical units, the image in normalised depth."""
    out = {}
    for given in configs or input_configurations(s.model.names):
        batch = s.evaluator.batch(split, list(given)).to(s.device)
        out["+".join(given)] = rms_errors(predict_batch(s.model, batch), batch, s.evaluator.channels, s.evaluator.norm)
    return out
