"""Scenario `insert` (paper §IV-A): the UR10 lowers a held square rod onto a plate with a square
opening, with a guarded stop on the wrist force. Effect: wrist force (N, 3-D, world frame)."""

from __future__ import annotations

import numpy as np

from affcli.sim.camera import render_depth
from affcli.sim.contact import CONTACT_EXTRAS, watch
from affcli.sim.objects import create_object
from affcli.sim.robots import down_quat, get_agent, with_tool
from affcli.sim.scenarios.common import (MOTION_S, WAIT_S, Bool, Fail, List, Num, Rollout, Str, Table, camera, noise,
                                         object_schema, optional)
from affcli.sim.urdf import ExtraLink

OUTCOMES = ["not_inserted", "inserted"]
ACTIONS = ["insert"]
EFFECT = {"name": "wrist_force", "units": "N", "dim": 3}
EXTRAS = {"object_pose": (4,), "tip_depth": (1,), **CONTACT_EXTRAS}  # plate (x, y, z, yaw); lowest rod tip height (m); contact


# the config's keys (common.COMMON adds scenario, rollouts_per_object, T, image_size, camera): key ->
# (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "agents": List(Str(choices=("ur10",)), 1, "a UR10 experiment: the UR10 holds the rod"),
    "rod": Table({
        "side": Num("(0, 0.2]", "m, square cross-section"),
        "length": Num("(0, 1]", "m, from the palm's mounting face (> [motion] inserted_depth)"),
        "mass": Num("(0, 20]", "kg (the UR10's payload is 10 kg)"),
        "contact_stiffness": Num("(0, 1e9]", "N/m at the rod's contacts"),
        "contact_damping": Num("(0, 1e8]", "N s/m"),
    }),
    "noise": noise(aim=Num("[0, 0.05]", "m, robot aiming error (uniform in ±aim)")),
    "motion": Table({
        "approach": Num(MOTION_S, "s, to the start of the descent"),
        "descend": Num(MOTION_S, "s, constant-duration descent"),
        "hold": Num(WAIT_S, "s, after the descent"),
        "start_height": Num("(0, 1]", "m, rod tip above the table at the descent's start (above every plate's top)"),
        "end_height": Num("[-0.1, 1]", "m, commanded tip height at the end (< start_height, below plate top - inserted_depth)"),
        "force_limit": Num("(0, 1000]", "N, guarded stop"),
        "inserted_depth": Num("(0, 1]", "m, tip below the plate's top that counts as inserted (< every plate's depth)"),
    }),
    "objects": object_schema(("plate",), ("friction", "color"),
                             insertable=optional(Bool("expected class (documentation and tests)"))),
}


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): the descent starts above every plate and goes down far enough
    that an insertion can be told from a stop on the plate's top."""
    m, rod = cfg["motion"], cfg["rod"]
    if m["end_height"] >= m["start_height"]:
        raise Fail("[motion]", f"end_height ({m['end_height']}) must be below start_height ({m['start_height']}): the rod descends")
    if rod["length"] <= m["inserted_depth"]:
        raise Fail("[rod]", f"length ({rod['length']}) must exceed [motion] inserted_depth ({m['inserted_depth']})")
    for o in cfg["objects"]:
        where, top = f"[[objects]] {o['name']!r}", o["depth"]
        if top >= m["start_height"]:
            raise Fail(where, f"depth ({top}) must be below [motion] start_height ({m['start_height']}): the rod starts above the plate")
        if m["inserted_depth"] >= top:
            raise Fail(where, f"depth ({top}) must exceed [motion] inserted_depth ({m['inserted_depth']}), or nothing counts as inserted")
        if m["end_height"] >= top - m["inserted_depth"]:
            raise Fail("[motion]", f"end_height ({m['end_height']}) must be below {o['name']!r}'s top minus inserted_depth "
                       f"({top - m['inserted_depth']:.4g} m), or the descent can never insert")


def plan(cfg: dict) -> list[dict]:
    return [
        {"agent": "ur10", "action": "insert", "object": i, "rep": r}
        for i in range(len(cfg["objects"]))
        for r in range(cfg["rollouts_per_object"])
    ]


def rod_agent(cfg: dict):
    rod = cfg["rod"]
    spec = get_agent("ur10")
    # the rod hangs from the palm along the approach axis, its far end is the tip
    link = ExtraLink("rod", "bh_palm", (rod["side"], rod["side"], rod["length"]), xyz=(0.0, 0.0, rod["length"] / 2.0), mass=rod["mass"])
    return with_tool(spec, link)


