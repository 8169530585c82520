"""Scenario `grasp` (paper §IV-B): top-down grasp and lift; the outcome is measured from the object's
height after the lift, never assumed. Effect: object position change (m, 3-D) over the rollout."""

from __future__ import annotations

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.camera import render_depth
from affcli.sim.objects import create_object
from affcli.sim.robots import down_quat, get_agent
from affcli.sim.scenarios.common import Rollout, camera, object_start

OUTCOMES = ["not_lifted", "lifted"]
ACTIONS = ["grasp"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
EXTRAS = {"object_pose": (4,)}  # object start (x, y, z, yaw)


def check(cfg: dict) -> None:
    for key in ("noise", "motion", "agent_params"):
        if key not in cfg:
            raise ConfigError(f"grasp config lacks [{key}]")
    for a in cfg["agents"]:
        if "tcp_height" not in cfg["agent_params"].get(a, {}):
            raise ConfigError(f"grasp config lacks [agent_params.{a}] tcp_height")
    for o in cfg["objects"]:
        if o["shape"] != "box":
            raise ConfigError(f"grasp objects are cuboids; {o['name']!r} is a {o['shape']}")


def plan(cfg: dict) -> list[dict]:
    return [
        {"agent": a, "action": "grasp", "object": i, "rep": r}
        for a in cfg["agents"]
        for i in range(len(cfg["objects"]))
        for r in range(cfg["rollouts_per_object"])
    ]


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    from affcli.sim.control import Agent

    p = world.p
    obj = cfg["objects"][item["object"]]
    m = cfg["motion"]
    pos, yaw = object_start(cfg, rng, obj)
    body = create_object(world, obj, pos, p.getQuaternionFromEuler([0, 0, yaw]))
    world.step(24)  # let contacts settle before the picture
    depth = render_depth(world, camera(cfg))
    start = np.array(p.getBasePositionAndOrientation(body)[0])

    agent: Agent = agents(get_agent(item["agent"]))
    effect: list[np.ndarray] = []
    agent.tick_hooks.append(lambda: effect.append(np.array(p.getBasePositionAndOrientation(body)[0]) - start))

    top = obj["size"][2]
    quat = down_quat(p, yaw)  # fingers aligned with the object's faces
    above = [start[0], start[1], top + m["clearance"]]
    grasp = [start[0], start[1], cfg["agent_params"][item["agent"]]["tcp_height"]]
    agent.move_to(above, quat, m["approach"], closure_to=0.0)
    agent.move_to(grasp, quat, m["descend"])
    agent.grip(1.0, m["close"])
    agent.move_to([grasp[0], grasp[1], grasp[2] + m["lift_height"]], quat, m["lift"])
    agent.wait(m["hold"])

    rise = float(p.getBasePositionAndOrientation(body)[0][2] - start[2])
    held = len(agent.pad_contacts(body)) >= 2
    outcome = OUTCOMES.index("lifted") if (rise > m["lifted_threshold"] and held) else OUTCOMES.index("not_lifted")
    return Rollout(
        effect=np.array(effect), action=np.array(agent.recording), depth=depth, outcome=outcome,
        extras={"object_pose": np.array([start[0], start[1], start[2], yaw], dtype=np.float32)},
    )
