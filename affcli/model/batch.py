"""The model's input: a batch of affordance tuples, every tensor with its shape. Defined in the
model layer so that the data layer (affcli/data/sampler.py) builds batches for the model without the
model importing the data layer (docs/architecture.md, "Layers")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Batch:
    image: torch.Tensor  # (B, 1, H, W) normalised depth
    obs_t: dict[str, torch.Tensor]  # channel -> (B, n_obs, 1) observation times in [0, 1]
    obs_y: dict[str, torch.Tensor]  # channel -> (B, n_obs, d) normalised values
    obs_mask: dict[str, torch.Tensor]  # channel -> (B, n_obs) 1 for a real observation, 0 padding
    tgt_t: dict[str, torch.Tensor]  # channel -> (B, K, 1)
    tgt_y: dict[str, torch.Tensor]  # channel -> (B, K, d)
    present: torch.Tensor  # (B, C) 1 where the tuple has the channel (loss mask)
    weights: torch.Tensor  # (B, C) blending weights: ≥ 0, sum 1 per row, 0 for channels not given
    tuples: np.ndarray | None = None  # (B,) index of each sample's tuple in its set (evaluation batches)
    # training batches: the distinct images (U, 1, H, W) and which one each sample shows (B,), so that
    # the image encoder runs once per distinct image (a batch of 64 on insert shows about 38)
    unique_image: torch.Tensor | None = None
    image_of: torch.Tensor | None = None
    # training batches: the samples (k,) whose image is a loss target (None = every sample). The image
    # decoder is the costliest part of a step; like a trajectory's target points, which are a random
    # subset of its time grid, the image targets are a subset of the batch
    image_targets: torch.Tensor | None = None
    # stores with durations (Channels.timed): channel -> (B,) normalised log-duration of the rollout
    # that gives the channel's trajectory (NaN where its store has none: no loss there)
    duration: dict[str, torch.Tensor] | None = None
    # training batches for the velocity loss: the target points come in neighbouring pairs, (i, i + 1)
    # on the time grid at positions (2k, 2k + 1) of the target axis
    target_pairs: bool = False
    # training batches: the image the loss compares the decoded one with, where it is not the shown
    # `image` (TrainConfig.image_target "anchor" or "action": Sampler._image_target), (B, 1, H, W);
    # None = `image` itself
    image_target: torch.Tensor | None = None

    def to(self, device) -> Batch:
        move = lambda d: {k: v.to(device) for k, v in d.items()}  # noqa: E731
        opt = lambda v: None if v is None else v.to(device)  # noqa: E731
        return Batch(self.image.to(device), move(self.obs_t), move(self.obs_y), move(self.obs_mask),
                     move(self.tgt_t), move(self.tgt_y), self.present.to(device), self.weights.to(device), self.tuples,
                     opt(self.unique_image), opt(self.image_of), opt(self.image_targets),
                     None if self.duration is None else move(self.duration), self.target_pairs, opt(self.image_target))

    @property
    def target_image(self) -> torch.Tensor:
        """(B, 1, H, W) the image the loss scores the decoded image against."""
        return self.image if self.image_target is None else self.image_target

    def encoder_images(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The images the encoder reads and, when they are the distinct ones, each sample's index into them."""
        return (self.image, None) if self.image_of is None else (self.unique_image, self.image_of)

    @property
    def given(self) -> torch.Tensor:
        """(B, C) bool: the channels given to the model (the others are to be generated)."""
        return self.weights > 0
