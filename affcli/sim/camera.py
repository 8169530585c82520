"""A fixed camera that renders metric depth (metres along the optical axis).

Robots are loaded without visual shapes (affcli/sim/urdf.py), so the camera sees only the table and
the object: the depth image of an affordance tuple shows the object, never the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraConfig:
    size: tuple[int, int] = (64, 64)  # (H, W) pixels
    eye: tuple[float, float, float] = (0.0, 0.0, 0.6)  # m, camera position
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, point it looks at
    up: tuple[float, float, float] = (1.0, 0.0, 0.0)  # image "up" direction in the world
    fov_deg: float = 30.0  # vertical field of view
    near: float = 0.05  # m
    far: float = 2.0  # m

    @classmethod
    def from_dict(cls, d: dict) -> "CameraConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


# -- config checking (pure geometry, no rendering) ---------------------------------------------------
def _axes(cam: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors of the view, as PyBullet's computeViewMatrix builds them."""
    f = np.asarray(cam.target, dtype=float) - np.asarray(cam.eye, dtype=float)
    f = f / np.linalg.norm(f)
    s = np.cross(f, np.asarray(cam.up, dtype=float))
    s = s / np.linalg.norm(s)
    return f, s, np.cross(s, f)


def camera_problem(cam: CameraConfig) -> str | None:
    """Why this camera cannot render a meaningful depth image (None: it can): clipping planes out of
    order, no view direction, an `up` along the view axis, a field of view outside (0, 180)."""
    if not 0.0 < cam.near < cam.far:
        return f"near ({cam.near}) and far ({cam.far}) must satisfy 0 < near < far"
    if not 0.0 < cam.fov_deg < 180.0:
        return f"fov_deg must be in (0, 180), got {cam.fov_deg}"
    view = np.asarray(cam.target, dtype=float) - np.asarray(cam.eye, dtype=float)
    if np.linalg.norm(view) < 1e-6:
        return f"eye and target must differ, both are {list(cam.eye)}"
    up = np.asarray(cam.up, dtype=float)
    if np.linalg.norm(up) < 1e-9 or np.linalg.norm(np.cross(view / np.linalg.norm(view), up)) < 1e-6 * np.linalg.norm(up):
        return f"up {list(cam.up)} must be a non-zero direction not along the view axis (eye -> target)"
    return None


def view_of(cam: CameraConfig, point) -> tuple[float, bool]:
    """(depth of `point` along the optical axis in m, whether it lies inside the field of view).
    The camera must be valid (camera_problem(cam) is None)."""
    f, s, u = _axes(cam)
    d = np.asarray(point, dtype=float) - np.asarray(cam.eye, dtype=float)
    z, x, y = float(d @ f), float(d @ s), float(d @ u)
    h, w = cam.size
    t = np.tan(np.radians(cam.fov_deg) / 2.0)
    inside = z > 0 and abs(y) <= z * t * (1 + 1e-9) and abs(x) <= z * t * w / h * (1 + 1e-9)
    return z, bool(inside)


def render_depth(world, cam: CameraConfig) -> np.ndarray:
    """Depth image (H, W) float32 in metres, measured along the optical axis (z-buffer linearised)."""
    p = world.p
    h, w = cam.size
    view = p.computeViewMatrix(cam.eye, cam.target, cam.up, physicsClientId=world.cid)
    proj = p.computeProjectionMatrixFOV(cam.fov_deg, w / h, cam.near, cam.far, physicsClientId=world.cid)
    _, _, _, zbuf, _ = p.getCameraImage(
        w, h, view, proj, renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=world.cid
    )
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
    # OpenGL depth buffer in [0, 1] -> metric depth
    depth = cam.far * cam.near / (cam.far - (cam.far - cam.near) * zbuf)
    return depth.astype(np.float32)
