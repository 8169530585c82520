"""Scenario `move` (paper §IV-D, effect-based direct imitation): bring an object to a target on the
table. The xArm 7 pushes a non-rollable object all the way to the target (`push`: the hand accompanies
it and stops there) and strikes a rollable one (`strike`: a short fast stroke; the object rolls on by
itself), so the action depends on the object and on the target. Targets vary continuously over a
sector in front of the object. Effect: object position change (m, 3-D) over the rollout, including a
wait at the end so that a struck object comes to rest.

How hard to strike is not scripted: before its first strike of an object, each worker learns the
object's roll distance as a function of the stroke duration from a few real test strikes in
simulation (deterministic, the same in every process) and inverts it for the target distance.

`--demos` (config `demos = true`): no robot. An "experimenter" moves the object with an external
force on its centre of mass: it guides a non-rollable object along the same kind of path to the target
and flicks a rollable one (a short force pulse to the release speed a free-roll calibration asks for).
Demo rows keep the xArm's joint array, zero-filled, and the action code `demo`; the manifest says
`"demos": true`. Their targets come from a separate random stream, so a demo store collected with the
same seed as a training store never repeats its targets.

Held out: the per-row `split` extra (0 train, 1 test) marks every `holdout_every`-th robot rollout of
each object (robot rollouts with known actions and unseen targets, for scoring generated actions)
and every demo.

Start state, for replaying a demo with the robot: the object's params (manifest `objects[i].params`)
and `object_pose` (x, y, z, yaw) rebuild it exactly with `common.place_object(world, obj, pose)`.
"""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np

from affcli.sim.camera import render_depth
from affcli.sim.objects import rest_height
from affcli.sim.robots import get_agent
from affcli.sim.scenarios.common import (MATERIAL, MOTION_S, PLACE, POSE, WAIT_S, Bool, Fail, Int, List, Num, Rollout, Str,
                                         Table, camera, check_on_table, noise, object_reach, object_schema, object_start,
                                         optional, place_object, place_xy)
from affcli.sim.scenarios.pushing import MotionRecorder, approach, checked_move, half_extent, hand_quat, recorded_rollout

