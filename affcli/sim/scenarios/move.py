"""Scenario `move` (paper §IV-D, effect-based direct imitation): bring an object to a target on the
table. The xArm 7 pushes a non-rollable object all the way to the target (`push`: the hand accompanies
it and stops there) and strikes a rollable one (`strike`: a short fast stroke; the object rolls on by
itself), so the action depends on the object and on the target. Targets vary continuously over a
sector in front of the object. Effect: object position change (m, 3-D) over the rollout, including a
wait at the end so that a struck object comes to rest.

Reach is a checked property, not a hope: `check(cfg)` refuses a [targets] sector beyond the documented
one (REACH per action, HEADING_LIMIT_DEG), and a box whose push would slip on the fingers; at run time,
before the first rollout, every rollable object's calibration must roll it over the config's whole
distance range at every heading, or the collection stops with a ConfigError naming what it reaches.

A push meets a box flat on its face: the fingers' front face turns parallel to the box face nearest to
square with the push and presses where the line through the box's centre along the push crosses it.
(With the fingers square to the push instead, a box whose face is turned by up to 36° from the push, as
at ±30° headings with the yaw noise, is met at its rear corner; it pivots about that corner on the
fingers until flush and ends 1-3.5 cm off the line, to the outside.)

How hard to strike is not scripted: a stroke is a cosine profile at a fixed peak acceleration
(`strike_accel`, what the arm's 30 Nm elbow sustains), so a longer stroke is a faster one. Before its
first rollout, each worker learns every rollable object's roll distance as a function of the stroke
duration from a few real test strikes in simulation (deterministic, the same in every process) and
inverts it for the target distance.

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
from dataclasses import dataclass

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.camera import render_depth
from affcli.sim.objects import rest_height
from affcli.sim.robots import get_agent
from affcli.sim.scenarios.common import (MATERIAL, MOTION_S, PLACE, POSE, WAIT_S, Bool, Fail, Int, List, Num, Rollout, Str,
                                         Table, camera, check_on_table, noise, object_reach, object_schema, object_start,
                                         optional, place_object, place_xy)
from affcli.sim.contact import CONTACT_EXTRAS
from affcli.sim.scenarios.pushing import MotionRecorder, approach, checked_move, half_extent, hand_quat, recorded_rollout

OUTCOMES = ["missed", "reached"]
ACTIONS = ["push", "strike", "demo"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
EXTRAS = {
    "target": (3,),  # target position of the object's centre (x, y, z), m
    "object_pose": (4,),  # where the object was placed: x, y, z, yaw (rebuild with common.place_object)
    "final_error": (1,),  # horizontal distance of the final object position from the target, m
    "split": (1,),  # 0 train, 1 test: every `holdout_every`-th rollout of an object, and every demo
    **CONTACT_EXTRAS,  # the largest hand-object force (N; 0 for a demo) and table penetration (m)
}
TUPLE_BY = ("rollout",)  # targets are continuous: every rollout is its own affordance tuple
OBJECT_ACTIONS = ("push", "strike")

# The documented reach, which check(cfg) enforces: target distance (m, object centre to target centre)
# per object action, and the heading sector (deg, either side of +x). Inside it, with the shipped
# [motion] and [hand], every target of the documented objects is reached within 3 cm
# (tests/test_move_ranges.py). 30 cm: the hardest calibration stroke (0.42 s, where the elbow's 30 Nm
# saturates) rolls the documented objects 35-44 cm, a margin of 15% or more; and the largest objects
# then come within 5 mm of the table's edge (check_on_table). 30°: a box with its 0.1 rad of yaw noise
# is then pushed up to 35.7° off its face normal, and at 45° it would slip on these fingers
# (tan 45° = 1 > 1.2 x 0.8; STICK_MARGIN). 10 cm for a strike: the gentlest calibration stroke (0.13 s,
# 2 cm long) already rolls a 4 cm sphere 5-6 cm, so nearer targets lie outside its calibration.
REACH = {"push": (0.05, 0.30), "strike": (0.10, 0.30)}
HEADING_LIMIT_DEG = 30.0
# The xArm gripper's finger friction (assets/xarm_gripper.urdf). A box pushed at an angle alpha off its
# face normal rides on the fingers only while tan(alpha) < FINGER_FRICTION * friction (PyBullet
# multiplies the two coefficients); STICK_MARGIN keeps a margin below that edge.
FINGER_FRICTION = 1.2
STICK_MARGIN = 0.9

_calibrations: dict[str, "Calibration"] = {}  # per-process cache of pure functions of the config


# the config's keys (common.COMMON adds scenario, rollouts_per_object, T, image_size, camera): key ->
# (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "agents": List(Str(choices=("xarm7",)), 1, "an xArm 7 experiment"),
    "demos": Bool("true: experimenter pushes, no robot (--demos)"),
    "demos_per_object": Int("[1, 1000000]", "demos per object when demos = true (rollouts_per_object counts robot rollouts)"),
    "place": PLACE,
    "noise": noise(),
    "targets": Table({
        "distance": List(Num("(0, 1]"), 2, "m, [low, high] of the uniform target distance (documented: REACH)", order="<="),
        "heading_deg": List(Num("[-180, 180]"), 2, "deg, [low, high] of the uniform target heading (0 = +x; documented: ±30)",
                            order="<="),
        "holdout_every": Int("[0, 1000000]", "every n-th rollout of each object is split test (0: none)"),
    }),
    "motion": Table({
        "approach": Num(MOTION_S, "s, home -> above the pre-push point"),
        "descend": Num(MOTION_S, "s, down to the push height"),
        "approach_height": Num("(0, 1.5]", "m, TCP height above the pre-push point (above [hand] height)"),
        "standoff": Num("[0, 0.5]", "m, push: gap between the fingers and the object before the push"),
        "push_speed": Num("(0, 5]", "m/s, push: mean speed"),
        "push_min": Num(MOTION_S, "s, push: shortest duration"),
        "strike_accel": Num("(0, 50]", "m/s^2, strike: peak acceleration of the stroke (a stroke of T s is 2 a T^2 / pi^2 m long)"),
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


def stroke_length(m: dict, duration: float) -> float:
    """m a strike of `duration` s travels: a rest-to-rest cosine whose peak acceleration is
    strike_accel (x = L/2 (1 - cos(pi t / T)) peaks at L pi^2 / (2 T^2))."""
    return 2.0 * m["strike_accel"] * duration ** 2 / math.pi ** 2


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): the descent goes down to the push height, a strike reaches the
    object, every target (and the object on it) stays on the table, the target sector lies within the
    documented reach of every object's action, and a pushed box rides on the fingers."""
    m, h, t = cfg["motion"], cfg["hand"], cfg["targets"]
    if h["height"] >= m["approach_height"]:
        raise Fail("[hand]", f"height ({h['height']}) must be below [motion] approach_height ({m['approach_height']}): "
                   "the hand descends to the push")
    shortest = stroke_length(m, m["calibration_strokes"][0])
    if m["strike_gap"] >= shortest:
        raise Fail("[motion]", f"strike_gap ({m['strike_gap']}) must be shorter than the shortest stroke ({shortest:.3g} m: "
                   f"calibration_strokes[0] = {m['calibration_strokes'][0]} s at strike_accel {m['strike_accel']}), "
                   "or that strike never touches the object")
    for o in cfg["objects"]:
        reach = cfg["noise"]["xy"] + t["distance"][1] + object_reach(o)
        check_on_table(cfg, f"[[objects]] {o['name']!r} at its farthest target ([targets] distance)", place_xy(cfg), reach)
    lo, hi = t["heading_deg"]
    if lo < -HEADING_LIMIT_DEG or hi > HEADING_LIMIT_DEG:
        raise Fail("[targets]", f"heading_deg {t['heading_deg']} reaches beyond the documented sector "
                   f"[{-HEADING_LIMIT_DEG:g}, {HEADING_LIMIT_DEG:g}] deg that move's push and strike are checked for")
    for action in sorted({o["action"] for o in cfg["objects"]}):
        r_lo, r_hi = REACH[action]
        d_lo, d_hi = t["distance"]
        if d_lo < r_lo or d_hi > r_hi:
            names = ", ".join(repr(o["name"]) for o in cfg["objects"] if o["action"] == action)
            raise Fail("[targets]", f"distance {t['distance']} reaches beyond the documented reach of a {action} "
                       f"([{r_lo:g}, {r_hi:g}] m; objects {names}): such targets would be missed, not reached")
    for o in cfg["objects"]:
        if o["shape"] == "box" and o["action"] == "push":
            alpha = _face_angle(cfg, o)
            mu = FINGER_FRICTION * o.get("friction", 0.8)
            if math.tan(math.radians(alpha)) > STICK_MARGIN * mu:
                raise Fail(f"[[objects]] {o['name']!r}", f"friction ({o.get('friction', 0.8)}) is too low for the "
                           f"[targets] heading_deg and yaw noise: pushed up to {alpha:.1f} deg off its face normal, the box "
                           f"slips on the fingers unless tan({alpha:.1f} deg) = {math.tan(math.radians(alpha)):.2f} <= "
                           f"{STICK_MARGIN} x {FINGER_FRICTION} x friction")


