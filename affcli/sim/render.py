"""Pictures for people: a demo and its imitation side by side, as an mp4 and a PNG still.

Rendered with PyBullet's own camera (getCameraImage, TinyRenderer, no GUI) in a separate DIRECT world
that only displays: the xArm 7 is loaded there with its visual meshes (the physics world's robots have
none, so that the depth camera sees only the object), and every frame is posed from what was recorded
(the object's pose per control tick, the measured joints). Nothing here touches the physics of a rollout.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affcli.errors import InputError


@dataclass(frozen=True)
class VideoConfig:
    size: tuple[int, int] = (300, 400)  # (H, W) of each panel
    fps: int = 25
    hold: float = 1.0  # s the last frame is held
    eye: tuple[float, float, float] = (0.5, -1.1, 0.75)  # m: in front of the robot, to its right, above
    target: tuple[float, float, float] = (-0.18, 0.02, 0.2)  # the work area and the arm above it
    fov_deg: float = 40.0


class Scene:
    """A display-only world with the object (and the visual xArm 7) that frames are posed in."""

    def __init__(self, obj: dict, pose, view: VideoConfig) -> None:
        from affcli.sim.control import Agent, IKSolver
        from affcli.sim.robots import AgentSpec, get_agent
        from affcli.sim.scenarios.move import start_state
        from affcli.sim.urdf import Composition
        from affcli.sim.world import World

        self.world = World()
        p, cid = self.world.p, self.world.cid
        self.p, self.cid, self.view_cfg = p, cid, view
        self.body, self.start = start_state(self.world, obj, pose)  # the same settled start as the execution
        self.quat0 = np.array(p.getBasePositionAndOrientation(self.body, physicsClientId=cid)[1])
        spec = get_agent("xarm7")
        c = spec.composition
        shown = AgentSpec(**{**spec.__dict__, "composition": Composition(c.base, c.mounts, c.extras, strip_visual=False)})
        base_quat = p.getQuaternionFromEuler([0, 0, spec.base_yaw])
        # the display robot never solves IK: the solver of the (faster to load) collision-only model's arm will do
        self._ik = IKSolver(spec, spec.base_xyz, base_quat)
        self.robot = Agent(self.world, shown, ik=self._ik)
        self.home = np.array(spec.home)
        self.base = (list(spec.base_xyz), list(base_quat))
        h, w = view.size
        self.view = p.computeViewMatrix(list(view.eye), list(view.target), [0, 0, 1], physicsClientId=cid)
        self.proj = p.computeProjectionMatrixFOV(view.fov_deg, w / h, 0.05, 5.0, physicsClientId=cid)

    def frame(self, obj_pos, obj_quat, action: np.ndarray | None) -> np.ndarray:
        """(H, W, 3) uint8 BGR: the object at its pose and the robot at `action` (8,), or no robot."""
        p, cid = self.p, self.cid
        p.resetBasePositionAndOrientation(self.body, list(obj_pos), list(obj_quat), physicsClientId=cid)
        if action is None:  # the experimenter's demo: no robot in the picture
            p.resetBasePositionAndOrientation(self.robot.body, [0.0, 0.0, -10.0], self.base[1], physicsClientId=cid)
        else:
            p.resetBasePositionAndOrientation(self.robot.body, *self.base, physicsClientId=cid)
            self.robot.reset_pose(action[:-1], float(action[-1]))
        h, w = self.view_cfg.size
        img = p.getCameraImage(w, h, self.view, self.proj, renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
                               physicsClientId=cid)[2]
        return np.ascontiguousarray(np.asarray(img, np.uint8).reshape(h, w, 4)[..., 2::-1])

    def pixel(self, point) -> tuple[int, int]:
        """Where a world point appears in a panel (column, row)."""
        V = np.array(self.view).reshape(4, 4).T  # PyBullet's matrices are column-major
        P = np.array(self.proj).reshape(4, 4).T
        clip = P @ V @ np.array([*point, 1.0])
        ndc = clip[:3] / clip[3]
        h, w = self.view_cfg.size
        return int(round((ndc[0] + 1) / 2 * w)), int(round((1 - ndc[1]) / 2 * h))

    def close(self) -> None:
        self._ik.close()
        self.world.close()


def write_video(path: Path, demo, execution, result, view: VideoConfig = VideoConfig()) -> list[Path]:
    """mp4 of the demo (left, the experimenter: object only) and the imitation (right, the xArm 7)
    on one clock, with the demonstrated final position marked in both; and PATH.png, the last frame.
    The demo's recording holds only the object's displacement on normalised time, so the demo panel
    plays it over the imitation's duration with the object's start orientation (a rolling sphere or
    lying cylinder looks the same at any roll angle)."""
    import cv2

    if execution is None or not execution.poses:
        raise InputError("the video needs an executed imitation (with its traced poses)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = Scene({"name": demo.object, **demo.params}, demo.pose, view)
    h, w = view.size
    duration = result.duration
    n_frames = int(math.floor(duration * view.fps)) + 1
    ticks = len(execution.poses)
    grid = np.linspace(0.0, 1.0, len(demo.effect))
    demo_final = np.array(result.demo_final)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), view.fps, (2 * w, h))
    if not writer.isOpened():
        scene.close()
        raise InputError(f"cannot write an mp4 video at {path} (OpenCV has no mp4v encoder here)")
    last = None
    try:
        for k in range(n_frames):
            s = min(k / view.fps / duration, 1.0)  # normalised time
            shift = np.array([np.interp(s, grid, demo.effect[:, j]) for j in range(3)])
            left = scene.frame(scene.start + shift, scene.quat0, None)
            i = min(int(round(s * (ticks - 1))), ticks - 1)
            pos, quat = execution.poses[i]
            right = scene.frame(pos, quat, execution.executed[i])
            last = _annotate(scene, left, right, s * duration, demo_final, pos if k == n_frames - 1 else None, result)
            writer.write(last)
        for _ in range(int(round(view.hold * view.fps))):
            writer.write(last)
    finally:
        writer.release()
        scene.close()
    os.replace(tmp, path)
    still = path.with_suffix(".png")
    tmp_png = still.with_name(f".{still.stem}.tmp-{os.getpid()}.png")
    if not cv2.imwrite(str(tmp_png), last):
        raise InputError(f"cannot write {still}")
    os.replace(tmp_png, still)
    return [path, still]


def _annotate(scene: Scene, left: np.ndarray, right: np.ndarray, t: float, demo_final, final, result) -> np.ndarray:
    """Titles, the clock, the demonstrated final position (green ring) and, at the end, the robot's
    final position (red cross) and the error."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    target = scene.pixel(demo_final)
    for img, title in ((left, "demo (experimenter)"), (right, "imitation (xArm 7)")):
        cv2.circle(img, target, 7, (40, 170, 40), 2, cv2.LINE_AA)
        cv2.putText(img, title, (8, 20), font, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
        cv2.putText(img, f"t = {t:.2f} s", (8, 40), font, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    if final is not None:
        x, y = scene.pixel(final)
        cv2.drawMarker(right, (x, y), (30, 30, 220), cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
        verdict = "success" if result.success else "miss"
        cv2.putText(right, f"error {result.error * 100:.1f} cm ({verdict})", (8, 60), font, 0.5, (30, 30, 220), 1, cv2.LINE_AA)
    frame = np.concatenate([left, right], axis=1)
    cv2.line(frame, (left.shape[1], 0), (left.shape[1], frame.shape[0] - 1), (80, 80, 80), 1)
    return frame
