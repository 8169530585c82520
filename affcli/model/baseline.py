"""The two baselines of docs/evaluation.md, trained and evaluated through the same pipeline as the blended CNMP
(`affcli train --model ...`, `affcli eval`): both take a `Batch` and answer `predict(batch)` with a
mean and a std for every channel on the batch's target times, like `BlendedCNMP.predict`.

ConcatBaseline: a multimodal model in the style of Zambelli et al. 2020. Each modality has its own
encoder; the encodings are concatenated (not blended) and pass through shared layers; per-modality
decoders reconstruct the current step and predict the next one. A modality that is not given is
filled with a sentinel value, and training drops modalities at random (the sampler's channel
dropping, the same as ours). The model steps along the time grid: the value of a missing channel at
step i+1 is its next-step prediction from step i (step 0 is the reconstruction). Given trajectory
channels are read on the whole grid, so at evaluation it sees full given trajectories where our
model sees a few observation points: the comparison is in the baseline's favour. `time=True`
appends the time features of step i to the shared input (the paper's "w/ t" variants); without them
the model cannot tell one step from another when only the object image is given. `loss` is "nll"
(our Gaussian NLL, the same beta) or "mse" (a mean only; the std it reports is zero).

NearestNeighbour: "what a user would try first": the training rollout closest to the given channels
in normalised space (mean squared difference per given channel, summed over channels), returned
whole: its image, its effect and, per agent, its own joints or, for the other agents of its tuple,
their mean trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from affcli.model.batch import Batch
from affcli.errors import ConfigError
from affcli.model.cnmp import ImageDecoder, ImageEncoder, TimeFeatures, gaussian_nll, mlp
from affcli.model.config import Channels, ModelConfig

SENTINEL = -4.0  # fills a missing modality (normalised units: outside almost all of the data)
FEATURE = 64  # size of each modality's encoding before concatenation


@dataclass
class BaselineConfig:
    loss: str = "nll"  # nll | mse
    time: bool = True  # append the time features of the step to the shared input

    def validate(self) -> BaselineConfig:
        if self.loss not in ("nll", "mse"):
            raise ConfigError(f"baseline loss must be nll or mse, got {self.loss!r}")
        self.time = bool(self.time)
        return self

    @property
    def name(self) -> str:
        return f"concat-{self.loss}-{'time' if self.time else 'notime'}"


def grid_values(batch: Batch, name: str, T: int) -> np.ndarray:
    """A given channel's observations on the whole time grid (B, T, d): exact where observed,
    linearly interpolated between observations elsewhere (a model stepping along the grid needs a
    value at every step; with full observations nothing is interpolated)."""
    t = batch.obs_t[name][..., 0].cpu().numpy()  # (B, n)
    y = batch.obs_y[name].cpu().numpy()  # (B, n, d)
    m = batch.obs_mask[name].cpu().numpy() > 0
    grid = np.linspace(0.0, 1.0, T)
    out = np.zeros((len(t), T, y.shape[-1]), np.float32)
    for b in range(len(t)):
        if not m[b].any():
            continue
        order = np.argsort(t[b][m[b]])
        tb, yb = t[b][m[b]][order], y[b][m[b]][order]
        for d in range(y.shape[-1]):
            out[b, :, d] = np.interp(grid, tb, yb[:, d])
    return out


def take_steps(grid: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Values on the grid (B, T, d) at step indices idx (B, K) -> (B, K, d)."""
    return torch.gather(grid, 1, idx.unsqueeze(-1).expand(-1, -1, grid.shape[-1]))


def at_targets(grid_pred: torch.Tensor, tgt_t: torch.Tensor) -> torch.Tensor:
    """Pick grid predictions (B, T, d) at target times tgt_t (B, K, 1) -> (B, K, d)."""
    T = grid_pred.shape[1]
    return take_steps(grid_pred, (tgt_t[..., 0] * (T - 1)).round().long().clamp(0, T - 1))


