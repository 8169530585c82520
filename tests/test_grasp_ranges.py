"""grasp away from the default objects: random boxes, upright cylinders and crosses across the
documented ranges (docs/scenarios.md), checked against the physical rule and the force bounds.

The rule: Baxter lifts an object iff it fits between its open fingertips (the gap measured from the
robot model here, not a documented number), with a margin either side; the UR10's Barrett-style hand
lifts every object in the range. No rollout presses an object into the table or squeezes it harder
than the bound, and Baxter's commanded action does not depend on whether its hand fitted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, run_cli

pytestmark = pytest.mark.heavy  # real collections: not in the fast tier

WIDTHS = (0.03, 0.13)  # m, the documented range of the width along the closing axis
HEIGHTS = (0.06, 0.12)  # m, object heights
MARGIN = (0.003, 0.005)  # m below / above Baxter's fingertip gap where the rule is not asserted
FORCE_BOUND = 55.0  # N: the bounded squeeze of the finger motors (30-50 N), or the guard stopping the hand (15 N) plus its impact
PENETRATION_BOUND = 0.003  # m


def fingertip_gap() -> float:
    """Baxter's open fingertip gap (m), measured in PyBullet from its model."""
    from affcli.sim.control import Agent
    from affcli.sim.robots import get_agent
    from affcli.sim.world import World

    with World() as world:
        agent = Agent(world, get_agent("baxter"))
        world.step(10)
        a, b = agent.links["r_gripper_l_finger_tip"], agent.links["r_gripper_r_finger_tip"]
        cps = world.p.getClosestPoints(agent.body, agent.body, 0.2, a, b, physicsClientId=world.cid)
        agent.close()
        return float(min(c[8] for c in cps))


def random_objects(rng: np.random.Generator, gap: float, n: int) -> list[dict]:
    objects = []
    while len(objects) < n:
        width = float(rng.uniform(*WIDTHS))
        if gap - MARGIN[0] <= width <= gap + MARGIN[1]:
            continue
        height = float(rng.uniform(*HEIGHTS))
        shape = ("box", "cylinder", "cross")[len(objects) % 3]
        obj = {"name": f"{shape}_{len(objects)}", "shape": shape, "split": "train"}
        if shape == "box":
            obj["size"] = [width, width, height]
        elif shape == "cylinder":
            obj.update(radius=width / 2, length=height)
        else:
            obj.update(size=[width, width, height], thickness=round(min(0.02, width / 2), 4))
        objects.append(obj)
    return objects


def toml_objects(objects: list[dict]) -> str:
    return "".join("\n[[objects]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in o.items()) for o in objects)


def test_baxter_lifts_iff_it_fits_and_forces_stay_bounded(tmp_path):
    from affcli.data.store import DatasetStore

    gap = fingertip_gap()
    assert 0.04 < gap < 0.05
    objects = random_objects(np.random.default_rng(11), gap, 12)
    base = (REPO / "affcli/sim/scenarios/grasp.toml").read_text()
    cfg = tmp_path / "grasp-random.toml"
    cfg.write_text(base[: base.index("[[objects]]")] + toml_objects(objects))
    out = tmp_path / "grasp.zarr"
    run_cli("collect", "grasp", "--config", str(cfg), "-k", "1", "--out", str(out), "-q", "--seed", "5", check_rc=0)
    store = DatasetStore.open(out)
    agents = list(store.manifest["agents"])
    agent, obj, outcome = (store.read(k) for k in ("agent", "object", "outcome"))
    lifted = store.manifest["outcomes"].index("lifted")
    for row in range(store.n_rows):
        o = objects[int(obj[row])]
        width = o["size"][0] if "size" in o else 2 * o["radius"]
        who = agents[int(agent[row])]
        expected = who == "ur10" or width < gap
        assert (int(outcome[row]) == lifted) == expected, (who, o, width, gap)
    force = store.read("max_contact_force")[:, 0]
    assert force.max() < FORCE_BOUND, force.max()
    assert store.read("table_penetration")[:, 0].max() < PENETRATION_BOUND


def test_commanded_action_is_the_same_whether_or_not_the_hand_fits():
    """Baxter over a small box lifts it; over a large one its guarded descent stops on the top and
    the hand backs off. The plan (the commanded action) is the same; the measured one is not."""
    from affcli.sim.control import AgentFactory
    from affcli.sim.scenarios import load_config, module
    from affcli.sim.world import World

    grasp = module("grasp")
    cfg = load_config("grasp")
    runs = {}
    with World() as world:
        agents = AgentFactory(world)
        for width in (0.03, 0.07):
            cfg["objects"] = [{"name": "box", "shape": "box", "size": [width, width, 0.08], "split": "train"}]
            world.reset()
            runs[width] = grasp.run(world, cfg, {"agent": "baxter", "action": "grasp", "object": 0, "rep": 0},
                                    np.random.default_rng(0), agents.load)
            agents.release()
    small, large = runs[0.03], runs[0.07]
    assert grasp.OUTCOMES[small.outcome] == "lifted" and grasp.OUTCOMES[large.outcome] == "not_lifted"
    assert np.abs(small.action - large.action).max() < 1e-4  # rad: the IK solver's own tolerance
    assert np.abs(small.measured - large.measured).max() > 0.1  # the arm was held 7 cm higher
    assert float(large.extras["max_contact_force"][0]) < FORCE_BOUND