OUTCOMES = ["missed", "reached"]
ACTIONS = ["push", "strike", "demo"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
EXTRAS = {
    "target": (3,),  # target position of the object's centre (x, y, z), m
    "object_pose": (4,),  # where the object was placed: x, y, z, yaw (rebuild with common.place_object)
    "final_error": (1,),  # horizontal distance of the final object position from the target, m
    "split": (1,),  # 0 train, 1 test: every `holdout_every`-th rollout of an object, and every demo
}
TUPLE_BY = ("rollout",)  # targets are continuous: every rollout is its own affordance tuple
OBJECT_ACTIONS = ("push", "strike")

_calibrations: dict[str, np.ndarray] = {}  # per-process cache of pure functions of the config


# the config's keys (common.COMMON adds scenario, rollouts_per_object, T, image_size, camera): key ->
# (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "agents": List(Str(choices=("xarm7",)), 1, "an xArm 7 experiment"),
    "demos": Bool("true: experimenter pushes, no robot (--demos)"),
    "place": PLACE,
    "noise": noise(),
    "targets": Table({
        "distance": List(Num("(0, 1]"), 2, "m, [low, high] of the uniform target distance", order="<="),
        "heading_deg": List(Num("[-180, 180]"), 2, "deg, [low, high] of the uniform target heading (0 = +x)", order="<="),
        "holdout_every": Int("[0, 1000000]", "every n-th rollout of each object is split test (0: none)"),
    }),
    "motion": Table({
        "approach": Num(MOTION_S, "s, home -> above the pre-push point"),
        "descend": Num(MOTION_S, "s, down to the push height"),
        "approach_height": Num("(0, 1.5]", "m, TCP height above the pre-push point (above [hand] height)"),
        "standoff": Num("[0, 0.5]", "m, push: gap between the fingers and the object before the push"),
        "push_speed": Num("(0, 5]", "m/s, push: mean speed"),
        "push_min": Num(MOTION_S, "s, push: shortest duration"),
        "stroke": Num("(0, 0.5]", "m, strike: stroke length (> strike_gap)"),
        "strike_gap": Num("[0, 0.5]", "m, strike: gap between the fingers and the object at the stroke's start"),
        "wait": Num(WAIT_S, "s, after the action"),
        "reach_tolerance": Num("(0, 1]", "m, final distance from the target that counts as reached"),
        "calibration_strokes": List(Num("(0, 10]"), (2, None), "s, stroke durations of the calibration strikes", order="<"),
        "calibration_headings": Int("[1, 100]", "headings over the target sector the calibration strikes at"),
    }),
    "hand": Table({
        "closure": Num("[0, 1]", "gripper closure: 0 open, 1 closed"),
        "height": Num("[-0.2, 0.5]", "m, TCP height during the push"),
        "reach": Num("[-0.5, 0.5]", "m, the fingers' front face ahead of the TCP"),
    }),
    "experimenter": Table({
        "kp": Num("(0, 1e5]", "1/s^2, position gain of the guiding force (per kg)"),
        "kd": Num("[0, 1e4]", "1/s, velocity gain"),
        "flick_length": Num("(0, 0.5]", "m over which a rollable object is accelerated before release"),
        "calibration_speeds": List(Num("(0, 10]"), (2, None), "m/s, release speeds of the calibration flicks", order="<"),
    }),
    "objects": object_schema(("box", "cylinder", "sphere", "cone"), MATERIAL + POSE,
                             action=Str(choices=OBJECT_ACTIONS, noun="object action"),
                             face_target=optional(Bool("the object turns with the target heading"))),
}


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): the descent goes down to the push height, a strike reaches the
    object, and every target (and the object on it) stays on the table."""
    m, h, t = cfg["motion"], cfg["hand"], cfg["targets"]
    if h["height"] >= m["approach_height"]:
        raise Fail("[hand]", f"height ({h['height']}) must be below [motion] approach_height ({m['approach_height']}): "
                   "the hand descends to the push")
    if m["strike_gap"] >= m["stroke"]:
        raise Fail("[motion]", f"strike_gap ({m['strike_gap']}) must be shorter than stroke ({m['stroke']}), "
                   "or a strike never touches the object")
    for o in cfg["objects"]:
        reach = cfg["noise"]["xy"] + t["distance"][1] + object_reach(o)
        check_on_table(cfg, f"[[objects]] {o['name']!r} at its farthest target ([targets] distance)", place_xy(cfg), reach)


def plan(cfg: dict) -> list[dict]:
    every = cfg["targets"]["holdout_every"]
    return [
        {"agent": "xarm7", "action": "demo" if cfg["demos"] else o["action"], "object": i, "rep": r,
         "split": 1 if cfg["demos"] or (every and r % every == every - 1) else 0}
        for i, o in enumerate(cfg["objects"])
        for r in range(cfg["rollouts_per_object"])
    ]


def manifest_entries(cfg: dict) -> dict:
    return {"demos": cfg["demos"]}


def sample_task(cfg: dict, rng: np.random.Generator, obj: dict) -> tuple[np.ndarray, float, float, float]:
    """(start position, object yaw, target heading, target distance). A `face_target` object (the
    lying cylinder) turns with the heading, so that the push always meets it across its axis."""
    pos, yaw = object_start(cfg, rng, obj)
    # the target from its own stream: demos (stream 1) and robot rollouts (stream 0) never share targets
    trng = np.random.default_rng([int(rng.integers(2**32)), int(cfg["demos"])])
    t = cfg["targets"]
    heading = math.radians(float(trng.uniform(*t["heading_deg"])))
    distance = float(trng.uniform(*t["distance"]))
    if obj.get("face_target", False):
        yaw += heading
    return pos, yaw, heading, distance


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    obj = cfg["objects"][item["object"]]
    pos, yaw, heading, distance = sample_task(cfg, rng, obj)
    # how hard to hit a rollable object: the robot's stroke duration or the experimenter's release
    # speed for this distance (None: a push, which simply goes all the way)
    strength = None
    if obj["action"] == "strike":
        calibrated = flick_speed if item["action"] == "demo" else partial(strike_duration, agents=agents)
        strength = calibrated(world, cfg, obj, heading=heading, distance=distance)
    body, start = start_state(world, obj, [*pos, yaw])  # a fresh world: calibration runs may have used it
    depth = render_depth(world, camera(cfg))
    d = np.array([math.cos(heading), math.sin(heading)])
    target = np.array([*(start[:2] + distance * d), start[2]])

    if item["action"] == "demo":
        rec = experimenter(world, cfg, obj, body, start, d, target, strength)
        action = np.zeros((len(rec.effect), get_agent("xarm7").dof))
    else:
        rec, action = recorded_rollout(
            agents, "xarm7", body, start, lambda agent: robot_move(agent, cfg, item["action"], obj, body, start, d, target, strength))

    final = rec.position()
    err = float(np.linalg.norm(final[:2] - target[:2]))
    return Rollout(
        effect=np.array(rec.effect), action=action, depth=depth,
        outcome=OUTCOMES.index("reached" if err <= cfg["motion"]["reach_tolerance"] else "missed"),
        extras={
            "target": target.astype(np.float32),
            "object_pose": np.array([*pos, yaw], dtype=np.float32),
            "final_error": np.array([err], dtype=np.float32),
            "split": np.array([item["split"]], dtype=np.float32),
        },
    )


def start_state(world, obj: dict, pose) -> tuple[int, np.ndarray]:
    """Reset the world and place `obj` at `pose` (x, y, z, yaw; a stored `object_pose` rebuilds its
    rollout's start exactly); returns (body, the settled position of its centre (3,))."""
    world.reset()
    body = place_object(world, obj, pose)
    return body, np.array(world.p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0])