class ConcatBaseline(nn.Module):
    full_trajectories = True  # trains and evaluates on whole given trajectories
    has_latent = False

    def __init__(self, channels: Channels, cfg: ModelConfig, bcfg: BaselineConfig):
        super().__init__()
        self.channels, self.cfg, self.bcfg = channels, cfg.validate(channels), bcfg.validate()
        self.names = channels.names
        self.has_std = bcfg.loss == "nll"
        self.image_encoder = ImageEncoder(channels.image_size, cfg)
        self.image_feature = nn.Linear(cfg.latent, FEATURE)
        self.encoders = nn.ModuleDict({c: mlp(d, cfg.hidden, FEATURE, 2) for c, d in channels.traj.items()})
        self.time = TimeFeatures(cfg.time_frequencies) if bcfg.time else None
        d_shared = FEATURE * len(self.names) + (self.time.dim if self.time else 0)
        self.shared = nn.Sequential(mlp(d_shared, cfg.hidden, cfg.hidden, cfg.layers), nn.ReLU())
        # per trajectory channel: (mean, raw std) of the current step and of the next step
        self.decoders = nn.ModuleDict({c: mlp(cfg.hidden, cfg.hidden, 4 * d, 2) for c, d in channels.traj.items()})
        self.to_image = nn.Linear(cfg.hidden, cfg.latent)
        self.image_decoder = ImageDecoder(channels.image_size, cfg)

    def _forward(self, image: torch.Tensor, values: dict[str, torch.Tensor], t: torch.Tensor, given: torch.Tensor):
        """One step per (sample, k): image (B, 1, H, W); values: channel -> (B, K, d) normalised
        values at the steps; t (B, K, 1) their times; given (B, C) bool. Returns the image
        (mean, std) (B, 1, H, W), decoded from the mean shared code over the steps, and per
        trajectory channel the current-step and next-step (mean, std), each (B, K, d)."""
        K = t.shape[1]
        img = torch.where(given[:, 0, None, None, None], image, torch.full_like(image, SENTINEL))
        feats = [self.image_feature(self.image_encoder(img)).unsqueeze(1).expand(-1, K, -1)]  # (B, K, F)
        for c, name in enumerate(self.names[1:], start=1):
            y = torch.where(given[:, c, None, None], values[name], torch.full_like(values[name], SENTINEL))
            feats.append(self.encoders[name](y))
        if self.time is not None:
            feats.append(self.time(t))
        h = self.shared(torch.cat(feats, dim=-1))  # (B, K, hidden)
        floor = self.cfg.std_floor
        traj = {}
        for name in self.names[1:]:
            m_now, s_now, m_next, s_next = self.decoders[name](h).chunk(4, dim=-1)
            traj[name] = ((m_now, nn.functional.softplus(s_now) + floor), (m_next, nn.functional.softplus(s_next) + floor))
        return self.image_decoder(self.to_image(h.mean(dim=1))), traj

    def _grids(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Every trajectory channel on the whole grid (B, T, d); not-given ones are masked later."""
        T = self.channels.T
        if all(batch.obs_t[n].shape[1] == T for n in self.names[1:]):  # the sampler's full grid, in order
            return {n: batch.obs_y[n] for n in self.names[1:]}
        dev = batch.image.device
        return {n: torch.from_numpy(grid_values(batch, n, T)).to(dev) for n in self.names[1:]}

    def _point_loss(self, y: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        if self.has_std:
            return gaussian_nll(y, mean, std, self.cfg.beta_nll)
        return ((y - mean) ** 2).flatten(1).mean(dim=1)

    def loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The model is per step (no recurrence), so training uses the batch's random target steps
        (those of the effect channel, shared by every channel) rather than all T: the same
        expectation as the whole grid at a quarter of the cost."""
        grids = self._grids(batch)
        T = self.channels.T
        step = (batch.tgt_t["effect"][..., 0] * (T - 1)).round().long()  # (B, K)
        nxt = (step + 1).clamp(max=T - 1)
        values = {n: take_steps(g, step) for n, g in grids.items()}
        image, traj = self._forward(batch.image, values, step.unsqueeze(-1).float() / (T - 1), batch.given)
        has_next = (step < T - 1).float().unsqueeze(-1)  # the last step has no next one
        B = batch.image.shape[0]
        total = torch.zeros((), device=batch.image.device)
        per = {}
        for c, name in enumerate(self.names):
            if name == "object":
                loss = self._point_loss(batch.target_image, *image)
            else:
                (m_now, s_now), (m_next, s_next) = traj[name]
                y_next = take_steps(grids[name], nxt)
                # at the last step the next-step term compares the prediction with itself: no gradient
                m_next = has_next * m_next + (1 - has_next) * y_next
                loss = 0.5 * (self._point_loss(values[name], m_now, s_now) + self._point_loss(y_next, m_next, s_next))
            mask = batch.present[:, c]
            total = total + (loss * mask).sum() / B
            per[name] = ((loss * mask).sum() / mask.sum().clamp(min=1.0)).detach()
        return total, per

    def predict(self, batch: Batch, want: list[str] | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        grids = self._grids(batch)
        T, B = self.channels.T, batch.image.shape[0]
        t = torch.linspace(0.0, 1.0, T, device=batch.image.device).view(1, T, 1).expand(B, -1, -1)
        image, traj = self._forward(batch.image, grids, t, batch.given)
        out = {}
        for name in want or self.names:
            if name == "object":
                mean, std = image
            else:
                (m_now, s_now), (m_next, s_next) = traj[name]
                # step 0: the reconstruction; step i+1: the next-step prediction from step i
                mean = torch.cat([m_now[:, :1], m_next[:, :-1]], dim=1)
                std = torch.cat([s_now[:, :1], s_next[:, :-1]], dim=1)
                mean, std = at_targets(mean, batch.tgt_t[name]), at_targets(std, batch.tgt_t[name])
            out[name] = (mean, std if self.has_std else torch.zeros_like(mean))
        return out


class NearestNeighbour(nn.Module):
    """The index is a set of buffers (saved in the checkpoint like weights): n entries, one per
    training rollout."""

    full_trajectories = True
    has_latent = False
    has_std = False

    def __init__(self, channels: Channels, n: int):
        super().__init__()
        self.channels, self.names = channels, channels.names
        H, W = channels.image_size
        self.register_buffer("image", torch.zeros(n, 1, H, W))
        self.register_buffer("present", torch.zeros(n, len(self.names)))
        self.traj = {c: f"traj_{c}" for c in channels.traj}
        for c, d in channels.traj.items():
            self.register_buffer(self.traj[c], torch.zeros(n, channels.T, d))

    @classmethod
    def from_sampler(cls, sampler, channels: Channels) -> NearestNeighbour:
        """Index every rollout of the sampler's first tuple set (the training split)."""
        src = sampler.sources[0][0]
        ts = src.ts
        flat, counts = ts.all_members
        anchors = np.concatenate([flat[i, :counts[i]] for i in range(ts.n)])
        tuple_of = np.concatenate([np.full(counts[i], i) for i in range(ts.n)])
        model = cls(channels, len(anchors))
        model.image.copy_(torch.from_numpy(src.depth[anchors]))
        model.present[:, :2] = 1.0
        for c, name in enumerate(channels.traj):
            data = src.traj.get(name)
            buf = getattr(model, model.traj[name])
            if name == "effect":
                buf.copy_(torch.from_numpy(data[anchors]))
                continue
            code = src.agent_names.index(name)
            if data is None or src.agent_code[code] < 0:
                continue
            a = src.agent_code[code]
            rollout_agent = ts.rollouts.agent[anchors]
            for k, (r, tup) in enumerate(zip(anchors, tuple_of)):
                members = ts.members[tup, a, :ts.counts[tup, a]]
                if members.size == 0:
                    continue
                buf[k] = torch.from_numpy(data[r] if rollout_agent[k] == a else data[members].mean(axis=0))
                model.present[k, c + 1] = 1.0
        return model

    def predict(self, batch: Batch, want: list[str] | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        given = batch.given  # (B, C)
        B, n = given.shape[0], self.image.shape[0]
        dist = torch.zeros(B, n, device=self.image.device)
        for c, name in enumerate(self.names):
            rows = given[:, c]
            if not rows.any():
                continue
            if name == "object":
                q, e = batch.image.flatten(1), self.image.flatten(1)  # (B, P), (n, P)
                d = (q.pow(2).sum(1, keepdim=True) - 2 * q @ e.T + e.pow(2).sum(1)) / q.shape[1]
            else:
                buf = getattr(self, self.traj[name])  # (n, T, d)
                T = buf.shape[1]
                idx = (batch.obs_t[name][..., 0] * (T - 1)).round().long().clamp(0, T - 1)  # (B, k)
                ref = buf[:, idx]  # (n, B, k, d)
                sq = ((ref - batch.obs_y[name].unsqueeze(0)) ** 2).mean(-1)  # (n, B, k)
                m = batch.obs_mask[name]  # (B, k)
                d = ((sq * m).sum(-1) / m.sum(-1).clamp(min=1.0)).T  # (B, n)
                d = torch.where(self.present[:, c].bool().unsqueeze(0), d, torch.full_like(d, float("inf")))
            dist = dist + torch.where(rows.unsqueeze(1), d, torch.zeros_like(d))
        pick = dist.argmin(dim=1)  # (B,)
        out = {}
        for name in want or self.names:
            if name == "object":
                mean = self.image[pick]
            else:
                mean = at_targets(getattr(self, self.traj[name])[pick], batch.tgt_t[name])
            out[name] = (mean, torch.zeros_like(mean))
        return out
