"""Curvature of depth images as point clouds (the paper's Fig. 9: generated images of rollable
objects are more curved). A depth image is back-projected through the dataset's pinhole camera
into an open3d point cloud; the object is the part nearer than the table; each object point's
surface variation λ0 / (λ0 + λ1 + λ2) (the smallest eigenvalue of its neighbourhood covariance
over their sum: 0 on a plane, 1/3 for isotropic scatter) is averaged over the object."""

from __future__ import annotations

import numpy as np

NEIGHBOURS = 12  # points per covariance neighbourhood
ABOVE_TABLE = 0.005  # m: a pixel nearer than the table by this much belongs to the object
MIN_POINTS = 20  # fewer object points than this: no curvature (NaN)


def point_cloud(depth: np.ndarray, fov_deg: float) -> np.ndarray:
    """(H, W) metric depth along the optical axis -> (H*W, 3) camera-frame points."""
    h, w = depth.shape
    f = (h / 2) / np.tan(np.radians(fov_deg) / 2)  # vertical field of view, square pixels
    v, u = np.mgrid[0:h, 0:w]
    x = (u - (w - 1) / 2) * depth / f
    y = (v - (h - 1) / 2) * depth / f
    return np.stack([x, y, depth], axis=-1).reshape(-1, 3)


def object_mask(depth: np.ndarray) -> np.ndarray:
    """Pixels above the table: the table's depth is the median of the image border."""
    border = np.concatenate([depth[0], depth[-1], depth[:, 0], depth[:, -1]])
    return depth < np.median(border) - ABOVE_TABLE


def mean_curvature(depth: np.ndarray, fov_deg: float) -> float:
    import open3d as o3d

    mask = object_mask(depth).reshape(-1)
    if mask.sum() < MIN_POINTS:
        return float("nan")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(point_cloud(depth, fov_deg)[mask].astype(np.float64)))
    pcd.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(NEIGHBOURS))
    eig = np.linalg.eigvalsh(np.asarray(pcd.covariances))  # (n, 3) ascending
    return float(np.mean(eig[:, 0] / np.maximum(eig.sum(axis=1), 1e-18)))
