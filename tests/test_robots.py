"""Each agent: its model loads, IK reaches the work area (and solves on the arm's chain exactly as on the
whole robot), and it lifts a small box by friction alone."""

import numpy as np
import pytest

from affcli.sim.control import Agent, IKSolver
from affcli.sim.objects import create_object, rest_height
from affcli.sim.quiet import import_pybullet
from affcli.sim.robots import AGENTS, down_quat, get_agent
from affcli.sim.urdf import composed_urdf
from affcli.sim.world import World

# TCP height above the table when closing on a 3 cm x 3 cm x 8 cm box
GRASP_TCP = {"ur10": 0.035, "baxter": 0.012, "kuka": 0.05, "xarm7": 0.03, "panda": 0.045}


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_ik_reaches_work_area(world, name):
    world.reset()
    agent = Agent(world, get_agent(name))
    quat = down_quat(world.p)
    seed = np.array(agent.spec.home)
    for x in (-0.08, 0.0, 0.08):
        for y in (-0.08, 0.0, 0.08):
            for z in (0.03, 0.3):
                q, err = agent.ik.solve((x, y, z), quat, seed)
                assert err < 0.006, f"{name}: IK error {err:.4f} m at {(x, y, z)}"
                assert np.all(q >= agent.lower - 1e-9) and np.all(q <= agent.upper + 1e-9)
    agent.close()


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_ik_on_the_chain_equals_ik_on_the_whole_robot(name):
    """IKSolver's client holds only the chain from the base to the TCP (3-4x faster IK): its solutions
    must equal, to the bit, those on the whole robot (fingers, Baxter's second arm), or collected data
    would change. Downward and arbitrary orientations, so the null-space fallback runs too."""
    p = import_pybullet()
    spec = get_agent(name)
    base_quat = p.getQuaternionFromEuler([0, 0, spec.base_yaw])
    chain = IKSolver(spec, spec.base_xyz, base_quat)
    whole = IKSolver(spec, spec.base_xyz, base_quat, urdf=str(composed_urdf(spec.composition)))
    try:
        assert len(chain.movable) == len(spec.arm_joints) < len(whole.movable)
        rng = np.random.default_rng(0)
        for k in range(40):
            pos = rng.uniform([-0.12, -0.12, 0.0], [0.12, 0.12, 0.35])
            quat = down_quat(p, rng.uniform(-np.pi, np.pi)) if k % 2 else tuple(rng.normal(size=4) / 2.0)
            quat = tuple(np.asarray(quat) / np.linalg.norm(quat))
            seed = np.array(spec.home) + rng.normal(0.0, 0.1, len(spec.home))
            (q_chain, err_chain), (q_whole, err_whole) = chain.solve(pos, quat, seed), whole.solve(pos, quat, seed)
            assert q_chain.tobytes() == q_whole.tobytes() and err_chain == err_whole, f"{name}: target {k} differs"
    finally:
        chain.close()
        whole.close()


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_grasp_lifts_small_box(world, name):
    world.reset()
    p = world.p
    box = {"name": "box", "shape": "box", "size": [0.03, 0.03, 0.08], "density": 300.0, "friction": 1.0}
    body = create_object(world, box, [0.0, 0.0, rest_height(box)])
    world.step(24)
    agent = Agent(world, get_agent(name))
    quat = down_quat(p)
    agent.move_to([0, 0, 0.2], quat, 1.2, closure_to=0.0)
    agent.move_to([0, 0, GRASP_TCP[name]], quat, 0.8)
    agent.grip(1.0, 0.8)
    assert len(agent.pad_contacts(body)) >= 2, f"{name}: fingers do not both touch the box"
    agent.move_to([0, 0, GRASP_TCP[name] + 0.2], quat, 1.2)
    agent.wait(0.4)
    rise = p.getBasePositionAndOrientation(body, physicsClientId=world.cid)[0][2] - rest_height(box)
    assert rise > 0.15, f"{name}: box rose only {rise:.3f} m"
    # no constraint does the holding: the only link between hand and box is contact
    assert p.getNumConstraints(physicsClientId=world.cid) == 0
    agent.close()
