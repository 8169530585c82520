"""Scenario `grasp` (paper §IV-B): top-down grasp and lift; the outcome is measured from the object's
height after the lift, never assumed. Effect: object position change (m, 3-D) over the rollout."""

from __future__ import annotations

import numpy as np

from affcli.sim.camera import render_depth
from affcli.sim.objects import create_object
from affcli.sim.robots import down_quat, get_agent
from affcli.sim.scenarios.common import (AGENT_NAMES, MATERIAL, MOTION_S, WAIT_S, Fail, List, Num, Rollout, Str, Table,
                                         Tables, camera, noise, object_schema, object_start, optional)

OUTCOMES = ["not_lifted", "lifted"]
ACTIONS = ["grasp"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
EXTRAS = {"object_pose": (4,)}  # object start (x, y, z, yaw)


# the config's keys (common.COMMON adds scenario, agents, rollouts_per_object, T, image_size, camera):
# key -> (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "noise": noise(),
    "motion": Table({
        "approach": Num(MOTION_S, "s, home -> above the object"),
        "descend": Num(MOTION_S, "s, down to the grasp height"),
        "close": Num(MOTION_S, "s, closing the hand"),
        "lift": Num(MOTION_S, "s, lifting"),
        "hold": Num(WAIT_S, "s, holding still after the lift"),
        "clearance": Num("(0, 1]", "m, pre-grasp TCP height above the object's top"),
        "lift_height": Num("(0, 1]", "m, how far the TCP rises after closing"),
        "lifted_threshold": Num("(0, 1]", "m, object rise that counts as lifted (< lift_height)"),
    }),
    "agent_params": Tables(Table({
        "tcp_height": Num("[-0.05, 0.5]", "m, TCP height above the table when closing (below every object's top)"),
    }), AGENT_NAMES, "one [agent_params.NAME] per agent"),
    "objects": object_schema(("box",), MATERIAL + ("yaw_noise",), graspable=optional(List(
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
            if h >= o["size"][2]:
                raise Fail(f"[agent_params.{a}]", f"tcp_height ({h}) must be below the top of [[objects]] {o['name']!r} "
                           f"({o['size'][2]} m): the hand would close above it")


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
