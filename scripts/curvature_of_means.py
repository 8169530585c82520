"""What the Fig. 9 curvature measure reads on an object's mean image, the best a decoder of means
can return for it.

For every object of a store: the share of its rollouts that rolled, the mean curvature of its true
depth images (analysis/curvature.py: surface variation, as the roll report measures it), and the
curvature of its mean depth image over all its rollouts (each rollout shows its own start-pose
noise, so the mean image blurs the rim). A mean image reading *more* curved on a flat-topped box
than on a sphere says that a decoder which answers with means cannot show the paper's claim under
this measure, however well it is trained: the claim then needs images of one pose.

    .venv/bin/python scripts/curvature_of_means.py datasets/roll.zarr [--per-object 10] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from affcli.analysis.curvature import mean_curvature
from affcli.data.tuples import load_rollouts
from affcli.io import atomic_write_text


def true_and_mean_image(depth: np.ndarray, fov_deg: float, per_object: int) -> tuple[float, float]:
    """depth (n, H, W) m, one object's images -> (mean curvature of its first per_object images,
    curvature of its mean image)."""
    true = float(np.nanmean([mean_curvature(d, fov_deg) for d in depth[:per_object]]))
    return true, mean_curvature(depth.mean(axis=0), fov_deg)


def curvature_of_means(store: Path, per_object: int) -> dict:
    ro = load_rollouts(store)
    fov = ro.manifest["config"]["camera"]["fov_deg"]
    rolled = ro.outcome == ro.manifest["outcomes"].index("rolled")
    out = {}
    for o in np.unique(ro.object):
        rows = np.flatnonzero(ro.object == o)
        true, mean = true_and_mean_image(ro.depth[rows].astype(np.float64), fov, per_object)
        out[ro.manifest["objects"][o]["name"]] = {"rollouts": int(len(rows)), "rolled_share": float(rolled[rows].mean()),
                                                  "true_images": true, "mean_image": mean}
    return {"store": str(store), "true_images_per_object": per_object, "objects": out}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store", type=Path)
    ap.add_argument("--per-object", type=int, default=10, help="true images per object to average (the first ones)")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here too")
    a = ap.parse_args()
    res = curvature_of_means(a.store, a.per_object)
    for name, r in res["objects"].items():
        print(f"{name:26s} rolled {r['rolled_share']:.2f}  true images {r['true_images']:.5f}  mean image {r['mean_image']:.5f}")
    if a.out is not None:
        atomic_write_text(a.out, json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
