"""Latent-space PCA over training (the paper's Fig. 5): the blended latent L^F of every training
tuple (all channels given, equal weights; dumped by `affcli train` in latents/step-N.npz), projected
on the two principal axes of all dumps together; colour = training step, marker = object. With it,
a number for the claim: the separation of the outcome groups, the distance between the two group
centroids over the mean distance of a tuple to its own group's centroid, at each dump."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affcli.io import atomic_savefig

MARKERS = "osD^v<>pP*hX"


def load_latents(run_dir: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(steps (S,), latents (S, n, Z), keys: name -> (n,)) of a run's dumps, in step order."""
    files = sorted(Path(run_dir, "latents").glob("step-*.npz"))
    if not files:
        raise FileNotFoundError(f"{run_dir}/latents holds no dumps")
    dumps = [np.load(f) for f in files]
    keys = {k[4:]: dumps[-1][k] for k in dumps[-1].files if k.startswith("key_")}
    return np.array([int(d["step"]) for d in dumps]), np.stack([d["latent"] for d in dumps]), keys


def separation(latent: np.ndarray, groups: np.ndarray) -> float:
    """Distance between the centroids of two groups over the mean within-group distance (n, Z)."""
    labels = np.unique(groups)
    if len(labels) != 2:
        return float("nan")
    cents = [latent[groups == g].mean(axis=0) for g in labels]
    within = np.mean([np.linalg.norm(latent[groups == g] - c, axis=1).mean() for g, c in zip(labels, cents)])
    return float(np.linalg.norm(cents[0] - cents[1]) / max(within, 1e-12))


def plot_latent_pca(run_dir: Path, path: Path, object_names: list[str], outcome_names: list[str]) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, lat, keys = load_latents(run_dir)
    S, n, Z = lat.shape
    flat = lat.reshape(S * n, Z)
    centred = flat - flat.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    xy = (centred @ vt[:2].T).reshape(S, n, 2)
    explained = float((sv[:2] ** 2).sum() / (sv ** 2).sum())
    fig, ax = plt.subplots(figsize=(6.5, 5))
    cmap = plt.get_cmap("viridis")
    for i in range(n):
        marker = MARKERS[int(keys["object"][i]) % len(MARKERS)]
        sc = ax.scatter(xy[:, i, 0], xy[:, i, 1], c=steps, cmap=cmap, marker=marker, s=22, edgecolors="none")
        ax.plot(xy[:, i, 0], xy[:, i, 1], color="grey", lw=0.4, alpha=0.5)
        ax.annotate(f"{object_names[keys['object'][i]]} ({outcome_names[keys['outcome'][i]]})", xy[-1, i], fontsize=6)
    fig.colorbar(sc, ax=ax, label="training step")
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.set_title(f"L^F of the training tuples over training ({explained:.0%} of the variance)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)
    sep = [separation(lat[s], keys["outcome"]) for s in range(S)]
    return {"steps": steps.tolist(), "separation": sep, "explained_variance_2pc": explained}
