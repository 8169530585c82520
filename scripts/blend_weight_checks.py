"""Query-time blend weights: the paper's equal weights against weights that follow each given
channel's own confidence. For a wanted channel w, channel c's weight is proportional to
sigma(w | c)^-p, the mean predicted std (normalised) of w when c alone is given: a product-of-
experts-like blend that trusts the channel which, alone, is surer of the answer.

    .venv/bin/python scripts/blend_weight_checks.py RUN [--splits val,test] [--powers 0.5,1,2] [--draws 5] [--out FILE.json]
    .venv/bin/python scripts/blend_weight_checks.py RUN --dataset STORE --splits train   # another store's rows

For every input configuration of two or more channels and every channel it does not give, on each
split (the run's validation rows, carved from the training objects, and its held-out objects; or,
with --dataset, the rows of another store, e.g. a training object the run was kept from): the
RMS of the generated channel (physical units; the image in normalised depth), mean over the draws
of `affcli eval`. The blend is over latents of the one model, as in training (docs/model.md,
"Network"): every weighting here is a point of the convex set the model was trained on.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from affcli.evaluation.evaluator import rms_errors
from affcli.evaluation.tables import config_name, input_configurations, prepare
from affcli.io import atomic_write_text


def channel_latents(model, batch, cols: list[int]) -> dict[int, torch.Tensor]:
    """Each given channel's own latent (B, Z): the blend with all its weight on that channel."""
    image, image_of = batch.encoder_images()
    out = {}
    for c in cols:
        w = torch.zeros_like(batch.weights)
        w[:, c] = 1.0
        out[c] = model.encode(image, batch.obs_t, batch.obs_y, batch.obs_mask, w, image_of)
    return out


def own_sigmas(model, batch, z: dict[int, torch.Tensor], want: str) -> torch.Tensor:
    """(B, k) sigma(want | c): the mean predicted std (normalised) of `want` from each given channel
    c's own latent, in the order of z."""
    return torch.stack([model.decode(z[c], batch.tgt_t, [want])[want][1].flatten(1).mean(1) for c in z], 1)


def confidence_weights(sigma: torch.Tensor, cols: list[int], n_channels: int, power: float) -> torch.Tensor:
    """(B, C) weights ∝ sigma^-power over the given channels `cols` (sigma (B, k) in their order;
    rows sum to 1, zero elsewhere)."""
    p = sigma ** -power
    w = torch.zeros(sigma.shape[0], n_channels, dtype=sigma.dtype)
    w[:, cols] = p / p.sum(1, keepdim=True)
    return w


@torch.no_grad()
def check(run: Path, split: str, powers: list[float], draws: int, dataset: Path | None = None) -> dict:
    """{wanted channel: {configuration: {"equal": RMS, "p=POWER": RMS, ...}}} on one split."""
    tg = prepare(run, split, dataset)
    model, ev = tg.session.model, tg.evaluator
    names = model.names
    acc: dict = {}
    for given in input_configurations(names):
        want = [n for n in names if n not in given]
        if len(given) < 2 or not want:
            continue  # one given channel: every weighting is the same
        cols = [names.index(c) for c in given]
        for d in range(draws):
            batch = tg.batch(given, draw=d)
            rows = batch.present[:, cols].bool().all(dim=1).numpy()
            z = channel_latents(model, batch, cols)
            for w in want:
                sigma = own_sigmas(model, batch, z, w)  # once per wanted channel, shared by every power
                schemes = {"equal": batch.weights,
                           **{f"p={p:g}": confidence_weights(sigma, cols, len(names), p) for p in powers}}
                for name, weights in schemes.items():
                    latent = sum(weights[:, c:c + 1] * z[c] for c in cols)
                    err = rms_errors(model.decode(latent, batch.tgt_t, [w]), batch, ev.channels, ev.norm, rows)
                    if w in err:
                        acc.setdefault(w, {}).setdefault(config_name(given), {}).setdefault(name, []).append(err[w])
    return {w: {cfg: {k: float(np.mean(v)) for k, v in row.items()} for cfg, row in t.items()} for w, t in acc.items()}


def markdown(results: dict[str, dict]) -> str:
    lines = []
    for split, table in results.items():
        for w, rows in table.items():
            schemes = list(next(iter(rows.values())))
            lines += [f"**{split}: {w} generated**", "", "| given | " + " | ".join(schemes) + " |",
                      "|---|" + "---|" * len(schemes)]
            lines += [f"| {cfg} | " + " | ".join(f"{row[k]:.4g}" for k in schemes) + " |" for cfg, row in rows.items()]
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--splits", default="val,test")
    ap.add_argument("--powers", default="0.5,1,2")
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--dataset", type=Path, default=None, help="score the rows of this store (--splits train, test or all)")
    ap.add_argument("--out", type=Path, default=None, help="write the tables as JSON here")
    a = ap.parse_args()
    torch.set_num_threads(1)
    powers = [float(p) for p in a.powers.split(",")]
    results = {s: check(a.run, s, powers, a.draws, a.dataset) for s in a.splits.split(",")}
    print(markdown(results))
    if a.out:
        atomic_write_text(a.out, json.dumps({"run": str(a.run), "dataset": a.dataset and str(a.dataset), "draws": a.draws,
                                             "results": results}, indent=1))


if __name__ == "__main__":
    main()
