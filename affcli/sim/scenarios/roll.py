"""Scenario `roll` (paper §IV-C): push an object left, right or straight and watch whether it keeps
moving after the hand stops. Rolling comes from the contacts alone (the object's rolling friction is
a material parameter); the outcome is measured from how far the object travels after its last contact
with the hand. Effect: object position change (m, 3-D) over the whole rollout, including a fixed wait
after the push so that rolling shows in it.

Actions are data (`[actions.NAME]` in roll.toml): which agent, the hand pose (`down`: approach axis
vertical, pushing with the closed fingers; `palm`: approach axis along the push, pushing with the palm
face; `tilt_deg` leans either about the axis across the push), the gripper closure, and the hand's
geometry in that pose: where its pushing surface is relative to the TCP (`reach` along the push,
`contact` in height), its lowest point (`lowest`) and, for the palm, how far along its width an
object may reach (`max_right`, `min_left`). The push height is not a constant: every push aims its
pushing point at the centre height of the object as it rests in the scene (the middle of its bounding
box after it settles, what a depth image or a pose estimate gives), keeping the hand `[motion]
clearance` above the table, so that every hand meets a round object at or below its centre whatever
its size. A hand that meets it above the centre presses it onto the table and holds it: it slides
instead of rolling, and the actions would disagree. `kuka` has one action, `ur10` two with clearly
different joint trajectories; `push_panda` is the new robot's (examples/new-robot/roll-panda.toml; in
no default agent list).
"""

from __future__ import annotations

import math

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.camera import render_depth
from affcli.sim.robots import get_agent
from affcli.sim.scenarios.common import (AGENT_NAMES, MATERIAL, MOTION_S, PLACE, POSE, WAIT_S, Fail, List, Num, Rollout, Str,
                                         Table, Tables, camera, noise, object_schema, object_start, optional, place_object)
from affcli.sim.contact import CONTACT_EXTRAS
from affcli.sim.scenarios.pushing import (POSES, approach, centre_height, checked_move, half_extent, half_length, hand_quat,
                                          heading_of, push_height, recorded_rollout, tilted)

OUTCOMES = ["not_rolled", "rolled"]
ACTIONS = ["push", "push_fingers", "push_palm", "push_panda"]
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
    **CONTACT_EXTRAS,  # the largest hand-object force (N) and table penetration (m)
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
        "clearance": Num("[0, 0.1]", "m, least gap between the hand's lowest point and the table during the push"),
        "standoff": Num("[0, 0.5]", "m, gap between the pushing surface and the object before the push"),
        "push_depth": Num("(0, 0.5]", "m, travel of the pushing surface past the object's starting rear face"),
        "rolled_threshold": Num("(0, 1]", "m, travel after the last hand contact that counts as rolled"),
    }),
    "actions": Tables(Table({
        "agent": Str(choices=AGENT_NAMES, noun="agent"),
        "pose": Str(choices=POSES, noun="hand pose"),
        "closure": Num("[0, 1]", "gripper closure: 0 open, 1 closed"),
        "contact": Num("[-0.3, 0.3]", "m, height above the TCP of the hand's pushing point, aimed at the object's centre"),
        "lowest": Num("[-0.3, 0.3]", "m, height above the TCP of the hand's lowest point (negative: below the TCP)"),
        "reach": Num("[-0.5, 0.5]", "m, pushing surface ahead of the TCP along the push (negative: behind)"),
        "max_right": optional(Num("[0, 0.5]", "m, how far right of the hand's centre line (looking along the push) an object "
                                              "may reach; the hand moves right for a longer one")),
        "min_left": optional(Num("[0, 0.5]", "m, how far left of the hand's centre line an object that does not fit within "
                                             "max_right must then reach at least")),
        "yaw_offset_deg": Num("[-360, 360]", "deg, hand yaw relative to the push heading"),
        "tilt_deg": optional(Num("[-45, 45]", "deg, hand leaned about the axis across the push (positive: its lower end leads)")),
        "ready": optional(List(Num("[-2pi, 2pi]"), (1, None), "rad, one joint angle per arm joint of the agent")),
    }), ACTIONS, "one [actions.NAME] per push", n=(1, None)),
    "objects": object_schema(("box", "cylinder", "sphere", "cone"), MATERIAL + POSE,
                             family=optional(Str("object family as the paper names it (e.g. cylinder)")),
                             rolling=optional(List(Str(choices=DIRECTIONS, noun="push direction"),
                                                   doc="directions it is expected to roll in (documentation and tests)", unique=True))),
}


