"""A seed ensemble: K trained models of one dataset and channels answering as one (deep ensembles,
Lakshminarayanan et al. 2017). Each member is a whole model (ours or the concatenation baseline) with
its own initialisation and batches; their errors are partly independent, so the mean of their means
is closer to the truth than a member's (move's imitation 70 -> 78 %; the held-out RMS moves by a few
per cent: docs/model.md, "Ensembles"), and where they disagree the model knows less than any member says: the variance adds
their disagreement to their own (mean of the variances + variance of the means), all in the shared
normalised units (members of one dataset share its normalisation)."""

from __future__ import annotations

import torch
from torch import nn

from affcli.model.batch import Batch


def model_label(label: str, model: nn.Module) -> str:
    """The label tables and reports give a model: its kind's (`label`), or, for an ensemble, that of
    its members with their number."""
    return f"ensemble of {len(model.members)} {label}" if isinstance(model, EnsembleModel) else label


def mix(means: list[torch.Tensor], stds: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, std) of the equal-weight mixture of Gaussians N(means[k], stds[k]^2), elementwise."""
    m, s = torch.stack(means), torch.stack(stds)  # (K, ...)
    return m.mean(0), ((s**2).mean(0) + m.var(0, unbiased=False)).sqrt()


class EnsembleModel(nn.Module):
    """The members' predictions mixed (`mix`) channel by channel; what evaluation and queries ask of
    a model (names, has_std, predict) and the durations of timed members."""

    def __init__(self, members: list[nn.Module]):
        super().__init__()
        self.members = nn.ModuleList(members)
        first = members[0]
        self.names, self.channels = first.names, first.channels
        self.has_std, self.full_trajectories = first.has_std, first.full_trajectories
        self.has_latent = False  # no single latent space: the PCA figure and tuple latents do not apply
        self.timed = getattr(first, "durations", None) is not None

    def predict(self, batch: Batch, want: list[str] | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        return _mixed([m.predict(batch, want) for m in self.members])

    def predict_with_durations(self, batch: Batch, want: list[str] | None = None) -> tuple[dict, dict]:
        """(mean and std of every wanted channel at the batch's targets, mean and std (B,) of the
        normalised log-duration of every wanted trajectory channel), each mixed over the members, from
        one encoding of the batch per member; no durations unless the members are timed."""
        if not self.timed:
            return self.predict(batch, want), {}
        outs = [m.predict_with_durations(batch, want) for m in self.members]
        return _mixed([p for p, _ in outs]), _mixed([d for _, d in outs])


def _mixed(parts: list[dict[str, tuple[torch.Tensor, torch.Tensor]]]) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Per channel: the members' (mean, std) mixed into one (`mix`)."""
    return {c: mix([p[c][0] for p in parts], [p[c][1] for p in parts]) for c in parts[0]}
