"""insert's report: the paper's Tables I and IV, the one-channel claims and the latent PCA (Fig. 5)."""

from __future__ import annotations

import numpy as np

from affcli import paper
from affcli.evaluation.tables import fmt
from affcli.report.context import Claim, ReportContext, Section

PAPER_GROUPS = paper.BY_GROUP["insert"]
PAPER_CHANNELS = ("object", "effect", "ur10")


def claims(ctx: ReportContext) -> list[Claim]:
    out = []
    all_t = ctx.ours["all"]
    for ch in ("effect", "ur10"):
        lacking = {c: r[ch]["mean"] for c, r in all_t.items() if ch not in c.split("+") and ch in r}
        best = min(lacking.values())
        single = {c: v for c, v in lacking.items() if "+" not in c}
        worst = max(single, key=single.get)
        out.append((f"one channel suffices to generate {ch}: every single-channel input within 2× of the best input without {ch}",
                    single[worst] <= 2 * best,
                    f"worst single channel `{worst}` {fmt(single[worst])} vs best {fmt(best)} (×{single[worst] / best:.2f})"))
    return out


def baseline_notes(ctx: ReportContext) -> list[str]:
    lines = ["", "The paper's Table IV (insert, its own data):", "",
             "| model | object (pixels) | effect (N) | ur10 (rad) |", "|---|---|---|---|"]
    return lines + [f"| {m} | " + " | ".join(fmt(v[c]) for c in PAPER_CHANNELS) + " |" for m, v in paper.BASELINES.items()]


def sections(ctx: ReportContext) -> list[Section]:
    from affcli.analysis.latent_pca import plot_latent_pca

    ro = ctx.rollouts
    pca = plot_latent_pca(ctx.ours_ckpts[0].parent, ctx.img / "latent-pca.png", [o["name"] for o in ro.manifest["objects"]],
                          ro.manifest["outcomes"])
    sep = pca["separation"]
    lines = ["The blended latent of every training tuple over training, PCA (the paper's Fig. 5). Outcome "
             "separation (distance between the inserted and not-inserted centroids over the mean distance "
             f"to one's own centroid): {sep[0]:.2f} at step {pca['steps'][0]}, {max(sep):.2f} at its highest "
             f"(step {pca['steps'][int(np.argmax(sep))]}), {sep[-1]:.2f} at step {pca['steps'][-1]}.", "",
             "![latent PCA](img/latent-pca.png)", ""]
    return [Section(lines, {"latent_pca": pca})]
