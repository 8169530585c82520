"""The model kinds a run can train (`affcli train --model`): the blended CNMP and the baselines.
A run's record names its kind (and the baseline's options); every kind answers `predict(batch)` and,
when trainable, `loss(batch)`, so one training loop and one evaluation serve them all."""

from __future__ import annotations

from torch import nn

from affcli.errors import ConfigError, InputError
from affcli.model.baseline import BaselineConfig, ConcatBaseline, NearestNeighbour
from affcli.model.cnmp import BlendedCNMP
from affcli.model.config import Channels, ModelConfig

BLENDED = "blended-cnmp"  # ours: the paper's blended multi-channel CNMP
CONCAT = "baseline-concat"  # Zambelli-style concatenation baseline
KNN = "knn"  # nearest training rollout
KINDS = (BLENDED, CONCAT, KNN)
TRAINABLE = (BLENDED, CONCAT)


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ConfigError(f"unknown model kind {kind!r}; choose from {list(KINDS)}")
    return kind


def label(kind: str, baseline: BaselineConfig | None = None) -> str:
    """Short name of a run's model: blended-cnmp, concat-nll-time, knn ..."""
    if kind == CONCAT:
        return (baseline or BaselineConfig()).name
    return kind


def build_model(kind: str, channels: Channels, mcfg: ModelConfig, baseline: BaselineConfig | None = None,
                knn_size: int | None = None, sampler=None) -> nn.Module:
    """The model of a kind; a fresh nearest-neighbour index needs the training sampler (a loaded
    one gets its index from the checkpoint's buffers, sized by knn_size)."""
    if kind == BLENDED:
        return BlendedCNMP(channels, mcfg)
    if kind == CONCAT:
        return ConcatBaseline(channels, mcfg, baseline or BaselineConfig())
    if kind == KNN:
        if knn_size is not None:
            return NearestNeighbour(channels, int(knn_size))
        if sampler is None:
            raise InputError("a nearest-neighbour run needs its training data to build the index")
        return NearestNeighbour.from_sampler(sampler, channels)
    raise InputError(f"model kind {kind!r} is not known to this affcli (known: {list(KINDS)})")
