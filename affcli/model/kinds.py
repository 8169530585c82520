"""The model kinds a run can train (`affcli train --model`): the blended CNMP and the baselines.
A run's meta names its kind (and the baseline's options); every kind answers `predict(batch)` and,
when trainable, `loss(batch)`, so one training loop and one evaluation serve them all."""

from __future__ import annotations

from torch import nn

from affcli.errors import ConfigError, InputError
from affcli.model.baseline import BaselineConfig, ConcatBaseline, NearestNeighbour
from affcli.model.cnmp import BlendedCNMP
from affcli.model.config import Channels, ModelConfig

KINDS = ("blended-cnmp", "baseline-concat", "knn")
TRAINABLE = ("blended-cnmp", "baseline-concat")


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ConfigError(f"unknown model kind {kind!r}; choose from {list(KINDS)}")
    return kind


def label(meta: dict) -> str:
    """Short name of a run's model: blended-cnmp, concat-nll-time, knn ..."""
    kind = meta.get("model_kind", "blended-cnmp")
    if kind == "baseline-concat":
        return BaselineConfig(**meta["baseline"]).name
    return kind


def build_model(meta: dict, channels: Channels, mcfg: ModelConfig, sampler=None) -> nn.Module:
    """The model a meta describes; a fresh nearest-neighbour index needs the training sampler
    (a loaded one gets its index from the checkpoint's buffers, sized by meta["knn_size"])."""
    kind = meta.get("model_kind", "blended-cnmp")
    if kind == "blended-cnmp":
        return BlendedCNMP(channels, mcfg)
    if kind == "baseline-concat":
        return ConcatBaseline(channels, mcfg, BaselineConfig(**meta.get("baseline", {})))
    if kind == "knn":
        if "knn_size" in meta:
            return NearestNeighbour(channels, int(meta["knn_size"]))
        if sampler is None:
            raise InputError("a nearest-neighbour run needs its training data to build the index")
        return NearestNeighbour.from_sampler(sampler, channels)
    raise InputError(f"model kind {kind!r} is not known to this affcli (known: {list(KINDS)})")
