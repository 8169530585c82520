"""Predicted (mean ± 2 std) vs true trajectories and generated vs true depth images for a few
held-out tuples under one input configuration (the figure of `affcli eval`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from affcli.io import atomic_savefig
from affcli.evaluation.evaluator import predict_batch

MAX_JOINTS = 3  # joints drawn per agent (the first ones: the shoulder and elbow move most)


@torch.no_grad()
def plot_predictions(target, given: list[str], path: Path, n_tuples: int = 3) -> Path:
    """target: an evaluate.EvalTarget (model, tuple set, observation count)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, evaluator, set_name = target.session, target.evaluator, target.set_name
    batch = target.batch(given)
    pred = {k: (m.cpu().numpy(), sd.cpu().numpy()) for k, (m, sd) in predict_batch(s.model, batch.to(s.device)).items()}
    names, norm = s.model.names, evaluator.norm
    ts = evaluator.tuples(set_name)
    objects = [o["name"] for o in ts.rollouts.manifest["objects"]]
    outcomes = ts.rollouts.manifest["outcomes"]
    cols = [n for n in names if n != "object"]
    picks = np.linspace(0, len(batch.tuples) - 1, min(n_tuples, len(batch.tuples))).round().astype(int)
    fig, axes = plt.subplots(len(picks), 2 + len(cols), figsize=(3.0 * (2 + len(cols)), 2.6 * len(picks)), squeeze=False)
    t = np.linspace(0, 1, s.record.channels.T)
    for row, b in zip(axes, picks):
        key = ts.keys[batch.tuples[b]]
        title = f"{objects[key['object']]} / {outcomes[key['outcome']]}" if "object" in key else f"tuple {batch.tuples[b]}"
        true_img = norm.denorm("object", batch.image[b, 0].numpy()[..., None])[..., 0]
        gen_img = norm.denorm("object", pred["object"][0][b, 0][..., None])[..., 0]
        lo, hi = float(true_img.min()), float(true_img.max())
        row[0].imshow(true_img, cmap="viridis", vmin=lo, vmax=hi)
        row[0].set_title(f"true depth\n{title}", fontsize=8)
        row[1].imshow(gen_img, cmap="viridis", vmin=lo, vmax=hi)
        row[1].set_title("generated depth", fontsize=8)
        for ax in row[:2]:
            ax.set_xticks([])
            ax.set_yticks([])
        for ax, name in zip(row[2:], cols):
            c = names.index(name)
            if not batch.present[b, c]:
                ax.set_axis_off()
                ax.set_title(f"{name}: not in this tuple", fontsize=8)
                continue
            true = norm.denorm(name, batch.tgt_y[name][b].numpy())
            mean, std = norm.denorm(name, pred[name][0][b]), norm.denorm_std(name, pred[name][1][b])
            for d in range(min(true.shape[1], MAX_JOINTS if name != "effect" else 3)):
                line, = ax.plot(t, true[:, d], lw=1.0)
                ax.plot(t, mean[:, d], "--", color=line.get_color(), lw=1.0)
                ax.fill_between(t, mean[:, d] - 2 * std[:, d], mean[:, d] + 2 * std[:, d], color=line.get_color(), alpha=0.2)
            role = "given" if name in given else "generated"
            ax.set_title(f"{name} ({role}): true —, mean ± 2 std", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{s.record.scenario}: given {'+'.join(given)}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)
    return path
