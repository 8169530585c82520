"""Figures for docs/scenarios.md from the default `grasp` collection.

    .venv/bin/python scripts/grasp_figures.py [--dataset datasets/grasp.zarr] [--out docs/img]

Writes grasp_depth.png (the depth image of one rollout per object) and prints, per agent and
outcome, the largest hand-object force, the deepest table penetration and the largest sideways
motion of the object (the numbers in docs/scenarios.md). grasp_rollout.png comes from
`affcli dataset show datasets/grasp.zarr -r ROW -o docs/img/grasp_rollout.png`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from affcli.data.store import DatasetStore


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=Path("datasets/grasp.zarr"))
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    args = ap.parse_args()
    s = DatasetStore.open(args.dataset)
    m = s.manifest
    objects, agents, outcomes = [o["name"] for o in m["objects"]], list(m["agents"]), m["outcomes"]
    obj, agent, outcome = s.read("object"), s.read("agent"), s.read("outcome")
    depth = s.read("depth")  # (N, H, W) m

    cols = 7
    fig = Figure(figsize=(2.2 * cols, 2.4 * -(-len(objects) // cols)), layout="constrained")
    axes = fig.subplots(-(-len(objects) // cols), cols, squeeze=False).ravel()
    lo, hi = float(depth.min()), float(np.median(depth))
    for k, ax in enumerate(axes):
        ax.set_axis_off()
        if k < len(objects):
            row = int(np.flatnonzero(obj == k)[0])
            ax.imshow(depth[row], cmap="viridis", vmin=lo, vmax=hi)
            ax.set_title(objects[k], fontsize=9)
    fig.savefig(args.out / "grasp_depth.png", dpi=90)

    force, pen = s.read("max_contact_force")[:, 0], s.read("table_penetration")[:, 0]
    sideways = np.abs(s.read("effect")[:, :, :2]).max(axis=(1, 2))
    print("| agent | outcome | rollouts | largest force (N) | median (N) | deepest penetration (mm) | largest sideways motion (cm) |")
    print("|---|---|---|---|---|---|---|")
    for a, name in enumerate(agents):
        for o, oname in enumerate(outcomes):
            sel = (agent == a) & (outcome == o)
            if sel.any():
                print(f"| {name} | {oname} | {sel.sum()} | {force[sel].max():.1f} | {np.median(force[sel]):.1f} | "
                      f"{1000 * pen[sel].max():.2f} | {100 * sideways[sel].max():.2f} |")


if __name__ == "__main__":
    main()
