"""The blended multi-channel Conditional Neural Movement Primitive (paper §III-B; docs/model.md).

encode: every channel -> a latent of size Z (trajectory channels: an MLP over (t, y) observation
points, averaged over the points; the object: a CNN over the normalised depth image).
blend:  L^F = sum_c w_c L_c with convex weights (random in training, equal at query time).
decode: per channel (L^F, t_target) -> mean and std (softplus + floor); the image decoder gives a
mean and a std per pixel. Loss: Gaussian NLL per predicted number, averaged over a channel's
targets, summed over the channels the tuple has.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from affcli.model.batch import Batch
from affcli.model.config import Channels, ModelConfig

LOG_2PI = math.log(2 * math.pi)


def mlp(d_in: int, hidden: int, d_out: int, layers: int) -> nn.Sequential:
    dims = [d_in] + [hidden] * (layers - 1) + [d_out]
    mods: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        mods.append(nn.Linear(a, b))
        if i < len(dims) - 2:
            mods.append(nn.ReLU())
    return nn.Sequential(*mods)


class TimeFeatures(nn.Module):
    """t -> (t, sin(2^k pi t), cos(2^k pi t) for k < K). An MLP over the raw scalar t learns sharp
    changes very slowly (a contact force that jumps by 16 N came out smeared over a fifth of the
    rollout); the Fourier features let it place a step where the data has one."""

    def __init__(self, frequencies: int):
        super().__init__()
        self.register_buffer("scales", math.pi * 2.0 ** torch.arange(frequencies, dtype=torch.float32), persistent=False)
        self.dim = 1 + 2 * frequencies

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        # t (..., 1) -> (..., 1 + 2K)
        x = t * self.scales
        return torch.cat([t, torch.sin(x), torch.cos(x)], dim=-1)


class TrajEncoder(nn.Module):
    """(t, y) observation points -> one latent: MLP per point, masked mean over the points."""

    def __init__(self, dim: int, cfg: ModelConfig):
        super().__init__()
        self.time = TimeFeatures(cfg.time_frequencies)
        self.net = mlp(self.time.dim + dim, cfg.hidden, cfg.latent, cfg.layers)

    def forward(self, t: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        # t (B, n, 1), y (B, n, d), mask (B, n) -> (B, Z)
        h = self.net(torch.cat([self.time(t), y], dim=-1))  # (B, n, Z)
        m = mask.unsqueeze(-1)
        return (h * m).sum(dim=1) / m.sum(dim=1).clamp(min=1.0)


class TrajDecoder(nn.Module):
    """(L^F, t) -> mean, std of the channel's value at t."""

    def __init__(self, dim: int, cfg: ModelConfig):
        super().__init__()
        self.time = TimeFeatures(cfg.time_frequencies)
        self.net = mlp(cfg.latent + self.time.dim, cfg.hidden, 2 * dim, cfg.layers)
        self.floor = cfg.std_floor

    def forward(self, latent: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # latent (B, Z), t (B, K, 1) -> mean, std (B, K, d)
        z = latent.unsqueeze(1).expand(-1, t.shape[1], -1)
        mean, raw = self.net(torch.cat([z, self.time(t)], dim=-1)).chunk(2, dim=-1)
        return mean, F.softplus(raw) + self.floor


class ImageEncoder(nn.Module):
    """Normalised depth image -> latent: three stride-2 convolutions, then a linear layer."""

    def __init__(self, size: tuple[int, int], cfg: ModelConfig):
        super().__init__()
        c1, c2, c3 = cfg.conv_channels
        self.conv = nn.Sequential(
            nn.Conv2d(1, c1, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(c1, c2, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(c2, c3, 4, 2, 1), nn.ReLU(),
        )
        self.fc = nn.Linear(c3 * (size[0] // 8) * (size[1] // 8), cfg.latent)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        # image (B, 1, H, W) -> (B, Z)
        return self.fc(self.conv(image).flatten(1))


class ImageDecoder(nn.Module):
    """L^F -> per-pixel mean and std of the normalised depth image (mirror of the encoder)."""

    def __init__(self, size: tuple[int, int], cfg: ModelConfig):
        super().__init__()
        c1, c2, c3 = cfg.conv_channels
        self.base = (c3, size[0] // 8, size[1] // 8)
        self.fc = nn.Linear(cfg.latent, c3 * self.base[1] * self.base[2])
        self.deconv = nn.Sequential(
            nn.ReLU(),
            nn.ConvTranspose2d(c3, c2, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c2, c1, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c1, 2, 4, 2, 1),
        )
        self.floor = cfg.std_floor

    def forward(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # latent (B, Z) -> mean, std (B, 1, H, W)
        mean, raw = self.deconv(self.fc(latent).view(-1, *self.base)).chunk(2, dim=1)
        return mean, F.softplus(raw) + self.floor


def gaussian_nll(y: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, beta: float = 0.0) -> torch.Tensor:
    """Per-sample NLL averaged over every axis but the first: (B, ...) -> (B,).

    beta > 0 weights each point's NLL by std^(2 beta) (not differentiated; "beta-NLL", Seitzer et
    al. 2022): plain NLL scales the gradient on a mean by 1/std^2, so points the model is still
    unsure of (a force peak, an object's edge) barely pull their mean and are explained by a wide
    std instead. beta = 0 is the plain Gaussian NLL; the minimiser (mean, std) is the same."""
    nll = 0.5 * LOG_2PI + torch.log(std) + 0.5 * ((y - mean) / std) ** 2
    if beta:
        nll = nll * std.detach() ** (2 * beta)
    return nll.flatten(1).mean(dim=1)


class BlendedCNMP(nn.Module):
    full_trajectories = False  # trains on random observation and target points
    has_latent = True  # encode() gives the blended L^F (latent dumps, the PCA figure)
    has_std = True

    def __init__(self, channels: Channels, cfg: ModelConfig):
        super().__init__()
        self.channels, self.cfg = channels, cfg.validate(channels)
        self.names = channels.names
        self.object_encoder = ImageEncoder(channels.image_size, cfg)
        self.object_decoder = ImageDecoder(channels.image_size, cfg)
        self.encoders = nn.ModuleDict({c: TrajEncoder(d, cfg) for c, d in channels.traj.items()})
        self.decoders = nn.ModuleDict({c: TrajDecoder(d, cfg) for c, d in channels.traj.items()})

    def encode(self, image: torch.Tensor | None, obs_t: dict, obs_y: dict, obs_mask: dict, weights: torch.Tensor) -> torch.Tensor:
        """Blended latent L^F (B, Z). weights (B, C) in self.names order; a channel whose weight
        column is all zero may be left out of the inputs (it is not encoded)."""
        used = weights.abs().sum(dim=0) > 0  # (C,)
        latent = torch.zeros(weights.shape[0], self.cfg.latent, device=weights.device)
        for c, name in enumerate(self.names):
            if not used[c]:
                continue
            if name == "object":
                z = self.object_encoder(image)
            else:
                z = self.encoders[name](obs_t[name], obs_y[name], obs_mask[name])
            latent = latent + weights[:, c:c + 1] * z
        return latent

    def decode(self, latent: torch.Tensor, tgt_t: dict, want: list[str]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Mean and std of every wanted channel: object (B, 1, H, W), trajectories (B, K, d)."""
        out = {}
        for name in want:
            out[name] = self.object_decoder(latent) if name == "object" else self.decoders[name](latent, tgt_t[name])
        return out

    def predict(self, batch: Batch, want: list[str] | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Mean and std of every (wanted) channel at the batch's targets, from its given channels."""
        latent = self.encode(batch.image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights)
        return self.decode(latent, batch.tgt_t, want or self.names)

    def loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Total loss and the per-channel mean NLL over the samples that have the channel."""
        latent = self.encode(batch.image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights)
        pred = self.decode(latent, batch.tgt_t, self.names)
        total = torch.zeros((), device=latent.device)
        per = {}
        B = latent.shape[0]
        for c, name in enumerate(self.names):
            y = batch.image if name == "object" else batch.tgt_y[name]
            nll = gaussian_nll(y, *pred[name], self.cfg.beta_nll)  # (B,)
            mask = batch.present[:, c]
            total = total + (nll * mask).sum() / B
            per[name] = ((nll * mask).sum() / mask.sum().clamp(min=1.0)).detach()
        return total, per
