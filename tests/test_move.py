"""Scenario `move` (paper §IV-D): the xArm 7 brings both kinds of object to continuously varying
targets; experimenter demos need no robot; a stored start state rebuilds exactly."""

import numpy as np
import pytest

from affcli.data.store import DatasetStore
from conftest import run_cli

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier


def quick_config(root):
    """The shipped move config with a coarser strike/flick calibration (3 headings and 5 strokes / 7
    speeds instead of 5 x 7 / 10): the same physics, under half the calibration time."""
    from affcli.sim.scenarios import _DIR

    text = (_DIR / "move.toml").read_text()
    for old, new in (("calibration_headings = 5", "calibration_headings = 3"),
                     ("calibration_strokes = [0.13, 0.16, 0.20, 0.25, 0.30, 0.36, 0.42]", "calibration_strokes = [0.13, 0.18, 0.25, 0.33, 0.42]"),
                     ("calibration_speeds = [0.08, 0.12, 0.16, 0.21, 0.27, 0.34, 0.42, 0.52, 0.64, 0.78]",
                      "calibration_speeds = [0.08, 0.14, 0.22, 0.33, 0.48, 0.64, 0.78]")):
        assert old in text, old
        text = text.replace(old, new)
    path = root / "move-quick.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def small_move(tmp_path_factory):
    """Three robot rollouts per object (12), and two experimenter demos per object (8), same seed."""
    root = tmp_path_factory.mktemp("move")
    robot, demos, cfg = root / "move.zarr", root / "demos.zarr", quick_config(root)
    # one worker: every worker calibrates the strikes before its first rollout (the same data either way)
    run_cli("collect", "move", "--config", str(cfg), "-k", "3", "--out", str(robot), "-q", "-j", "1", check_rc=0)
    run_cli("collect", "move", "--config", str(cfg), "--demos", "-k", "2", "--out", str(demos), "-q", "-j", "1", check_rc=0)
    return robot, demos


def _kinds(s):
    m = s.manifest
    return np.array([m["objects"][c]["params"]["action"] for c in s.read("object")])


def test_robot_reaches_targets(small_move):
    s = DatasetStore.open(small_move[0])
    s.validate()
    m = s.manifest
    assert m["tuple_by"] == ["rollout"] and m["demos"] is False
    kinds = _kinds(s)
    assert set(kinds) == {"push", "strike"}
    assert np.all(np.array([m["actions"][c] for c in s.read("action")]) == kinds)  # the action follows the object
    err = s.read("final_error")[:, 0]
    # measured on this collection: at most 0.3 cm (push) and 1.0 cm (strike); on the default 200
    # rollouts at most 0.6 and 1.3 cm. Every one is `reached` (3 cm, the scenario's tolerance):
    # tests/test_move_ranges.py checks the whole documented reach
    for kind in ("push", "strike"):
        assert err[kinds == kind].max() < 0.03, f"{kind}: final errors {np.round(err[kinds == kind], 3)}"
    assert np.all(s.read("outcome") == m["outcomes"].index("reached"))
    # the effect ends where the error was measured: start + final displacement vs the target
    final = s.read("object_pose")[:, :2] + s.read("effect")[:, -1, :2]
    np.testing.assert_allclose(np.linalg.norm(final - s.read("target")[:, :2], axis=1), err, atol=2e-3)
    # targets are spread over the sector, and the joints depend on them
    offset = s.read("target")[:, :2] - s.read("object_pose")[:, :2]
    assert np.ptp(np.linalg.norm(offset, axis=1)) > 0.05 and np.ptp(np.arctan2(offset[:, 1], offset[:, 0])) > 0.3
    joints = s.read("joints/xarm7")
    assert np.abs(joints[0] - joints[1]).max() > 0.05
    assert np.all(s.read("split") == 0)  # with 3 per object none is held out (see test_holdout_plan)


def test_holdout_plan():
    from affcli.collect import CollectConfig, scenario_config
    from affcli.sim.scenarios import move

    items = move.plan(scenario_config(CollectConfig(scenario="move", rollouts_per_object=10)))
    assert [it["rep"] for it in items if it["split"] == 1] == [4, 9] * 4  # every 5th of each object
    demos = move.plan(scenario_config(CollectConfig(scenario="move", overrides={"demos": True})))
    assert all(it["split"] == 1 and it["action"] == "demo" for it in demos)


def test_demos_have_no_robot(small_move):
    robot, demos = (DatasetStore.open(p) for p in small_move)
    demos.validate()
    m = demos.manifest
    assert m["demos"] is True and m["agents"]["xarm7"]["actions"] == ["demo"]
    assert np.all(demos.read("joints/xarm7") == 0)
    assert np.all(demos.read("action") == m["actions"].index("demo"))
    assert demos.read("final_error")[:, 0].max() < 0.03  # the experimenter hits its targets too
    assert np.all(demos.read("split") == 1)  # demos are never training data
    moved = np.linalg.norm(demos.read("effect")[:, -1, :2], axis=1)
    assert moved.min() > 0.09
    # same seed, other random stream: no demo repeats a training target
    gap = np.linalg.norm(demos.read("target")[:, None, :2] - robot.read("target")[None, :, :2], axis=2)
    assert gap.min() > 1e-3


def test_start_state_rebuilds(small_move):
    """What a later imitation run needs: object params + object_pose recreate the start exactly."""
    from affcli.sim.camera import render_depth
    from affcli.sim.scenarios import move
    from affcli.sim.scenarios.common import camera
    from affcli.sim.world import World

    s = DatasetStore.open(small_move[1])
    m = s.manifest
    with World() as world:
        for row in (0, s.committed - 1):
            obj = {"name": m["objects"][int(s.read("object", [row])[0])]["name"],
                   **m["objects"][int(s.read("object", [row])[0])]["params"]}
            world.reset()
            move.place_object(world, obj, s.read("object_pose", [row])[0])
            np.testing.assert_array_equal(render_depth(world, camera(m["config"])), s.read("depth", [row])[0])


def test_a_recorded_action_executed_reproduces_its_rollout(small_move):
    from test_execute import replayed

    res = replayed(small_move[0])
    assert all(a == b for a, b, _ in res), res
    assert np.median([r for *_, r in res]) < 0.005  # m, with the duration read from the trajectory itself


def test_one_or_two_workers_same(tmp_path):
    """Strike calibration is cached per worker process; the data must not depend on it."""
    one, two = tmp_path / "one.zarr", tmp_path / "two.zarr"
    args = ["collect", "move", "--config", str(quick_config(tmp_path)), "--objects", "sphere", "--objects", "cube", "-k", "2", "-q"]
    run_cli(*args, "--workers", "1", "--out", str(one), check_rc=0)
    run_cli(*args, "--workers", "2", "--out", str(two), check_rc=0)
    a, b = DatasetStore.open(one), DatasetStore.open(two)
    for name in a.specs:
        np.testing.assert_array_equal(a.read(name), b.read(name), err_msg=name)
