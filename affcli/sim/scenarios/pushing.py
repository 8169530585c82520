"""Pushing an object across the table with a hand (shared by `roll` and `move`): hand orientations,
the stroke (ready pose, approach, descent, push), and a recorder of the object's motion and of its
last contact with the hand. Everything here is real physics: the hand is position-controlled and the
object moves only through contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.contact import CONTACT_EXTRAS, ContactMonitor, watch
from affcli.sim.objects import extent_along
from affcli.sim.robots import down_quat, get_agent

POSES = ("down", "palm")
IK_TOLERANCE = 0.01  # m: a goal the arm misses by more would record a wrong action silently


def heading_of(d) -> float:
    return math.atan2(d[1], d[0])


def hand_quat(p, pose: str, heading: float) -> tuple[float, ...]:
    """Hand orientation for a push along `heading` (rad about the vertical, 0 = +x)."""
    if pose == "down":  # approach axis straight down, hand x along the heading
        return down_quat(p, heading)
    # palm: approach axis (hand z) along the push and hand y up, so that the open fingers lie flat
    # across the push, level with the table. The 120° turn about (1, 1, 1) maps the hand's x, y, z onto
    # world y, z, x (approach along +x); the heading then turns it about the vertical.
    level = p.getQuaternionFromAxisAngle([1.0, 1.0, 1.0], 2.0 * math.pi / 3.0)
    return p.multiplyTransforms([0, 0, 0], p.getQuaternionFromEuler([0, 0, heading]), [0, 0, 0], level)[1]


def tilted(p, quat, heading: float, tilt: float) -> tuple[float, ...]:
    """The hand orientation `quat` leaned by `tilt` (rad) about the horizontal axis across a push along
    `heading` (rad): positive brings what hangs below the TCP (a down hand's fingertips) forward, so
    that it leads the parts of the hand above it into the object."""
    if tilt == 0.0:
        return tuple(quat)
    left = [-math.sin(heading), math.cos(heading), 0.0]  # turning by -tilt about it swings the lower end forward
    return p.multiplyTransforms([0, 0, 0], p.getQuaternionFromAxisAngle(left, -tilt), [0, 0, 0], quat)[1]


def half_extent(p, cid: int, body: int, obj: dict, d) -> float:
    """How far the object reaches from its centre along the horizontal unit vector d, as it rests now."""
    quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)[1]
    return extent_along(p, obj, quat, [d[0], d[1], 0.0])


def half_length(p, cid: int, body: int, obj: dict) -> float:
    """How far the object reaches from its centre along its longest lying body axis, as it rests now:
    half a lying cylinder's length, half a box's longer side, a round object's radius. A flat hand that
    meets an object off-square turns it until it lies along the hand, so this (not its extent across
    the push at the start) is how far along the hand it comes to reach. Measured along the axis itself,
    not its horizontal projection: a cylinder settles with its axis a hair off level, and the support
    function along the projection would add a fraction of its radius."""
    quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)[1]
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    return max((extent_along(p, obj, quat, axis) for axis in R.T if abs(axis[2]) < 0.5), default=0.0)


def centre_height(p, cid: int, body: int) -> float:
    """Height of the object's centre as it rests now (m): the middle of its bounding box in z, which is
    what a depth image (half the top height of an object on the table) or a pose estimate gives. Taken
    from the scene, not from the object's description, so that a push aims at the object that is there."""
    lo, hi = p.getAABB(body, physicsClientId=cid)
    return 0.5 * (lo[2] + hi[2])


def push_height(centre: float, contact: float, lowest: float, clearance: float) -> float:
    """TCP height (m) that brings the hand's pushing point (`contact`, m above the TCP) level with the
    object's centre, unless that would take the hand's lowest point (`lowest`, m above the TCP) closer
    than `clearance` to the table: then the hand stays just above the table and meets the object's
    centre with a higher part of its pushing surface."""
    return max(centre - contact, clearance - lowest)


@dataclass
class MotionRecorder:
    """Tick hook: the object's displacement from `start` (the effect) and where it was when it last
    touched the agent (motion after that is the object's own: rolling or sliding out)."""

    p: object
    cid: int
    body: int
    start: np.ndarray
    agent_body: int | None = None
    effect: list[np.ndarray] = field(default_factory=list)
    last_contact: np.ndarray | None = None
    contact: ContactMonitor | None = None  # how hard the hand touched the object (None: no hand)

    def contact_extras(self) -> dict[str, np.ndarray]:
        """The rollout's contact extras (contact.CONTACT_EXTRAS); zeros when no hand touched it."""
        if self.contact is None:
            return {k: np.zeros(shape, np.float32) for k, shape in CONTACT_EXTRAS.items()}
        return self.contact.extras()

    def position(self) -> np.ndarray:
        return np.array(self.p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)[0])

    def __call__(self) -> None:
        now = self.position()
        self.effect.append(now - self.start)
        if self.agent_body is not None and self._touching():
            self.last_contact = now

    def _touching(self) -> bool:
        if self.contact is not None:  # it has just read the contacts of this physics step
            return self.contact.touching
        return bool(self.p.getContactPoints(self.agent_body, self.body, physicsClientId=self.cid))

    def travel_after_contact(self) -> float:
        """Horizontal distance from the last contact to now (m); all of the motion if never touched."""
        ref = self.start if self.last_contact is None else self.last_contact
        return float(np.linalg.norm(self.position()[:2] - ref[:2]))


def recorded_rollout(agents, name: str, body: int, start, drive, hooks=()) -> tuple[MotionRecorder, np.ndarray, np.ndarray]:
    """Load agent `name` (through the `agents` loader), record the object's motion at every control tick
    while `drive(agent)` moves the arm, and return (recorder, commanded action, measured action), each
    action (n, dof): joints + closure per tick. One function for a scripted rollout (roll, move) and for executing a
    generated action (imitate), so that both are measured the same way. `hooks`: further tick hooks
    (run after the recorder), e.g. a pose trace for a video."""
    agent = agents(get_agent(name))
    rec = MotionRecorder(agent.p, agent.world.cid, body, np.asarray(start, dtype=float), agent.body)
    rec.contact = watch(agent, body)
    agent.tick_hooks.extend([rec, *hooks])
    drive(agent)
    return (rec, *agent.recorded_actions())


def checked_move(agent, goal, quat, duration: float, what: str, **kw) -> None:
    err = agent.move_to(goal, quat, duration, **kw)
    if err > IK_TOLERANCE:
        raise ConfigError(f"{agent.spec.name} cannot reach {np.round(goal, 3).tolist()} for {what} "
                          f"(IK error {err:.3f} m); change the scenario's hand pose or object placement")


def approach(agent, quat, pre, closure: float, m: dict, what: str, ready=None) -> None:
    """From home (via the joint-space `ready` pose if given) to above `pre`, then down to it."""
    if ready is not None:
        agent.run(np.array([agent.q_plan, ready]), closure, m["ready"])
    checked_move(agent, [pre[0], pre[1], m["approach_height"]], quat, m["approach"], what, closure_to=closure)
    checked_move(agent, pre, quat, m["descend"], what)
