"""What all scenarios share: config checks, the manifest and array layout, seeding, and running one
rollout (fresh world, real physics, recording resampled onto T points of normalised time)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.camera import CameraConfig
from affcli.sim.objects import check_object
from affcli.sim.robots import AgentSpec, get_agent

SPLITS = ("train", "test")


@dataclass
class Rollout:
    """One rollout as recorded at the control rate, before resampling."""

    effect: np.ndarray  # (n, d_effect) raw samples, one per control tick
    action: np.ndarray  # (n, dof) measured arm joints + gripper closure, one per control tick
    depth: np.ndarray  # (H, W) metres: the object before the action
    outcome: int  # code into the scenario's OUTCOMES
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # scenario-specific per-row arrays


def check_common(cfg: dict, mod: ModuleType) -> None:
    """Validate the keys every scenario config has; raise ConfigError with what is wrong."""
    for key in ("agents", "objects", "T", "image_size", "rollouts_per_object", "camera"):
        if key not in cfg:
            raise ConfigError(f"scenario config lacks {key!r}")
    if not isinstance(cfg["agents"], list) or not cfg["agents"]:
        raise ConfigError("config 'agents' must be a non-empty list of agent names")
    for a in cfg["agents"]:
        get_agent(a)
    if not isinstance(cfg["objects"], list) or not cfg["objects"]:
        raise ConfigError("config 'objects' must be a non-empty list of tables")
    names = [o.get("name") for o in cfg["objects"]]
    if len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names):
        raise ConfigError(f"object names must be unique non-empty strings, got {names}")
    for o in cfg["objects"]:
        check_object(o)
        if o.get("split") not in SPLITS:
            raise ConfigError(f"object {o['name']!r}: split must be one of {SPLITS}, got {o.get('split')!r}")
    T = cfg["T"]
    if not isinstance(T, int) or not 10 <= T <= 1000:
        raise ConfigError(f"T must be an integer in [10, 1000], got {T!r}")
    size = cfg["image_size"]
    if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) and 8 <= v <= 512 for v in size)):
        raise ConfigError(f"image_size must be [H, W] with 8 <= H, W <= 512, got {size!r}")
    k = cfg["rollouts_per_object"]
    if not isinstance(k, int) or k < 1:
        raise ConfigError(f"rollouts_per_object must be a positive integer, got {k!r}")
    try:
        CameraConfig.from_dict({**cfg["camera"], "size": tuple(size)})
    except TypeError as err:
        raise ConfigError(f"camera: {err}") from None
    mod.check(cfg)


def require(cfg: dict, scenario: str, table: str | None, keys) -> None:
    """ConfigError naming the first of `keys` missing from the config (or from its [table])."""
    where = cfg if table is None else cfg.get(table)
    if not isinstance(where, dict):
        raise ConfigError(f"{scenario} config lacks [{table}]")
    for key in keys:
        if key not in where:
            raise ConfigError(f"{scenario} config lacks {key!r}" if table is None else f"{scenario} config lacks [{table}] {key}")


def camera(cfg: dict) -> CameraConfig:
    return CameraConfig.from_dict({**cfg["camera"], "size": tuple(cfg["image_size"])})


def object_start(cfg: dict, rng: np.random.Generator, obj: dict) -> tuple[np.ndarray, float]:
    """Start position (resting on the table) and yaw of the object: the config's nominal place
    (`[place] xy`, default the origin) plus uniform noise of ±`noise.xy` (m) and ±`noise.yaw` (rad;
    an object's own `yaw_noise` replaces the latter)."""
    from affcli.sim.objects import rest_height

    n = cfg["noise"]
    xy = np.asarray(cfg.get("place", {}).get("xy", [0.0, 0.0]), dtype=float) + rng.uniform(-n["xy"], n["xy"], size=2)
    yaw_noise = obj.get("yaw_noise", n["yaw"])
    yaw = float(rng.uniform(-yaw_noise, yaw_noise))
    return np.array([xy[0], xy[1], rest_height(obj)]), yaw


SETTLE_STEPS = 24  # physics steps between placing an object and taking its picture


def place_object(world, obj: dict, pose) -> int:
    """Create the object at the start pose (x, y, z, yaw about the vertical) and let it settle.

    The pose is rounded to float32 first, as datasets store it, so that a stored `object_pose`
    rebuilds exactly the start state of its rollout (e.g. to replay a demonstration with a robot)."""
    from affcli.sim.objects import create_object, rest_orientation

    x, y, z, yaw = (float(v) for v in np.asarray(pose, dtype=np.float32))
    body = create_object(world, obj, [x, y, z], rest_orientation(world.p, obj, yaw))
    world.step(SETTLE_STEPS)
    return body


def item_seed(seed: int, index: int) -> int:
    """A rollout's own seed: a pure function of the run seed and its index (so order, workers and
    resumption never change what a rollout does)."""
    h = hashlib.sha256(f"affcli:{seed}:{index}".encode()).digest()
    return int.from_bytes(h[:8], "little") & 0x7FFF_FFFF_FFFF_FFFF


def resample(samples: np.ndarray, T: int) -> np.ndarray:
    """(n, d) samples at uniform ticks over [0, 1] -> (T, d) at t = linspace(0, 1, T)."""
    n = samples.shape[0]
    if n == 1:
        return np.repeat(samples, T, axis=0)
    src = np.linspace(0.0, 1.0, n)
    dst = np.linspace(0.0, 1.0, T)
    return np.stack([np.interp(dst, src, samples[:, j]) for j in range(samples.shape[1])], axis=1)


def agent_table(cfg: dict) -> dict[str, dict]:
    """Manifest entry per agent: joint names, limits, actions (the codes index manifest['actions'])."""
    from affcli.sim.urdf import joint_limits

    out = {}
    for name in cfg["agents"]:
        spec: AgentSpec = get_agent(name)
        lower, upper = joint_limits(spec.composition, spec.arm_joints)
        out[name] = {
            "dof": spec.dof,
            "joints": [*spec.arm_joints, "gripper_closure"],
            "lower": [*lower, 0.0],
            "upper": [*upper, 1.0],
            "description": spec.description,
        }
    return out
