"""Scenario `roll` (paper §IV-C): push an object left, right or straight and watch whether it keeps
moving after the hand stops. Rolling comes from the contacts alone (the object's rolling friction is
a material parameter); the outcome is measured from how far the object travels after its last contact
with the hand. Effect: object position change (m, 3-D) over the whole rollout, including a fixed wait
after the push so that rolling shows in it.

Actions are data (`[actions.NAME]` in roll.toml): which agent, the hand pose (`down`: approach axis
vertical, pushing with the closed fingers; `palm`: approach axis along the push, pushing with the palm
face), the gripper closure, the TCP height during the push, and where the pushing surface is relative
to the TCP. `kuka` has one action, `ur10` two with clearly different joint trajectories.
"""

from __future__ import annotations

import math

import numpy as np

from affcli.sim.camera import render_depth
from affcli.sim.robots import get_agent
from affcli.sim.scenarios.common import (AGENT_NAMES, MATERIAL, MOTION_S, PLACE, POSE, WAIT_S, Fail, List, Num, Rollout, Str,
                                         Table, Tables, camera, noise, object_schema, object_start, optional, place_object)
from affcli.sim.scenarios.pushing import POSES, approach, checked_move, half_extent, hand_quat, heading_of, recorded_rollout

OUTCOMES = ["not_rolled", "rolled"]
ACTIONS = ["push", "push_fingers", "push_palm"]
EFFECT = {"name": "object_displacement", "units": "m", "dim": 3}
# every direction of the scenario, in a fixed order: the `direction` extra is an index into this list
# whatever subset a run collects (so demo stores and training stores agree on the codes)
DIRECTIONS = ("left", "right", "straight")
# robot frame: agents stand at -x facing +x, so straight is +x and left is +y
DIRECTION_VECTORS = {"left": (0.0, 1.0), "right": (0.0, -1.0), "straight": (1.0, 0.0)}
EXTRAS = {
    "direction": (1,),  # index into DIRECTIONS (float code)
    "object_pose": (4,),  # where the object was placed: x, y, z, yaw (rebuild with common.place_object)
    "roll_distance": (1,),  # m the object travelled (horizontally) after its last contact with the hand
}
# one affordance tuple: the same object pushed in the same direction with the same outcome, by any
# agent and action (the paper's action equivalence)
TUPLE_BY = ("object", "outcome", "direction")