def _face_angle(cfg: dict, obj: dict) -> float:
    """deg, the largest angle between a push and the box face nearest to square with it, over the
    [targets] heading sector and the box's start yaw (yaw_deg ± its yaw noise)."""
    noise_deg = math.degrees(obj.get("yaw_noise", cfg["noise"]["yaw"]))
    yaw0 = obj.get("yaw_deg", 0.0)
    h_lo, h_hi = cfg["targets"]["heading_deg"]
    if obj.get("face_target", False):  # the box turns with the heading: only its own yaw is left
        h_lo = h_hi = 0.0
    a, b = h_lo - yaw0 - noise_deg, h_hi - yaw0 + noise_deg  # heading relative to the box
    if b - a >= 90.0 or math.floor((b - 45.0) / 90.0) != math.floor((a - 45.0) / 90.0):
        return 45.0  # the interval holds a diagonal (45° + k 90°): the worst case
    off = lambda r: abs(r - 90.0 * round(r / 90.0))
    return max(off(a), off(b))


def plan(cfg: dict) -> list[dict]:
    every = cfg["targets"]["holdout_every"]
    return [
        {"agent": "xarm7", "action": "demo" if cfg["demos"] else o["action"], "object": i, "rep": r,
         "split": 1 if cfg["demos"] or (every and r % every == every - 1) else 0}
        for i, o in enumerate(cfg["objects"])
        for r in range(cfg["demos_per_object"] if cfg["demos"] else cfg["rollouts_per_object"])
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


def _scene(world, cfg: dict, obj: dict, pos, yaw: float, heading: float, distance: float):
    """A fresh world with the object at its start and the target: (body, settled start (3,), depth
    image, push direction (2,), target (3,))."""
    body, start = start_state(world, obj, [*pos, yaw])
    depth = render_depth(world, camera(cfg))
    d = np.array([math.cos(heading), math.sin(heading)])
    return body, start, depth, d, np.array([*(start[:2] + distance * d), start[2]])


def _measured(cfg: dict, item: dict, pose, depth, target, rec, action, measured) -> Rollout:
    """The rollout as recorded: reached when the object ends within reach_tolerance of the target."""
    err = float(np.linalg.norm(rec.position()[:2] - target[:2]))
    return Rollout(
        effect=np.array(rec.effect), action=action, measured=measured, depth=depth,
        outcome=OUTCOMES.index("reached" if err <= cfg["motion"]["reach_tolerance"] else "missed"),
        extras={
            "target": target.astype(np.float32),
            "object_pose": np.asarray(pose, dtype=np.float32),
            "final_error": np.array([err], dtype=np.float32),
            "split": np.array([item["split"]], dtype=np.float32),
            **rec.contact_extras(),
        },
    )


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    obj = cfg["objects"][item["object"]]
    demo = item["action"] == "demo"
    # every rollable object's calibration covers the whole target range, or nothing is collected: a
    # worker checks them all before its first rollout (cached, so only once)
    check_reach(world, cfg, agents, demo)
    pos, yaw, heading, distance = sample_task(cfg, rng, obj)
    # how hard to hit a rollable object: the robot's stroke duration or the experimenter's release
    # speed for this distance (None: a push, which simply goes all the way)
    strength = None
    if obj["action"] == "strike":
        strength = calibration(world, cfg, obj, agents, demo).control(obj, heading, distance)
    # a fresh world: calibration runs may have used it
    body, start, depth, d, target = _scene(world, cfg, obj, pos, yaw, heading, distance)
    if demo:
        rec = experimenter(world, cfg, obj, body, start, d, target, strength)
        action = measured = np.zeros((len(rec.effect), get_agent("xarm7").dof))
    else:
        rec, action, measured = recorded_rollout(
            agents, "xarm7", body, start, lambda agent: robot_move(agent, cfg, item["action"], obj, body, start, d, target, strength))
    return _measured(cfg, item, [*pos, yaw], depth, target, rec, action, measured)


def item_extras(extras: dict) -> dict:
    """The plan item's keys beyond agent, action and object, read back from a stored row's extras."""
    return {"split": int(np.asarray(extras["split"]).ravel()[0])}


def execute(world, cfg: dict, item: dict, rng: np.random.Generator, agents, action: np.ndarray,
            duration: float | None = None) -> Rollout:
    """Play `action` ((T, 8) of the xArm on normalised time, over its `playback_duration`, or `duration`
    s: a timed model's predicted duration) from the
    start state and target of `item` drawn from `rng` (a stored rollout's seed rebuilds both), instead
    of the scripted push or strike; measured as `run` measures."""
    obj = cfg["objects"][item["object"]]
    pos, yaw, heading, distance = sample_task(cfg, rng, obj)
    body, start, depth, d, target = _scene(world, cfg, obj, pos, yaw, heading, distance)
    rec, played, measured = recorded_rollout(agents, "xarm7", body, start,
                                             lambda agent: agent.replay(action, playback_duration(action, cfg) if duration is None else duration))
    return _measured(cfg, item, [*pos, yaw], depth, target, rec, played, measured)


# The arm is at rest once its per-sample joint change stays below this share of its peak. A setting
# of the duration estimator, not of the scenario, so it has no TOML counterpart (its accuracy on the
# recorded robot rollouts: docs/imitation.md, step 5).
REST_FRACTION = 0.25


def playback_duration(q: np.ndarray, cfg: dict) -> float:
    """Duration (s) of a move rollout whose action on normalised time is q (T, 8); `cfg` is the move
    scenario's config (a demo store's manifest `config`, or `load_config("move")`).

    A move rollout ends with the arm at rest for [motion] wait seconds, so D = wait / (1 - t_rest),
    where t_rest is when the arm's per-sample joint change falls below REST_FRACTION of its peak for
    good (interpolated between samples: one sample is 1% of the rollout). The result is bounded by
    the shortest rollout (approach + descend + the shortest action + wait) and by twice the longest
    push, so that a trajectory that never rests cannot ask for an absurd duration."""
    m = cfg["motion"]
    T = len(q)
    step = np.abs(np.diff(q[:, :-1], axis=0)).max(axis=1)  # (T-1,) rad per sample, arm joints
    level = REST_FRACTION * max(float(step.max()), 1e-9)
    moving = np.flatnonzero(step > level)
    k = int(moving[-1]) if len(moving) else 0
    # the change crosses `level` between interval k (above) and k + 1 (below); intervals sit at
    # their midpoints (k + 0.5) / (T - 1)
    nxt = float(step[k + 1]) if k + 1 < len(step) else 0.0
    frac = (float(step[k]) - level) / max(float(step[k]) - nxt, 1e-12)
    t_rest = min((k + 0.5 + min(max(frac, 0.0), 1.0)) / (T - 1), 1.0 - 1e-3)
    fixed = m["approach"] + m["descend"] + m["wait"]
    longest = fixed + (max(cfg["targets"]["distance"]) + m["standoff"]) / m["push_speed"]
    shortest = fixed + min(m["calibration_strokes"])
    return float(min(max(m["wait"] / (1.0 - t_rest), shortest), 2.0 * longest))


def start_state(world, obj: dict, pose) -> tuple[int, np.ndarray]:
    """Reset the world and place `obj` at `pose` (x, y, z, yaw; a stored `object_pose` rebuilds its
    rollout's start exactly); returns (body, the settled position of its centre (3,))."""
    world.reset()
    body = place_object(world, obj, pose)
    return body, np.array(world.p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0])


