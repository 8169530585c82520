"""Scenario `roll` (paper §IV-C): rollability comes out of the physics, the two UR10 pushes are
equivalent in outcome but not in joints, and the direction filter / object families work."""

import numpy as np
import pytest

from affcli.data.store import DatasetStore
from conftest import run_cli

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier

OBJECTS = ["sphere", "cuboid", "cylinder_lying_along", "cylinder_lying_across"]


@pytest.fixture(scope="module")
def small_roll(tmp_path_factory):
    """One rollout per (agent, action, direction) of four objects: 36 real rollouts."""
    out = tmp_path_factory.mktemp("roll") / "roll.zarr"
    args = [a for o in OBJECTS for a in ("--objects", o)]
    run_cli("collect", "roll", "-k", "1", *args, "--out", str(out), "-q", check_rc=0)
    return out


def _table(path):
    s = DatasetStore.open(path)
    m = s.manifest
    return s, {
        "object": np.array([m["objects"][c]["name"] for c in s.read("object")]),
        "agent": np.array([list(m["agents"])[c] for c in s.read("agent")]),
        "action": np.array([m["actions"][c] for c in s.read("action")]),
        "direction": np.array([m["directions"][int(c)] for c in s.read("direction")[:, 0]]),
        "rolled": np.array([m["outcomes"][c] == "rolled" for c in s.read("outcome")]),
        "after": s.read("roll_distance")[:, 0],
    }


def test_rollability_is_physical(small_roll):
    s, r = _table(small_roll)
    s.validate()
    assert s.committed == 4 * 3 * 3  # objects x directions x (kuka push + ur10 fingers + ur10 palm)
    expect = {
        "sphere": {"left", "right", "straight"},
        "cuboid": set(),
        "cylinder_lying_along": {"left", "right"},  # axis along straight: rolls when pushed across it
        "cylinder_lying_across": {"straight"},
    }
    for obj, dirs in expect.items():
        for d in ("left", "right", "straight"):
            sel = (r["object"] == obj) & (r["direction"] == d)
            assert sel.sum() == 3
            assert np.all(r["rolled"][sel] == (d in dirs)), f"{obj} pushed {d}: rolled {r['rolled'][sel]}"
    # clear margins around the 3 cm threshold: rolling objects keep going ≥ 10 cm, the others stop
    # with the hand, and nothing leaves the table (top 1.0 x 1.2 m, objects start at the centre)
    assert r["after"][r["rolled"]].min() > 0.10
    assert r["after"][~r["rolled"]].max() < 0.01
    final = s.read("effect")[:, -1, :]
    assert np.abs(final[:, 2]).max() < 0.01 and np.linalg.norm(final[:, :2], axis=1).max() < 0.4


def test_ur10_pushes_equivalent_in_outcome_not_in_joints(small_roll):
    s, r = _table(small_roll)
    joints = s.read("joints/ur10")
    for obj in OBJECTS:
        for d in ("left", "right", "straight"):
            sel = (r["object"] == obj) & (r["direction"] == d)
            fingers = np.flatnonzero(sel & (r["action"] == "push_fingers"))[0]
            palm = np.flatnonzero(sel & (r["action"] == "push_palm"))[0]
            assert r["rolled"][fingers] == r["rolled"][palm], f"{obj} {d}"
            # arm joints only (the last column is the gripper closure, 1 vs 0 anyway)
            rms = np.sqrt(np.mean((joints[fingers, :, :6] - joints[palm, :, :6]) ** 2))
            assert rms > 0.4, f"{obj} {d}: UR10 fingers and palm joint trajectories differ by only {rms:.3f} rad RMS"
    kuka = r["agent"] == "kuka"
    assert np.all(s.read("joints/ur10")[kuka] == 0) and np.any(s.read("joints/kuka")[kuka] != 0)


def test_manifest_tuples_and_directions(small_roll):
    m = DatasetStore.open(small_roll).manifest
    assert m["directions"] == ["left", "right", "straight"]
    assert m["tuple_by"] == ["object", "outcome", "direction"]
    assert m["agents"]["ur10"]["actions"] == ["push_fingers", "push_palm"] and m["agents"]["kuka"]["actions"] == ["push"]
    from affcli.sim.scenarios import load_config

    shipped = {o["name"]: o["split"] for o in load_config("roll")["objects"]}
    assert [n for n, split in shipped.items() if split == "test"] == ["cone"]  # the transfer object


def test_demo_subset_and_families(tmp_path):
    """A single-robot, single-direction demo store of the held-out cone; direction codes stay the
    full scenario's; `--objects cylinder` selects the whole family."""
    out = tmp_path / "demo.zarr"
    run_cli("collect", "roll", "--objects", "cone", "--agents", "kuka", "--directions", "left", "-k", "2",
            "--out", str(out), "-q", "--workers", "1", check_rc=0)
    s = DatasetStore.open(out)
    m = s.manifest
    assert [o["name"] for o in m["objects"]] == ["cone"] and m["objects"][0]["split"] == "test"
    assert list(m["agents"]) == ["kuka"] and s.committed == 2
    assert np.all(s.read("direction") == m["directions"].index("left"))
    assert np.all(s.read("outcome") == m["outcomes"].index("not_rolled"))

    from affcli.collect import CollectConfig, scenario_config

    cfg = scenario_config(CollectConfig(scenario="roll", objects=["cylinder"]))
    assert sorted(o["name"] for o in cfg["objects"]) == [
        "cylinder_lying_across", "cylinder_lying_along", "cylinder_lying_oblique", "cylinder_upright"]


def test_deterministic_by_seed(tmp_path):
    args = ["collect", "roll", "--objects", "sphere", "--agents", "ur10", "--directions", "straight", "-k", "1", "-q"]
    a, b, c = (tmp_path / f"{n}.zarr" for n in "abc")
    run_cli(*args, "--seed", "3", "--out", str(a), check_rc=0)
    run_cli(*args, "--seed", "3", "--out", str(b), "--workers", "1", check_rc=0)
    run_cli(*args, "--seed", "4", "--out", str(c), check_rc=0)
    sa, sb, sc = (DatasetStore.open(p) for p in (a, b, c))
    for name in sa.specs:
        np.testing.assert_array_equal(sa.read(name), sb.read(name), err_msg=name)
    assert not np.array_equal(sa.read("object_pose"), sc.read("object_pose"))


def test_dataset_info_breaks_outcomes_down_by_direction(small_roll):
    import json

    info = json.loads(run_cli("dataset", "info", str(small_roll), "--json", check_rc=0).stdout)
    assert info["tasks"] == ["direction"]
    sphere = {r["direction"] for r in info["outcomes"] if r["object"] == "sphere" and r["outcome"] == "rolled"}
    assert sphere == {"left", "right", "straight"}
