"""Scenario `grasp` (paper §IV-B): top-down grasp and lift; the outcome is measured from the object's
height after the lift, never assumed. Effect: object position change (m, 3-D) over the rollout."""

from __future__ import annotations

import numpy as np

from affcli.sim.camera import render_depth
from affcli.sim.contact import CONTACT_EXTRAS, watch
from affcli.sim.objects import create_object
from affcli.sim.robots import down_quat, get_agent
from affcli.sim.scenarios.common import (AGENT_NAMES, MATERIAL, MOTION_S, WAIT_S, Fail, List, Num, Rollout, Str, Table,
                                         Tables, camera, noise, object_schema, object_start, object_top, optional)

OUTCOMES = ["not_lifted", "lifted"]
SHAPES = ("box", "cylinder", "cross")  # upright cylinders; the cross is the non-convex one
ACTIONS = ["grasp"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
EXTRAS = {"object_pose": (4,), **CONTACT_EXTRAS}  # object start (x, y, z, yaw); contact forces
# an executed action's guard watches the hand while its commanded closure is below this (open): once
# the fingers close they squeeze the object on purpose (on the T-point action the closing ramp starts
# one sample, about 1 % of the rollout, before the fingers move)
OPEN = 0.05


# the config's keys (common.COMMON adds scenario, agents, rollouts_per_object, T, image_size, camera):
# key -> (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "noise": noise(),
    "motion": Table({
        "approach": Num(MOTION_S, "s, home -> above the object"),
        "descend": Num(MOTION_S, "s, down to guard_margin above the object's top"),
        "guarded_speed": Num("(0, 1]", "m/s, constant speed of the guarded last part of the descent"),
        "guard_margin": Num("[0, 0.2]", "m, half-height of the band about the object's top crossed at guarded_speed"),
        "grasp_descend": Num(MOTION_S, "s, from below that band down to the grasp height (still guarded)"),
        "back_off": Num("[0, 0.2]", "m, how far the hand rises when the guard stops it (then closes, then lifts)"),
        "settle": Num(MOTION_S, "s, after the descent: the back-off of a stopped hand (the plan holds still)"),
        "close": Num(MOTION_S, "s, closing the hand"),
        "lift": Num(MOTION_S, "s, lifting"),
        "hold": Num(WAIT_S, "s, holding still after the lift"),
        "clearance": Num("(0, 1]", "m, pre-grasp TCP height above the object's top"),
        "lift_height": Num("(0, 1]", "m, how far the TCP rises after closing"),
        "lifted_threshold": Num("(0, 1]", "m, object rise that counts as lifted (< lift_height)"),
        "guard_force": Num("(0, 200]", "N, hand-object force that stops the descent (a hand landing on the object's top)"),
    }),
    "pads": Table({
        "contact_stiffness": Num("(0, 1e9]", "N/m, the finger pads' contact stiffness (rubber)"),
        "contact_damping": Num("(0, 1e9]", "N s/m"),
    }),
    "agent_params": Tables(Table({
        "tcp_height": Num("[-0.05, 0.5]", "m, lowest TCP height above the table when closing (below every object's top)"),
        "grasp_depth": Num("(0, 0.5]", "m, how far below the object's top the TCP closes at most (the fingers' reach: "
                           "deeper, the palm or the finger bases meet a tall object)"),
    }), AGENT_NAMES, "one [agent_params.NAME] per agent"),
    "objects": object_schema(SHAPES, MATERIAL + ("yaw_noise",), graspable=optional(List(
        Str(choices=AGENT_NAMES, noun="agent"), doc="agents expected to lift it (documentation and tests)", unique=True))),
}


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): every agent has its grasp height, below every object's top (a
    hand closing above an object grasps air), and a lift that can reach the lifted threshold."""
    m = cfg["motion"]
    if m["lifted_threshold"] >= m["lift_height"]:
        raise Fail("[motion]", f"lifted_threshold ({m['lifted_threshold']}) must be below lift_height ({m['lift_height']}), "
                   "or no grasp counts as lifted")
    for a in cfg["agents"]:
        if a not in cfg["agent_params"]:
            raise Fail("", f"lacks [agent_params.{a}] tcp_height")
        h = cfg["agent_params"][a]["tcp_height"]
        for o in cfg["objects"]:
            if h >= object_top(o):
                raise Fail(f"[agent_params.{a}]", f"tcp_height ({h}) must be below the top of [[objects]] {o['name']!r} "
                           f"({object_top(o)} m): the hand would close above it")


def plan(cfg: dict) -> list[dict]:
    return [
        {"agent": a, "action": "grasp", "object": i, "rep": r}
        for a in cfg["agents"]
        for i in range(len(cfg["objects"]))
        for r in range(cfg["rollouts_per_object"])
    ]


class _Scene:
    """A grasp rollout's start state, its agent with the sensors and pads, and its plan: shared by the
    scripted rollout (`run`) and by an executed action (`execute`), so both are set up and measured alike."""

    def __init__(self, world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> None:
        from affcli.sim.control import Agent

        p = self.p = world.p
        obj = cfg["objects"][item["object"]]
        self.m = m = cfg["motion"]
        pos, self.yaw = object_start(cfg, rng, obj)
        self.body = create_object(world, obj, pos, p.getQuaternionFromEuler([0, 0, self.yaw]))
        world.step(24)  # let contacts settle before the picture
        self.depth = render_depth(world, camera(cfg))
        self.start = np.array(p.getBasePositionAndOrientation(self.body)[0])

        self.agent: Agent = agents(get_agent(item["agent"]))
        self.contact = watch(self.agent, self.body)
        # rubber fingertip pads: a compliant contact, as on the real hands (a rigid one turns a
        # fingertip landing at guarded speed into a one-step impulse that no real sensor reads)
        pads = cfg["pads"]
        for link in self.agent.pad_links:
            p.changeDynamics(self.agent.body, link, contactStiffness=pads["contact_stiffness"],
                             contactDamping=pads["contact_damping"], physicsClientId=world.cid)
        self.effect: list[np.ndarray] = []
        self.agent.tick_hooks.append(lambda: self.effect.append(np.array(p.getBasePositionAndOrientation(self.body)[0]) - self.start))

        top = float(p.getAABB(self.body)[1][2])  # the object's top as the scene shows it (a depth camera would)
        self.quat = down_quat(p, self.yaw)  # fingers aligned with the object's faces
        self.above = [self.start[0], self.start[1], top + m["clearance"]]
        ap = cfg["agent_params"][item["agent"]]
        self.grasp = [self.start[0], self.start[1], max(ap["tcp_height"], top - ap["grasp_depth"])]  # as deep as the fingers reach
        self.band = [top + m["guard_margin"], max(top - m["guard_margin"], self.grasp[2])]  # where the top may be met

    @property
    def duration(self) -> float:
        """s, the whole scripted plan (its time base): approach, descent, the guarded band at
        guarded_speed, the grasp descent, settle, close, lift and hold."""
        m = self.m
        return (m["approach"] + m["descend"] + (self.band[0] - self.band[1]) / m["guarded_speed"] + m["grasp_descend"]
                + m["settle"] + m["close"] + m["lift"] + m["hold"])

    def guard(self, _agent) -> bool:
        """The guarded move's stop: the hand pressing on the object harder than guard_force."""
        return self.contact.force_now() > self.m["guard_force"]

    def measured(self) -> Rollout:
        """The rollout as recorded: lifted when the object rose past lifted_threshold, held by two pads."""
        p, m = self.p, self.m
        rise = float(p.getBasePositionAndOrientation(self.body)[0][2] - self.start[2])
        held = len(self.agent.pad_contacts(self.body)) >= 2
        outcome = OUTCOMES.index("lifted") if (rise > m["lifted_threshold"] and held) else OUTCOMES.index("not_lifted")
        commanded, measured = self.agent.recorded_actions()
        return Rollout(
            effect=np.array(self.effect), action=commanded, measured=measured, depth=self.depth, outcome=outcome,
            extras={"object_pose": np.array([*self.start, self.yaw], dtype=np.float32), **self.contact.extras()},
        )


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    sc = _Scene(world, cfg, item, rng, agents)
    agent, m, quat, grasp, band = sc.agent, sc.m, sc.quat, sc.grasp, sc.band
    agent.move_to(sc.above, quat, m["approach"], closure_to=0.0)
    agent.move_to([*grasp[:2], band[0]], quat, m["descend"])
    # the guarded part: fingers that land on the top of an object wider than the hand opens stop
    # there at guard_force, as a real arm's force-limited move does, instead of pressing it into the
    # table; the grasp then closes where the hand stopped (on nothing) and the lift follows. The band
    # about the top is crossed slowly, at constant speed: the impact of a rigid fingertip grows with speed
    tripped = []
    trip = lambda a: sc.guard(a) and not tripped.append(True)  # noqa: E731
    agent.move_to([*grasp[:2], band[1]], quat, (band[0] - band[1]) / m["guarded_speed"], n_way=10, smooth=False, guard=trip)
    # the same plan whether or not the hand was stopped (the commanded action is the motion asked
    # for; the guard and the back-off are the controller's reflexes, which the measured action shows)
    agent.move_to(grasp, quat, m["grasp_descend"], guard=(lambda _: True) if tripped else trip)
    # stopped above the grasp height: back off, so that the hand closes on nothing (not pinching the top)
    agent.retreat([0.0, 0.0, m["back_off"] if tripped else 0.0], m["settle"])
    agent.grip(1.0, m["close"])  # fingers close to contact, then squeeze with the motor's bounded force
    agent.move_to([grasp[0], grasp[1], grasp[2] + m["lift_height"]], quat, m["lift"])
    agent.wait(m["hold"])
    return sc.measured()


def execute(world, cfg: dict, item: dict, rng: np.random.Generator, agents, action: np.ndarray,
            duration: float | None = None) -> Rollout:
    """Play `action` ((T, dof) of item's agent on normalised time, over the scripted plan's duration
    for this object and agent, or `duration` s: a timed model's predicted duration) from the start
    state of `item` drawn from `rng` (a stored rollout's seed rebuilds it), instead of the scripted
    grasp; measured as `run` measures. Guarded like the script: while the commanded hand is still
    open (closure below OPEN), a press on the object above guard_force stops the arm where it is for
    the rest of the action (a protective stop; the hand still closes as commanded), so a generated
    grasp cannot press an object into the table either."""
    sc = _Scene(world, cfg, item, rng, agents)
    sc.agent.replay(action, sc.duration if duration is None else duration, guard=lambda a: a.closure_cmd < OPEN and sc.guard(a))
    return sc.measured()