# -- the robot --------------------------------------------------------------------------------------
def contact_face(p, cid: int, body: int, obj: dict, d) -> tuple[np.ndarray, float]:
    """Where the fingers meet the object for a push along the horizontal unit vector d: (u, t), the
    fingers' front face normal u (horizontal unit vector; the hand's x axis) and the distance t behind
    the object's centre, along d, of the point the fingers press (which lies on the line through the
    centre along d, so that the push neither turns the object nor sends it sideways).

    A box is met flat on the face nearest to square with d: u is that face's inward normal, and the
    fingers press where the line crosses the face (t = half depth / cos(angle)); the box rides on the
    fingers at that angle while friction holds (check: STICK_MARGIN). Any other shape (round, or a
    lying cylinder square to the push) is met square to d at its rearmost point."""
    d = np.asarray(d, dtype=float)
    if obj["shape"] != "box":
        return d, half_extent(p, cid, body, obj, d)
    quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)[1]
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    faces = [(s * R[:2, k] / np.linalg.norm(R[:2, k]), obj["size"][k] / 2.0) for k in (0, 1) for s in (1.0, -1.0)]
    u, half = max(faces, key=lambda f: float(np.dot(f[0], d)))
    return u, half / float(np.dot(u, d))


def robot_move(agent, cfg: dict, action: str, obj: dict, body: int, start, d, target, stroke_time: float | None) -> None:
    """Approach behind the object and push it to the target, or strike it with a stroke of
    `stroke_time` s at the peak acceleration strike_accel (so stroke_length(m, stroke_time) long): the
    fingers start just behind it and carry it along while the cosine profile speeds up (a lying
    cylinder slides while carried: the fingers' friction holds its back); from mid-stroke the hand
    slows down and the object rolls off. Then wait."""
    p, cid = agent.p, agent.world.cid
    m, h = cfg["motion"], cfg["hand"]
    u, behind = contact_face(p, cid, body, obj, d)
    quat = hand_quat(p, "down", math.atan2(u[1], u[0]))
    # the TCP when the fingers' front face touches the object: the pressed point less the reach
    touch = np.asarray(start[:2]) - behind * np.asarray(d) - h["reach"] * u
    if action == "push":
        pre = np.array([*(touch - m["standoff"] * d), h["height"]])
        end = np.array([*(touch + (np.asarray(target[:2]) - np.asarray(start[:2]))), h["height"]])
        duration = max(float(np.linalg.norm(end[:2] - pre[:2])) / m["push_speed"], m["push_min"])
    else:
        pre = np.array([*(touch - m["strike_gap"] * d), h["height"]])
        end = np.array([*(pre[:2] + stroke_length(m, stroke_time) * d), h["height"]])
        duration = stroke_time
    approach(agent, quat, pre, h["closure"], m, f"move {action}")
    checked_move(agent, end, quat, duration, f"move {action}")
    agent.wait(m["wait"])