def check(cfg: dict) -> None:
    """Cross-key checks (after SCHEMA): every agent has an action, ready poses fit the agent's arm, and
    the descent to each push goes down (at least for the lowest push; run() checks each object's)."""
    m = cfg["motion"]
    for name, act in cfg["actions"].items():
        if "ready" in act and len(act["ready"]) != len(get_agent(act["agent"]).arm_joints):
            raise Fail(f"[actions.{name}]", f"ready must have one angle per arm joint of {act['agent']} "
                       f"({len(get_agent(act['agent']).arm_joints)}), got {len(act['ready'])}")
        low = round(m["clearance"] - act["lowest"], 6)  # the lowest TCP height any push may take
        if low >= m["approach_height"]:
            raise Fail(f"[actions.{name}]", f"lowest push height ([motion] clearance - lowest = {low}) must be below "
                       f"[motion] approach_height ({m['approach_height']}): the hand descends to the push")
        for o in cfg["objects"]:
            # the same rule as run(), on the object's nominal centre height (run() measures it)
            height = round(push_height(_nominal_centre(o), act["contact"], act["lowest"], m["clearance"]), 6)
            if height >= m["approach_height"]:
                raise Fail(f"[[objects]] {o['name']!r}", f"is too tall for [actions.{name}]: its push height ({height}) must be "
                           f"below [motion] approach_height ({m['approach_height']})")
    for a in cfg["agents"]:
        if not _actions_of(cfg, a):
            raise Fail("", f"lacks an [actions.*] table for agent {a!r} (every agent needs one)")


def _nominal_centre(obj: dict) -> float:
    """Height of the middle of the object's vertical extent as it rests on the table (m), from its
    description: for config checks only; a rollout measures it in the scene."""
    s = obj["shape"]
    if s == "box":
        return obj["size"][2] / 2.0
    if s == "cylinder":
        return obj["radius"] if obj.get("lying", False) else obj["length"] / 2.0
    if s == "sphere":
        return obj["radius"]
    return obj["height"] / 2.0  # cone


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


def _start(world, cfg: dict, item: dict, rng: np.random.Generator):
    """The rollout's start state, drawn from its own `rng` (the same draws for a collected rollout and
    for an executed one): (object, pose (x, y, z, yaw), body, depth image, settled start (3,))."""
    obj = cfg["objects"][item["object"]]
    pos, yaw = object_start(cfg, rng, obj)
    body = place_object(world, obj, [*pos, yaw])
    depth = render_depth(world, camera(cfg))
    start = np.array(world.p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0])
    return obj, np.array([*pos, yaw]), body, depth, start


def _measured(cfg: dict, item: dict, pose, depth, rec, action, measured) -> Rollout:
    """The rollout as recorded: rolled when the object travels far enough after its last contact."""
    rolled_dist = rec.travel_after_contact() if rec.last_contact is not None else 0.0
    outcome = OUTCOMES.index("rolled" if rolled_dist > cfg["motion"]["rolled_threshold"] else "not_rolled")
    return Rollout(
        effect=np.array(rec.effect), action=action, measured=measured, depth=depth, outcome=outcome,
        extras={
            "direction": np.array([DIRECTIONS.index(item["direction"])], dtype=np.float32),
            "object_pose": np.asarray(pose, dtype=np.float32),
            "roll_distance": np.array([rolled_dist], dtype=np.float32),
            **rec.contact_extras(),
        },
    )


