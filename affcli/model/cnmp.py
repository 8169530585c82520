"""The blended multi-channel Conditional Neural Movement Primitive (paper §III-B; docs/model.md).

encode: every channel -> a latent of size Z (trajectory channels: an MLP over (t, y) observation
points, averaged over the points; the object: a CNN over the normalised depth image).
blend:  L^F = sum_c w_c L_c with convex weights (random in training, equal at query time).
decode: per channel (L^F, t_target) -> mean and std (softplus + floor); the image decoder gives a
mean and a std per pixel. Loss: Gaussian NLL per predicted number, averaged over a channel's
targets, summed over the channels the tuple has.

With `modes` = K > 1 every decoder gives K alternatives of the whole channel (a trajectory or an
image) and a gate over them (docs/model.md, "Modes"): an ambiguous query, such as the UR10's palm
or finger push in roll, then gets sharp alternatives instead of their blurred mean. The loss is
the mixture's NLL; a point prediction is the most probable alternative, with a std that also
counts how far the others lie from it (so the ambiguity flag still sees the ambiguity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from affcli.model.batch import Batch
from affcli.model.config import Channels, ModelConfig

LOG_2PI = math.log(2 * math.pi)


@dataclass
class Modes:
    """K alternatives of one channel: mean and std (B, K, ...) and gate logits (B, K)."""

    mean: torch.Tensor
    std: torch.Tensor
    logit: torch.Tensor

    @property
    def weight(self) -> torch.Tensor:
        return F.softmax(self.logit, dim=-1)  # (B, K)

    def point(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) (B, ...) of the most probable alternative. Its std is the RMS spread of the
        mixture about that mean: sqrt(sum_k w_k (std_k^2 + (mean_k - mean_top)^2))."""
        if self.mean.shape[1] == 1:
            return self.mean[:, 0], self.std[:, 0]
        top = self.logit.argmax(dim=-1)  # (B,)
        b = torch.arange(len(top), device=top.device)
        mean = self.mean[b, top]
        w = self.weight.view(*self.weight.shape, *([1] * (self.mean.dim() - 2)))
        var = (w * (self.std ** 2 + (self.mean - mean.unsqueeze(1)) ** 2)).sum(dim=1)
        return mean, var.sqrt()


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
    """(L^F, t) -> mean, std of the channel's value at t; with modes > 1, of each alternative (one
    shared MLP whose last layer reads out every alternative, and a gate over them from L^F)."""

    def __init__(self, dim: int, cfg: ModelConfig, modes: int = 1):
        super().__init__()
        self.time = TimeFeatures(cfg.time_frequencies)
        self.net = mlp(cfg.latent + self.time.dim, cfg.hidden, 2 * dim * modes, cfg.layers)
        self.gate = nn.Linear(cfg.latent, modes) if modes > 1 else None
        self.floor, self.K, self.dim = cfg.std_floor, modes, dim

    def modes(self, latent: torch.Tensor, t: torch.Tensor) -> Modes:
        # latent (B, Z), t (B, n, 1) -> mean, std (B, K, n, d), logit (B, K)
        z = latent.unsqueeze(1).expand(-1, t.shape[1], -1)
        out = self.net(torch.cat([z, self.time(t)], dim=-1))  # (B, n, K * 2d)
        mean, raw = out.view(*out.shape[:2], self.K, 2 * self.dim).transpose(1, 2).chunk(2, dim=-1)
        logit = self.gate(latent) if self.gate is not None else latent.new_zeros(len(latent), 1)
        return Modes(mean, F.softplus(raw) + self.floor, logit)

    def forward(self, latent: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # latent (B, Z), t (B, n, 1) -> mean, std (B, n, d)
        return self.modes(latent, t).point()


class DurationHead(nn.Module):
    """L^F -> mean and std of the normalised log-duration of a channel's rollout (stores with real
    durations, Channels.timed). Trained as a read-out of the latent (BlendedCNMP.loss). One Gaussian
    even with modes > 1: its std covers alternatives that last differently long (roll's UR10 palm
    and finger pushes, 4.1 and 4.9 s)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.net = mlp(cfg.latent, cfg.hidden, 2, 2)
        self.floor = cfg.std_floor

    def forward(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # latent (B, Z) -> mean, std (B,)
        mean, raw = self.net(latent).unbind(dim=-1)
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
    """L^F -> per-pixel mean and std of the normalised depth image (mirror of the encoder); with
    modes > 1, of each alternative image (the last layer gives every alternative's maps) and a gate."""

    def __init__(self, size: tuple[int, int], cfg: ModelConfig, modes: int = 1):
        super().__init__()
        c1, c2, c3 = cfg.conv_channels
        self.base = (c3, size[0] // 8, size[1] // 8)
        self.fc = nn.Linear(cfg.latent, c3 * self.base[1] * self.base[2])
        self.deconv = nn.Sequential(
            nn.ReLU(),
            nn.ConvTranspose2d(c3, c2, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c2, c1, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c1, 2 * modes, 4, 2, 1),
        )
        self.gate = nn.Linear(cfg.latent, modes) if modes > 1 else None
        self.floor, self.K = cfg.std_floor, modes

    def modes(self, latent: torch.Tensor) -> Modes:
        # latent (B, Z) -> mean, std (B, K, 1, H, W), logit (B, K)
        out = self.deconv(self.fc(latent).view(-1, *self.base))  # (B, 2K, H, W)
        mean, raw = out.view(len(out), self.K, 2, *out.shape[2:]).chunk(2, dim=2)
        logit = self.gate(latent) if self.gate is not None else latent.new_zeros(len(latent), 1)
        return Modes(mean, F.softplus(raw) + self.floor, logit)

    def forward(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # latent (B, Z) -> mean, std (B, 1, H, W)
        return self.modes(latent).point()


def gaussian_nll(y: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, beta: float = 0.0) -> torch.Tensor:
    """Per-sample NLL averaged over every axis but the first: (B, ...) -> (B,).

    beta > 0 weights each point's NLL by std^(2 beta) (not differentiated; "beta-NLL", Seitzer et
    al. 2022): plain NLL scales the gradient on a mean by 1/std^2, so points the model is still
    unsure of (a force peak, an object's edge) barely pull their mean and are explained by a wide
    std instead. beta = 0 is the plain Gaussian NLL; the minimiser (mean, std) is the same."""
    return _point_nll(y, mean, std, beta).flatten(1).mean(dim=1)


def _point_nll(y: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, beta: float) -> torch.Tensor:
    nll = 0.5 * LOG_2PI + torch.log(std) + 0.5 * ((y - mean) / std) ** 2
    return nll * std.detach() ** (2 * beta) if beta else nll


def mixture_nll(y: torch.Tensor, modes: Modes, beta: float = 0.0) -> torch.Tensor:
    """Per-sample loss of a channel under its alternatives: y (B, ...) against modes (B, K, ...) -> (B,).

    The likelihood of the whole channel (all its n predicted numbers together) is a mixture over the
    K alternatives, p = sum_k w_k prod_i N(y_i | mean_ki, std_ki). Because the product runs over the
    whole trajectory or image, one alternative explains a sample (its responsibility
    r_k = w_k prod_i N / p is near 0 or 1), and each alternative becomes a sharp answer of its own.
    The loss is the EM form of -log p: sum_k r_k nll_k (r not differentiated; nll_k the mean
    per-number NLL, on the scale of gaussian_nll, which it equals for K = 1) plus the gate's cross
    entropy against r. Its gradient on the alternatives is that of -log p / n; the gate's is not
    divided by n, which would leave a gate over 4096 pixels untrained. beta as in gaussian_nll."""
    per = _point_nll(y.unsqueeze(1), modes.mean, modes.std, beta).flatten(2)  # (B, K, n)
    if modes.mean.shape[1] == 1:
        return per[:, 0].mean(dim=1)
    log_w = F.log_softmax(modes.logit, dim=-1)  # (B, K)
    r = F.softmax(log_w - per.sum(dim=-1), dim=-1).detach()  # (B, K) responsibilities
    return (r * per.mean(dim=-1)).sum(dim=-1) - (r * log_w).sum(dim=-1)


def velocity_loss(mean: torch.Tensor, y: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """The squared error of the predicted change between paired target points (Batch.target_pairs)
    relative to the recorded changes, over the samples that have the channel: mean, y (B, 2n, d),
    present (B,). Relative, so that its weight means the same for every channel and dataset; a
    channel whose recorded changes are all zero in the batch adds nothing."""
    dm, dy = mean[:, 1::2] - mean[:, 0::2], y[:, 1::2] - y[:, 0::2]  # (B, n, d)
    w = present[:, None, None]
    num, den = ((dm - dy) ** 2 * w).sum(), (dy ** 2 * w).sum().detach()
    return torch.where(den > 0, num / den.clamp(min=1e-12), torch.zeros_like(num))


class BlendedCNMP(nn.Module):
    full_trajectories = False  # trains on random observation and target points
    has_latent = True  # encode() gives the blended L^F (latent dumps, the PCA figure)
    has_std = True

    def __init__(self, channels: Channels, cfg: ModelConfig):
        super().__init__()
        self.channels, self.cfg = channels, cfg.validate(channels)
        self.names = channels.names
        self.object_encoder = ImageEncoder(channels.image_size, cfg)
        self.object_decoder = ImageDecoder(channels.image_size, cfg, cfg.modes)
        self.encoders = nn.ModuleDict({c: TrajEncoder(d, cfg) for c, d in channels.traj.items()})
        self.decoders = nn.ModuleDict({c: TrajDecoder(d, cfg, cfg.modes) for c, d in channels.traj.items()})
        # built last and only for a timed store: a fixed-length run initialises (and trains) as before
        self.durations = nn.ModuleDict({c: DurationHead(cfg) for c in channels.traj}) if channels.timed else None

    def encode(self, image: torch.Tensor | None, obs_t: dict, obs_y: dict, obs_mask: dict, weights: torch.Tensor,
               image_of: torch.Tensor | None = None) -> torch.Tensor:
        """Blended latent L^F (B, Z). weights (B, C) in self.names order; a channel whose weight
        column is all zero may be left out of the inputs (it is not encoded). image_of (B,): `image`
        holds distinct images (U, 1, H, W), each encoded once, and sample b shows image_of[b]."""
        used = weights.abs().sum(dim=0) > 0  # (C,)
        latent = torch.zeros(weights.shape[0], self.cfg.latent, device=weights.device)
        for c, name in enumerate(self.names):
            if not used[c]:
                continue
            if name == "object":
                z = self.object_encoder(image)  # (B or U, Z)
                if image_of is not None:
                    z = z[image_of]
            else:
                z = self.encoders[name](obs_t[name], obs_y[name], obs_mask[name])
            latent = latent + weights[:, c:c + 1] * z
        return latent

    def decode_modes(self, latent: torch.Tensor, tgt_t: dict, want: list[str],
                     image_targets: torch.Tensor | None = None) -> dict[str, Modes]:
        """The alternatives of every wanted channel: object (B, K, 1, H, W), trajectories (B, K, n, d);
        with image_targets (k,), the object's only for those samples: (k, K, 1, H, W)."""
        image_latent = latent if image_targets is None else latent[image_targets]
        return {name: self.object_decoder.modes(image_latent) if name == "object" else self.decoders[name].modes(latent, tgt_t[name])
                for name in want}

    def decode(self, latent: torch.Tensor, tgt_t: dict, want: list[str]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Mean and std of every wanted channel: object (B, 1, H, W), trajectories (B, n, d)."""
        return {name: m.point() for name, m in self.decode_modes(latent, tgt_t, want).items()}

    def decode_durations(self, latent: torch.Tensor, want: list[str]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Mean and std (B,) of the normalised log-duration of every wanted trajectory channel (a
        timed model; {} otherwise)."""
        if self.durations is None:
            return {}
        return {c: self.durations[c](latent) for c in want if c in self.durations}

    def predict(self, batch: Batch, want: list[str] | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Mean and std of every (wanted) channel at the batch's targets, from its given channels."""
        image, image_of = batch.encoder_images()
        latent = self.encode(image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights, image_of)
        return self.decode(latent, batch.tgt_t, want or self.names)

    def predict_with_durations(self, batch: Batch, want: list[str] | None = None) -> tuple[dict, dict]:
        """(predict's output, decode_durations' output for the wanted channels) from one encoding of
        the batch ({} durations for a fixed-length model)."""
        want = want or self.names
        image, image_of = batch.encoder_images()
        latent = self.encode(image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights, image_of)
        return self.decode(latent, batch.tgt_t, want), self.decode_durations(latent, want)

    def loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Total loss and the per-channel mean NLL over the samples that have the channel. With
        batch.image_targets, the image term is the mean over those samples (an unbiased estimate of
        the mean over the batch, so the loss keeps its scale)."""
        image, image_of = batch.encoder_images()
        latent = self.encode(image, batch.obs_t, batch.obs_y, batch.obs_mask, batch.weights, image_of)
        pred = self.decode_modes(latent, batch.tgt_t, self.names, batch.image_targets)
        total = torch.zeros((), device=latent.device)
        per = {}
        for c, name in enumerate(self.names):
            rows = batch.image_targets if name == "object" and batch.image_targets is not None else slice(None)
            y = batch.target_image[rows] if name == "object" else batch.tgt_y[name]
            nll = mixture_nll(y, pred[name], self.cfg.beta_nll)  # (B,) or (k,) for the image
            mask = batch.present[rows, c]
            total = total + (nll * mask).sum() / len(mask)
            per[name] = ((nll * mask).sum() / mask.sum().clamp(min=1.0)).detach()
        if self.cfg.velocity_loss and batch.target_pairs:  # None (a config no run resolved) is off too
            for a, _ in self.channels.agents:
                rel = velocity_loss(pred[a].point()[0], batch.tgt_y[a], batch.present[:, self.names.index(a)])
                total = total + self.cfg.velocity_loss * rel
                per[f"velocity/{a}"] = rel.detach()
        if batch.duration is not None:
            # a read-out of the latent: no gradient flows back into the encoders, so the trajectories
            # and the image are trained exactly as in a fixed-length model (with the duration NLL in
            # the shared loss, move's held-out xArm error after 4000 steps was 0.0195 rad, not 0.0137)
            for c, (mean, std) in self.decode_durations(latent.detach(), list(self.channels.traj)).items():
                y = batch.duration[c]  # (B,)
                mask = batch.present[:, self.names.index(c)] * torch.isfinite(y)
                nll = gaussian_nll(torch.nan_to_num(y)[:, None], mean[:, None], std[:, None])  # (B,)
                total = total + (nll * mask).sum() / len(mask)
                per[f"duration/{c}"] = ((nll * mask).sum() / mask.sum().clamp(min=1.0)).detach()
        return total, per