# -- calibration: how hard to strike or flick -------------------------------------------------------
@dataclass
class Calibration:
    """Roll distances `moved` (headings x controls, m) of test strikes (or flicks) at every control
    value (stroke duration s, or release speed m/s; increasing, and so is the distance) and heading
    (rad). `what` names the control for messages.

    The distances are not interpolated sample by sample but fitted by least squares: a lying
    cylinder's roll-out varies by ~2% from strike to strike, and by up to 9% where PyBullet's
    cylinder-table contact settles into one of two rolling modes (a tilt of 0.05°, decided by a
    change of 0.0002 rad in the start yaw), so a single sample can be 1-2.5 cm off its neighbours. The
    model is a cubic in the square of the control (the roll distance grows about as the release speed
    squared, its kinetic energy, and a stroke at a fixed acceleration releases at a speed growing with
    its duration) whose offset and slope vary quadratically with the heading (PyBullet's rolling
    friction is not quite isotropic): 8 parameters for 35 strikes. Measured on 42 lying-cylinder
    strikes to 22-30 cm: at most 1.9 cm off the target with the fit, 2.9 cm with interpolation."""

    headings: np.ndarray
    controls: np.ndarray
    moved: np.ndarray
    what: str

    def __post_init__(self) -> None:
        # strokes beyond the first one that failed to roll further at some heading are dropped (an arm
        # that saturates would make the inversion ambiguous)
        keep = 1
        while keep < len(self.controls) and np.all(self.moved[:, keep] > self.moved[:, keep - 1]):
            keep += 1
        self.controls, self.moved = self.controls[:keep], self.moved[:, :keep]
        self._scale = float(self.controls[-1]) ** 2
        lo, hi = float(self.headings[0]), float(self.headings[-1])
        self._mid, self._half = (lo + hi) / 2.0, max((hi - lo) / 2.0, 1e-9)
        x_degree = max(1, min(3, keep - 2))  # at least one degree of freedom left to average over
        h_degree = min(2, len(self.headings) - 1)
        self._terms = [(i, j) for i in range(h_degree + 1) for j in range(x_degree + 1) if i == 0 or j < 2]
        h, x = np.meshgrid(self.headings, self.controls ** 2, indexing="ij")
        A = self._basis(h.ravel(), x.ravel())
        self._coef = np.linalg.lstsq(A, self.moved.ravel(), rcond=None)[0]

    def _basis(self, heading, x) -> np.ndarray:
        u = (np.asarray(heading, dtype=float) - self._mid) / self._half
        v = np.asarray(x, dtype=float) / self._scale
        return np.stack([u ** i * v ** j for i, j in self._terms], axis=-1)

    def curve(self, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """(controls, fitted distances) at `heading` on a fine grid of the control's square, cut
        where the fitted distance stops growing."""
        x = np.linspace(float(self.controls[0]) ** 2, self._scale, 400)
        at = self._basis(np.full_like(x, heading), x) @ self._coef
        keep = 1
        while keep < len(at) and at[keep] > at[keep - 1]:
            keep += 1
        return np.sqrt(x[:keep]), at[:keep]

    def reach(self) -> tuple[float, float]:
        """(m, m): the distance range covered at every heading of the calibrated sector."""
        ends = [self.curve(h)[1] for h in np.linspace(self.headings[0], self.headings[-1], 25)]
        return float(max(e[0] for e in ends)), float(min(e[-1] for e in ends))

    def control(self, obj: dict, heading: float, distance: float) -> float:
        """The control value that moves the object `distance` m along `heading`."""
        controls, at = self.curve(heading)
        if not at[0] <= distance <= at[-1]:
            raise ConfigError(f"move: {obj['name']!r} at {distance:.3f} m and {math.degrees(heading):.1f} deg is beyond its "
                              f"{self.what} calibration, which reaches {at[0]:.3f}-{at[-1]:.3f} m at that heading")
        return float(np.interp(distance, at, controls))


def calibration(world, cfg: dict, obj: dict, agents, demo: bool) -> Calibration:
    """The object's strike calibration (robot) or flick calibration (experimenter demos)."""
    if demo:
        def flick(body, start, d, v):
            experimenter(world, cfg, obj, body, start, d, start, v)

        return _calibrated(world, cfg, obj, "flick", cfg["experimenter"]["calibration_speeds"], flick)

    def strike(body, start, d, t):
        robot_move(agents(get_agent("xarm7")), cfg, "strike", obj, body, start, d, start, t)

    return _calibrated(world, cfg, obj, "strike", cfg["motion"]["calibration_strokes"], strike)


def preflight(world, cfg: dict, agents) -> dict:
    """Before a collection touches its store (collect._preflight): the target range is refused here,
    not after an empty store was created. Returns the calibrations the check learnt, which every
    worker process would otherwise learn again (`adopt`)."""
    check_reach(world, cfg, agents, bool(cfg.get("demos")))
    return dict(_calibrations)


def adopt(learnt: dict) -> None:
    """A worker process takes the calibrations its collection's preflight learnt: pure functions of
    the config (`_calibrated`'s key), so the rollouts are the same bit for bit, without each worker
    spending the calibration's strikes again (seconds per rollable object)."""
    _calibrations.update(learnt)


def check_reach(world, cfg: dict, agents, demo: bool) -> None:
    """ConfigError unless every rollable object's calibration rolls it over the whole [targets]
    distance range at every heading of the sector (run before a worker's first rollout: calibrations
    are cached, so this costs nothing after the first call)."""
    lo, hi = cfg["targets"]["distance"]
    for obj in cfg["objects"]:
        if obj["action"] != "strike":
            continue
        cal = calibration(world, cfg, obj, agents, demo)
        r_lo, r_hi = cal.reach()
        if lo < r_lo or hi > r_hi:
            keys = ("[experimenter] calibration_speeds", "m/s") if demo else ("[motion] calibration_strokes", "s")
            raise ConfigError(
                f"move: [targets] distance {cfg['targets']['distance']} is beyond what {obj['name']!r} can be sent: its "
                f"{cal.what} calibration ({keys[0]} {cal.controls[0]:g}-{cal.controls[-1]:g} {keys[1]}) rolls it "
                f"{r_lo:.3f}-{r_hi:.3f} m over heading_deg {cfg['targets']['heading_deg']}; narrow [targets] distance "
                f"or widen {keys[0]}")


def _calibrated(world, cfg: dict, obj: dict, kind: str, controls, trial) -> Calibration:
    """Learnt once per process from `trial(body, start, d, control)` at `calibration_headings`
    headings spread over the target sector, from the nominal place without noise, for increasing
    control values until one rolls the object past the farthest target (by 10%, at least 3 cm) at every
    heading: harder strikes are not needed (and a sphere struck that hard would roll off the table).
    Per heading because PyBullet's rolling friction is not quite isotropic: a lying cylinder struck the
    same way rolled up to 15% further at 15° than at 0° with rolling friction 0.0015. The key is what
    the trials depend on: the object's physics (not its name), the motion settings and the sector."""
    physics = {k: v for k, v in obj.items() if k not in ("name", "split")}
    key = json.dumps([kind, physics, cfg["targets"]["heading_deg"], cfg["targets"]["distance"][1],
                      {k: cfg[k] for k in ("place", "motion", "hand", "experimenter")}], sort_keys=True)
    if key not in _calibrations:
        lo, hi = (math.radians(v) for v in cfg["targets"]["heading_deg"])
        headings = np.unique(np.linspace(lo, hi, cfg["motion"]["calibration_headings"]))  # one for a single heading
        far = cfg["targets"]["distance"][1]
        enough = far + max(0.03, 0.1 * far)
        columns = []
        for c in controls:
            column = []
            for h in headings:
                yaw = h if obj.get("face_target", False) else 0.0
                body, start = start_state(world, obj, [*cfg["place"]["xy"], rest_height(obj), yaw])
                trial(body, start, np.array([math.cos(h), math.sin(h)]), float(c))
                end = np.array(world.p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0])
                column.append(float(np.linalg.norm(end[:2] - start[:2])))
            columns.append(column)
            if min(column) > enough:
                break
        n = len(columns)
        _calibrations[key] = Calibration(headings, np.asarray(controls[:n], dtype=float), np.array(columns).T, kind)
    return _calibrations[key]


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
