"""Curvature of generated depth images by outcome (the paper's Fig. 9: generated images of rollable
objects are more curved): the object channel generated from every input configuration without the
object, against the true images, with a bar chart and examples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from affcli.analysis.curvature import mean_curvature
from affcli.evaluation.evaluator import predict_batch
from affcli.evaluation.tables import EvalTarget, input_configurations


@torch.no_grad()
def curvature_by_outcome(target: EvalTarget, fov_deg: float) -> tuple[dict, dict]:
    """Mean curvature of true and generated depth images per outcome, the generated ones from every
    input configuration without the object (the object must come from effect and actions).
    Returns (stats: kind -> outcome -> {mean, std, n}, examples: outcome -> [(given, depth, curvature)])."""
    s, ev = target.session, target.evaluator
    ts = ev.tuples(target.set_name)
    outcomes = ts.rollouts.manifest["outcomes"]
    tuple_outcome = np.array([k["outcome"] for k in ts.keys])
    found: dict = {"true": {o: [] for o in outcomes}, "generated": {o: [] for o in outcomes}}
    examples: dict = {}  # outcome -> (given, generated depth (H, W) m, curvature), for the figure
    for given in input_configurations([n for n in s.model.names if n != "object"]):
        batch = target.batch(given)
        gen = predict_batch(s.model, batch.to(s.device))["object"][0].cpu().numpy()[:, 0]
        for b, t in enumerate(batch.tuples):
            o = outcomes[tuple_outcome[t]]
            depth = ev.norm.denorm("object", gen[b][..., None])[..., 0]
            found["generated"][o].append(mean_curvature(depth, fov_deg))
            if len(given) == 1 and given[0] != "effect" and len(examples.get(o, [])) < 3:
                examples.setdefault(o, []).append(("+".join(given), depth, found["generated"][o][-1]))
            if given == tuple(n for n in s.model.names if n != "object"):
                found["true"][o].append(mean_curvature(ev.norm.denorm("object", batch.image[b, 0].numpy()[..., None])[..., 0], fov_deg))
    stats = {kind: {o: {"mean": float(np.nanmean(v)), "std": float(np.nanstd(v)), "n": len(v)} for o, v in d.items() if v}
             for kind, d in found.items()}
    return stats, examples


def plot_curvature(stats: dict, examples: dict, path: Path) -> Path:
    """Bars of mean curvature per outcome (true and generated images) and generated examples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from affcli.io import atomic_savefig

    outcomes = list(stats["generated"])
    n_ex = max((len(v) for v in examples.values()), default=0)
    fig, axes = plt.subplots(1, 1 + n_ex * len(outcomes), figsize=(3.2 * (1 + n_ex * len(outcomes)), 3), squeeze=False)
    ax = axes[0, 0]
    x = np.arange(len(outcomes))
    for k, kind in enumerate(("true", "generated")):
        vals = [stats[kind].get(o, {}).get("mean", np.nan) for o in outcomes]
        errs = [stats[kind].get(o, {}).get("std", 0.0) for o in outcomes]
        ax.bar(x + 0.2 * (2 * k - 1), vals, 0.4, yerr=errs, label=f"{kind} images")
    ax.set_xticks(x, outcomes)
    ax.set_ylabel("mean surface variation")
    ax.legend(fontsize=7)
    col = 1
    for o in outcomes:
        for given, depth, curv in examples.get(o, []):
            axes[0, col].imshow(depth, cmap="viridis")
            axes[0, col].set_title(f"{o}, given {given}\ncurvature {curv:.2g}", fontsize=7)
            axes[0, col].set_xticks([])
            axes[0, col].set_yticks([])
            col += 1
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)
    return path