class _Scene:
    """An insert rollout's start state: the plate, the picture, the UR10 holding the rod at home with
    its wrist force/torque sensor and compliant contacts. Shared by the scripted rollout (`run`) and
    an executed action (`execute`), so that both are set up, guarded and measured alike."""

    def __init__(self, world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> None:
        p = self.p = world.p
        self.world, self.cfg = world, cfg
        obj = cfg["objects"][item["object"]]
        self.m, n, self.rod = cfg["motion"], cfg["noise"], cfg["rod"]
        rod = self.rod
        self.xy = xy = rng.uniform(-n["xy"], n["xy"], size=2)
        self.yaw = float(rng.uniform(-n["yaw"], n["yaw"]))
        plate = create_object(world, obj, [xy[0], xy[1], 0.0])
        self.plate_top = obj["depth"]
        self.depth = render_depth(world, camera(cfg))

        self.agent = agent = agents(rod_agent(cfg))
        self.contact = watch(agent, plate)
        self.palm_joint = agent.joints["affcli_mount_0"].index  # tool0 -> hand: where the wrist F/T sensor sits
        p.enableJointForceTorqueSensor(agent.body, self.palm_joint, True, physicsClientId=world.cid)
        self.rod_link = agent.links["rod"]
        # a compliant contact (the rod's rubber tip and the wrist's own give): with a rigid contact one
        # 4 ms physics step at descent speed already reads as a 300 N impulse, which no real guarded move sees
        soft = dict(contactStiffness=rod["contact_stiffness"], contactDamping=rod["contact_damping"], physicsClientId=world.cid)
        p.changeDynamics(agent.body, self.rod_link, **soft)
        for link in range(-1, p.getNumJoints(plate, physicsClientId=world.cid)):
            p.changeDynamics(plate, link, **soft)
        self.quat = down_quat(p, self.yaw)
        self.aim = rng.uniform(-n["aim"], n["aim"], size=2)
        agent.reset_pose(agent.spec.home, 1.0)  # fingers closed around the rod
        world.step(1)
        self.offset = agent.tcp_pose()[0][2] - self.tip_height()  # tcp height above the tip
        self.goal_xy = [xy[0] + self.aim[0], xy[1] + self.aim[1]]
        self.effect: list[np.ndarray] = []
        self.acc: list[np.ndarray] = []
        self.lowest = np.inf

    def tip_height(self) -> float:
        st = self.p.getLinkState(self.agent.body, self.rod_link, computeForwardKinematics=True, physicsClientId=self.world.cid)
        return float(st[4][2] - self.rod["length"] / 2.0)  # rod hangs straight down

    def wrist_force(self) -> np.ndarray:
        p, agent = self.p, self.agent
        f_local = np.array(p.getJointState(agent.body, self.palm_joint, physicsClientId=self.world.cid)[2][:3])
        orn = p.getLinkState(agent.body, agent.links["bh_palm"], physicsClientId=self.world.cid)[5]
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return R @ f_local

    def start_recording(self) -> None:
        """From here on the action and the effect are recorded (the descent: what the force responds
        to): a real F/T sensor is zeroed first, and it reports the mean over each control period
        (reading only the last physics step would alias single-step contact impulses into the signal)."""
        tare = self.tare = self.wrist_force()
        self.agent.substep_hooks.append(lambda: self.acc.append(self.wrist_force()))

        def read_sensor() -> None:
            self.effect.append(np.mean(self.acc, axis=0) - tare)
            self.acc.clear()

        self.agent.tick_hooks.append(read_sensor)
        self.agent.clear_recording()

    def guard(self, _agent) -> bool:
        """The guarded descent's stop (the wrist force above force_limit); tracks the rod's lowest tip."""
        self.lowest = min(self.lowest, self.tip_height())
        return bool(np.linalg.norm(self.acc[-1] - self.tare) > self.m["force_limit"])

    def measured(self) -> Rollout:
        """The rollout as recorded: inserted when the tip went inserted_depth below the plate's top."""
        inserted = self.lowest < self.plate_top - self.m["inserted_depth"]
        commanded, measured = self.agent.recorded_actions()
        return Rollout(
            effect=np.array(self.effect), action=commanded, measured=measured, depth=self.depth,
            outcome=OUTCOMES.index("inserted" if inserted else "not_inserted"),
            extras={"object_pose": np.array([self.xy[0], self.xy[1], 0.0, self.yaw]), "tip_depth": np.array([self.lowest]),
                    **self.contact.extras()},
        )


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    sc = _Scene(world, cfg, item, rng, agents)
    m = sc.m
    sc.agent.move_to([*sc.goal_xy, m["start_height"] + sc.offset], sc.quat, m["approach"])
    sc.start_recording()
    sc.agent.move_to([*sc.goal_xy, m["end_height"] + sc.offset], sc.quat, m["descend"], n_way=40, guard=sc.guard, smooth=False)
    sc.agent.wait(m["hold"])
    return sc.measured()


def execute(world, cfg: dict, item: dict, rng: np.random.Generator, agents, action: np.ndarray,
            duration: float | None = None) -> Rollout:
    """Play `action` ((T, dof) of the UR10 on normalised time: the descent and the hold, as recorded)
    from the start state of `item` drawn from `rng` (a stored rollout's seed rebuilds it): the arm
    first goes in joint space to the action's first sample over [motion] approach s (the approach is
    not part of the recorded action), then plays it over descend + hold s (or `duration` s: a timed
    model's predicted duration) with the script's force guard; measured as `run` measures."""
    sc = _Scene(world, cfg, item, rng, agents)
    m, agent = sc.m, sc.agent
    # rest to rest (a cosine profile), as the scripted approach: the sensor is zeroed at its end, and
    # an arm still lagging behind a constant-speed joint move would zero it off by ~10 N
    s = (1.0 - np.cos(np.linspace(0.0, np.pi, 20)))[:, None] / 2.0
    q0, q1 = np.asarray(agent.q_plan, dtype=float), np.asarray(action[0, :-1], dtype=float)
    agent.run(q0 + s * (q1 - q0), None, m["approach"])
    sc.start_recording()
    agent.replay(action, m["descend"] + m["hold"] if duration is None else duration, guard=sc.guard)
    return sc.measured()
