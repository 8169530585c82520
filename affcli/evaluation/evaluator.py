"""Evaluation of a model on fixed tuple sets: the `Evaluator` (fixed, seeded observation draws, so
numbers are comparable across steps and runs), RMS errors in physical units, the ambiguity
thresholds a checkpoint stores, and the latents of training tuples. Used by training (held-out
errors in metrics.jsonl, thresholds at each checkpoint), by `affcli eval` / `report` and by the
analyses; it imports nothing from training (docs/architecture.md, "Layers")."""

from __future__ import annotations

import numpy as np
import torch

from affcli.data.normalize import Normalizer
from affcli.data.sampler import Sampler
from affcli.data.tuples import TupleSet
from affcli.model.ensemble import EnsembleModel
from affcli.model.batch import Batch
from affcli.model.config import Channels

EVAL_OBS = 5  # observations per given trajectory channel in held-out evaluation
AMBIGUITY_QUANTILE = 0.9  # of the per-tuple predicted std with every channel given (training tuples)
AMBIGUITY_FACTOR = 2.0  # a predicted std above factor x that quantile is flagged ambiguous


def eval_order(eval_sets) -> list[str]:
    """Evaluation set names in sorted order. Each set's observation draw is seeded by its position,
    and meta.json is written with sorted keys: a run started from memory (insertion order) and the
    same run resumed from disk, or evaluated by `affcli eval`, must see the same positions. Sorted is
    the order every checkpoint ever loaded with, so `affcli eval` tables of existing checkpoints stay
    as they were."""
    return sorted(eval_sets)


class Evaluator:
    """RMS reconstruction errors on fixed tuple sets, every channel given (physical units; the image
    in normalised depth), with a fixed observation draw so numbers are comparable across steps."""

    def __init__(self, sets: dict[str, TupleSet], channels: Channels, norm: Normalizer, seed: int):
        self.names = eval_order(sets)
        self.sampler = Sampler([(sets[n], 1.0) for n in self.names], channels, norm)
        self.channels, self.norm, self.seed = channels, norm, seed
        self._batches: dict[tuple, Batch] = {}

    def tuples(self, name: str) -> TupleSet:
        """The tuple set evaluated as `name` ("train", "test", ...)."""
        return self.sampler.sources[self.names.index(name)][0].ts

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

    @torch.no_grad()
    def selection_score(self, model: torch.nn.Module, device, name: str = "val") -> float:
        """The validation error a run's `best` checkpoint minimises: for every channel, the RMS (in
        normalised units, so that channels of different units weigh alike) of that channel generated
        from all the others, averaged over the channels. Generating the missing channel is what
        query, transfer and imitation ask of the model; with every channel given, the model could
        score well by copying its inputs."""
        errs = []
        for c, channel in enumerate(self.channels.names):
            batch = self.batch(name, [n for n in self.channels.names if n != channel], n_obs=self.n_obs(model)).to(device)
            mask = batch.present[:, c].bool()
            if not mask.any():
                continue
            mean = model.predict(batch, [channel])[channel][0]  # normalised, like the batch's targets
            true = batch.image if channel == "object" else batch.tgt_y[channel]
            errs.append(float(torch.sqrt(((mean[mask] - true[mask]) ** 2).mean())))
        return float(np.mean(errs))


def predict_batch(model: torch.nn.Module, batch: Batch) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    return model.predict(batch)


def predict_with_durations(model: torch.nn.Module, batch: Batch) -> tuple[dict, dict[str, torch.Tensor]]:
    """(predict_batch's output, the predicted normalised log-duration (B,) of every trajectory
    channel) from one encoding of the batch; no durations for a model without duration heads (a
    fixed-length model, a baseline) or a batch without them."""
    timed = model.timed if isinstance(model, EnsembleModel) else getattr(model, "durations", None) is not None
    if batch.duration is None or not timed:
        return predict_batch(model, batch), {}
    pred, durations = model.predict_with_durations(batch)  # an ensemble: each member encodes the batch once
    return pred, {c: mean for c, (mean, _) in durations.items()}


def duration_errors(durations: dict[str, torch.Tensor], batch: Batch, channels: Channels, norm: Normalizer,
                    rows: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Per trajectory channel of `durations` (predict_with_durations), over the samples that have it
    and a recorded duration (and are among `rows`): the RMS error of the predicted duration in
    seconds and the median relative error |predicted / true - 1|."""
    out = {}
    for c, mean in durations.items():
        true = batch.duration[c].cpu().numpy()
        mask = batch.present[:, channels.names.index(c)].bool().cpu().numpy() & np.isfinite(true)
        if rows is not None:
            mask = mask & rows
        if not mask.any():
            continue
        pred_s, true_s = norm.seconds(c, mean.cpu().numpy()[mask]), norm.seconds(c, true[mask])
        out[c] = {"rms_s": float(np.sqrt(np.mean((pred_s - true_s) ** 2))),
                  "median_rel": float(np.median(np.abs(pred_s / true_s - 1)))}
    return out


def rms_errors(pred: dict, batch: Batch, channels: Channels, norm: Normalizer, rows: np.ndarray | None = None) -> dict[str, float]:
    """Per predicted channel, the RMS of the predicted mean over the samples that have the channel
    (and are among `rows`, a (B,) bool mask, when given)."""
    out = {}
    for c, name in enumerate(channels.names):
        if name not in pred:
            continue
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


FEASIBILITY_QUANTILE = 0.95  # of the forward-model distance on training tuples: beyond it, "cannot"


@torch.no_grad()
def feasibility_thresholds(model: torch.nn.Module, evaluator: Evaluator, device) -> dict[str, float]:
    """Per agent: the FEASIBILITY_QUANTILE of the forward model's error on training tuples, the RMS
    (normalised) between the effect generated from the object + the agent's recorded action and the
    recorded effect. A query's effect that the agent's generated action is predicted to miss by more
    is one the agent cannot cause (`Predictor.feasibility`)."""
    names = model.names
    if "object" not in names or "effect" not in names:
        return {}
    out = {}
    e = names.index("effect")
    for c, agent in enumerate(names):
        if agent in ("object", "effect"):
            continue
        batch = evaluator.batch("train", ["object", agent], n_obs=evaluator.n_obs(model)).to(device)
        rows = (batch.present[:, c] * batch.present[:, e]).bool()
        if not rows.any():
            continue
        mean = model.predict(batch, ["effect"])["effect"][0]
        err = torch.sqrt(((mean - batch.tgt_y["effect"]) ** 2).mean(dim=(1, 2)))[rows]
        out[agent] = float(torch.quantile(err, FEASIBILITY_QUANTILE))
    return out


@torch.no_grad()
def tuple_latents(model: torch.nn.Module, evaluator: Evaluator, device) -> np.ndarray:
    batch = evaluator.batch("train").to(device)
    return model.encode(batch.image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights).cpu().numpy()