# -- the robot --------------------------------------------------------------------------------------
def robot_move(agent, cfg: dict, action: str, obj: dict, body: int, start, d, target, stroke_time: float | None) -> None:
    """Approach behind the object and push it to the target, or strike it with a stroke of
    `stroke_time` s: the fingers start just behind it and carry it along while the cosine profile
    speeds up; from mid-stroke the hand slows down and the object rolls off. Then wait."""
    p, cid = agent.p, agent.world.cid
    m, h = cfg["motion"], cfg["hand"]
    quat = hand_quat(p, "down", math.atan2(d[1], d[0]))
    rear = half_extent(p, cid, body, obj, d) + h["reach"]  # TCP offset behind the object's centre at contact
    if action == "push":
        pre = np.array([*(start[:2] - (rear + m["standoff"]) * d), h["height"]])
        end = np.array([*(target[:2] - rear * d), h["height"]])
        duration = max(float(np.linalg.norm(end[:2] - pre[:2])) / m["push_speed"], m["push_min"])
    else:
        pre = np.array([*(start[:2] - (rear + m["strike_gap"]) * d), h["height"]])
        end = np.array([*(pre[:2] + m["stroke"] * d), h["height"]])
        duration = stroke_time
    approach(agent, quat, pre, h["closure"], m, f"move {action}")
    checked_move(agent, end, quat, duration, f"move {action}")
    agent.wait(m["wait"])


def strike_duration(world, cfg: dict, obj: dict, agents, heading: float, distance: float) -> float:
    """Stroke duration that rolls `obj` `distance` m along `heading`, learnt from real test strikes."""

    def strike(body, start, d, t):
        robot_move(agents(get_agent("xarm7")), cfg, "strike", obj, body, start, d, start, t)

    return _calibrated(world, cfg, obj, "strike", cfg["motion"]["calibration_strokes"], strike, heading, distance)


def flick_speed(world, cfg: dict, obj: dict, heading: float, distance: float) -> float:
    """Release speed of the experimenter's flick that rolls `obj` `distance` m, learnt from test flicks."""

    def flick(body, start, d, v):
        experimenter(world, cfg, obj, body, start, d, start, v)

    return _calibrated(world, cfg, obj, "flick", cfg["experimenter"]["calibration_speeds"], flick, heading, distance)