def item_extras(extras: dict) -> dict:
    """The plan item's keys beyond agent, action and object, read back from a stored row's extras."""
    return {"direction": DIRECTIONS[int(np.asarray(extras["direction"]).ravel()[0])]}


def scripted_duration(cfg: dict, item: dict) -> float:
    """s, the scripted rollout of `item`'s action: [motion] ready (actions with a ready pose), approach,
    descend, push and wait (what `run` plays, so the time base of a recorded action)."""
    m, act = cfg["motion"], cfg["actions"][item["action"]]
    return ("ready" in act) * m["ready"] + m["approach"] + m["descend"] + m["push"] + m["wait"]


def execute(world, cfg: dict, item: dict, rng: np.random.Generator, agents, action: np.ndarray,
            duration: float | None = None) -> Rollout:
    """Play `action` ((T, dof) of item's agent on normalised time, over `scripted_duration(cfg, item)`,
    or `duration` s: a timed model's predicted duration) from
    the start state of `item` drawn from `rng` (a stored rollout's seed rebuilds its start), instead of
    the scripted push; measured as `run` measures."""
    obj, pose, body, depth, start = _start(world, cfg, item, rng)
    rec, played, measured = recorded_rollout(agents, item["agent"], body, start,
                                             lambda agent: agent.replay(action, scripted_duration(cfg, item) if duration is None else duration))
    return _measured(cfg, item, pose, depth, rec, played, measured)


def run(world, cfg: dict, item: dict, rng: np.random.Generator, agents) -> Rollout:
    p, cid = world.p, world.cid
    m, act = cfg["motion"], cfg["actions"][item["action"]]
    obj, pose, body, depth, start = _start(world, cfg, item, rng)

    d = np.array(DIRECTION_VECTORS[item["direction"]])
    quat = tilted(p, hand_quat(p, act["pose"], heading_of(d) + math.radians(act["yaw_offset_deg"])), heading_of(d),
                  math.radians(act.get("tilt_deg", 0.0)))
    what = f"roll {item['action']} {item['direction']}"
    # the push height follows the object in the scene: the hand's pushing point level with its centre
    height = push_height(centre_height(p, cid, body), act["contact"], act["lowest"], m["clearance"])
    if height >= m["approach_height"]:
        raise ConfigError(f"roll config: [[objects]] {obj['name']!r} is too tall for {what}: its push height "
                          f"{height:.3f} m is not below [motion] approach_height ({m['approach_height']})")
    # the pushing surface starts `standoff` behind the object's rear face and travels push_depth past it
    behind = half_extent(p, cid, body, obj, d) + m["standoff"] + act["reach"]
    xy = start[:2] - behind * d
    half = half_length(p, cid, body, obj)  # how far along the hand it reaches once the push has squared it
    if "max_right" in act and half > act["max_right"]:
        # an object longer than the hand's flat part would meet the fingers beyond it. On the right
        # that finger (the palm's lone F3) lies above a small object's centre and would pin it, so the
        # hand moves right until the object's right end stays on the flat part; the object then
        # overhangs on the left, where the finger (F2) meets it at its centre height, by at least
        # min_left, so that its end does not stop at the finger's root, whose step would catch it
        right = np.array([d[1], -d[0]])
        xy = xy + max(half - act["max_right"], act.get("min_left", 0.0) - half) * right
    pre = np.array([*xy, height])
    end = np.array([*(pre[:2] + (m["standoff"] + m["push_depth"]) * d), height])

    def push(agent) -> None:
        approach(agent, quat, pre, act["closure"], m, what, ready=act.get("ready"))
        checked_move(agent, end, quat, m["push"], what)
        agent.wait(m["wait"])

    rec, action, measured = recorded_rollout(agents, item["agent"], body, start, push)
    return _measured(cfg, item, pose, depth, rec, action, measured)