# the config's keys (common.COMMON adds scenario, agents, rollouts_per_object, T, image_size, camera):
# key -> (type, range, meaning); see common.Num for the interval notation
SCHEMA = {
    "directions": List(Str(choices=DIRECTIONS, noun="push direction"), (1, None), "pushes to collect", unique=True),
    "place": PLACE,
    "noise": noise(),
    "motion": Table({
        "ready": Num(MOTION_S, "s, home -> an action's ready pose"),
        "approach": Num(MOTION_S, "s, home (or ready) -> above the pre-push point"),
        "descend": Num(MOTION_S, "s, down to the push height"),
        "push": Num(MOTION_S, "s, the push, rest to rest"),
        "wait": Num(WAIT_S, "s, hand still after the push"),
        "approach_height": Num("(0, 1.5]", "m, TCP height above the pre-push point (above every action's height)"),
        "standoff": Num("[0, 0.5]", "m, gap between the pushing surface and the object before the push"),
        "push_depth": Num("(0, 0.5]", "m, travel of the pushing surface past the object's starting rear face"),
        "rolled_threshold": Num("(0, 1]", "m, travel after the last hand contact that counts as rolled"),
    }),
    "actions": Tables(Table({
        "agent": Str(choices=AGENT_NAMES, noun="agent"),
        "pose": Str(choices=POSES, noun="hand pose"),
        "closure": Num("[0, 1]", "gripper closure: 0 open, 1 closed"),
        "height": Num("[-0.2, 0.5]", "m, TCP height during the push (negative: the pushing surface lies above the TCP)"),
        "reach": Num("[-0.5, 0.5]", "m, pushing surface ahead of the TCP along the push (negative: behind)"),
        "yaw_offset_deg": Num("[-360, 360]", "deg, hand yaw relative to the push heading"),
        "ready": optional(List(Num("[-2pi, 2pi]"), (1, None), "rad, one joint angle per arm joint of the agent")),
    }), ACTIONS, "one [actions.NAME] per push", n=(1, None)),
    "objects": object_schema(("box", "cylinder", "sphere", "cone"), MATERIAL + POSE,
                             family=optional(Str("object family as the paper names it (e.g. cylinder)")),
                             rolling=optional(List(Str(choices=DIRECTIONS, noun="push direction"),
                                                   doc="directions it is expected to roll in (documentation and tests)", unique=True))),
}


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): every agent has an action, ready poses fit the agent's arm, and
    the descent to each push height goes down."""
    m = cfg["motion"]
    for name, act in cfg["actions"].items():
        if "ready" in act and len(act["ready"]) != len(get_agent(act["agent"]).arm_joints):
            raise Fail(f"[actions.{name}]", f"ready must have one angle per arm joint of {act['agent']} "
                       f"({len(get_agent(act['agent']).arm_joints)}), got {len(act['ready'])}")
        if act["height"] >= m["approach_height"]:
            raise Fail(f"[actions.{name}]", f"height ({act['height']}) must be below [motion] approach_height "
                       f"({m['approach_height']}): the hand descends to the push")
    for a in cfg["agents"]:
        if not _actions_of(cfg, a):
            raise Fail("", f"lacks an [actions.*] table for agent {a!r} (every agent needs one)")


def _actions_of(cfg: dict, agent: str) -> list[str]:
    return [n for n in ACTIONS if cfg["actions"].get(n, {}).get("agent") == agent]


def plan(cfg: dict) -> list[dict]:
    return [
        {"agent": a, "action": act, "direction": d, "object": i, "rep": r}
        for a in cfg["agents"]
        for act in _actions_of(cfg, a)
        for d in DIRECTIONS if d in cfg["directions"]
        for i in range(len(cfg["objects"]))
        for r in range(cfg["rollouts_per_object"])
    ]


def manifest_entries(cfg: dict) -> dict:
    return {"directions": list(DIRECTIONS)}


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    p, cid = world.p, world.cid
    obj = cfg["objects"][item["object"]]
    m, act = cfg["motion"], cfg["actions"][item["action"]]
    pos, yaw = object_start(cfg, rng, obj)
    body = place_object(world, obj, [*pos, yaw])
    depth = render_depth(world, camera(cfg))
    start = np.array(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])

    d = np.array(DIRECTION_VECTORS[item["direction"]])
    quat = hand_quat(p, act["pose"], heading_of(d) + math.radians(act["yaw_offset_deg"]))
    # the pushing surface starts `standoff` behind the object's rear face and travels push_depth past it
    behind = half_extent(p, cid, body, obj, d) + m["standoff"] + act["reach"]
    pre = np.array([*(start[:2] - behind * d), act["height"]])
    end = np.array([*(pre[:2] + (m["standoff"] + m["push_depth"]) * d), act["height"]])

    what = f"roll {item['action']} {item['direction']}"

    def push(agent) -> None:
        approach(agent, quat, pre, act["closure"], m, what, ready=act.get("ready"))
        checked_move(agent, end, quat, m["push"], what)
        agent.wait(m["wait"])

    rec, action = recorded_rollout(agents, item["agent"], body, start, push)

    rolled_dist = rec.travel_after_contact() if rec.last_contact is not None else 0.0
    outcome = OUTCOMES.index("rolled" if rolled_dist > m["rolled_threshold"] else "not_rolled")
    return Rollout(
        effect=np.array(rec.effect), action=action, depth=depth, outcome=outcome,
        extras={
            "direction": np.array([DIRECTIONS.index(item["direction"])], dtype=np.float32),
            "object_pose": np.array([*pos, yaw], dtype=np.float32),
            "roll_distance": np.array([rolled_dist], dtype=np.float32),
        },
    )