def _calibrated(world, cfg: dict, obj: dict, kind: str, controls, trial, heading: float, distance: float) -> float:
    """The control value (stroke duration or release speed) that moves the object `distance` m along
    `heading`. Learnt once per process from `trial(body, start, d, control)` at every control value
    and `calibration_headings` headings spread over the target sector, from the nominal place without
    noise. Per heading because PyBullet's rolling friction is not quite isotropic: a lying cylinder
    struck the same way rolls up to 15% further at 15° than at 0°."""
    key = json.dumps([kind, obj, {k: cfg[k] for k in ("place", "targets", "motion", "hand", "experimenter")}], sort_keys=True)
    lo, hi = (math.radians(v) for v in cfg["targets"]["heading_deg"])
    headings = np.linspace(lo, hi, cfg["motion"]["calibration_headings"])
    if key not in _calibrations:
        moved = np.zeros((len(headings), len(controls)))
        for i, h in enumerate(headings):
            for j, c in enumerate(controls):
                yaw = h if obj.get("face_target", False) else 0.0
                body, start = start_state(world, obj, [*cfg["place"]["xy"], rest_height(obj), yaw])
                trial(body, start, np.array([math.cos(h), math.sin(h)]), float(c))
                end = np.array(world.p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0])
                moved[i, j] = float(np.linalg.norm(end[:2] - start[:2]))
        _calibrations[key] = moved
    moved = _calibrations[key]
    at_heading = np.array([np.interp(heading, headings, moved[:, j]) for j in range(len(controls))])
    order = np.argsort(at_heading)  # distance grows with speed, shrinks with stroke duration
    return float(np.interp(distance, at_heading[order], np.asarray(controls, dtype=float)[order]))


# -- the experimenter (demos) -----------------------------------------------------------------------
def experimenter(world, cfg: dict, obj: dict, body: int, start, d, target, flick: float | None) -> MotionRecorder:
    """Move the object by an external force on its centre of mass, no robot: track a rest-to-rest
    cosine path to the target (non-rollable), or accelerate it to release speed `flick` over a short
    distance and let go (rollable). The timeline mirrors a robot rollout: the object rests for the
    robot's approach time first, and a wait follows."""
    p, cid = world.p, world.cid
    m, e = cfg["motion"], cfg["experimenter"]
    info = p.getDynamicsInfo(body, -1, physicsClientId=cid)
    mass = info[0]
    # the sliding friction the guiding hand must overcome (PyBullet multiplies the two coefficients)
    slide = info[1] * world.config.table_friction * mass * -world.config.gravity
    rec = MotionRecorder(p, cid, body, np.asarray(start, dtype=float))
    sub = max(1, int(round(1.0 / (60.0 * world.dt))))  # physics steps per recorded sample (60 Hz)
    steps = 0

    def step(force=None) -> None:
        nonlocal steps
        if force is not None:
            pos = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
            p.applyExternalForce(body, -1, [float(force[0]), float(force[1]), 0.0], pos, p.WORLD_FRAME, physicsClientId=cid)
        world.step(1)
        steps += 1
        if steps % sub == 0:
            rec()

    for _ in range(int(round((m["approach"] + m["descend"]) / world.dt))):
        step()
    # one rest-to-rest cosine path of `length` over `duration`; a flick follows only its rising half
    # (2 x flick_length long, peak speed `flick` at the middle) and lets go there
    if flick is None:
        length = float(np.linalg.norm(np.asarray(target[:2]) - np.asarray(start[:2])))
        duration = max(length / m["push_speed"], m["push_min"])
    else:
        length = 2.0 * e["flick_length"]
        duration = math.pi * length / (2.0 * flick)
    n = int(round(duration / world.dt))
    w = math.pi / duration
    for k in range(1, (n if flick is None else n // 2) + 1):
        phase = math.pi * k / n
        x_des = 0.5 * length * (1.0 - math.cos(phase))
        v_des = 0.5 * length * w * math.sin(phase)
        a_des = 0.5 * length * w * w * math.cos(phase)
        now = rec.position()
        vel = np.array(p.getBaseVelocity(body, physicsClientId=cid)[0])
        along = float(np.dot(now[:2] - np.asarray(start[:2]), d))
        side = now[:2] - np.asarray(start[:2]) - along * d  # drift off the line, pulled back
        f = mass * (a_des + e["kp"] * (x_des - along) + e["kd"] * (v_des - float(np.dot(vel[:2], d))))
        if flick is None and v_des > 1e-3:  # feed-forward against sliding friction while guiding
            f += slide
        force = f * d - mass * (e["kp"] * side + e["kd"] * (vel[:2] - float(np.dot(vel[:2], d)) * d))
        step(force)
    for _ in range(int(round(m["wait"] / world.dt))):
        step()
    return rec
