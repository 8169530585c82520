"""`affcli transfer --new-agent`: a robot the checkpoint has no channel for joins it, trained on a
small demo of its own, without retraining the rest (a tiny real run on the small grasp collection:
a UR10-only parent, Baxter as the newcomer)."""

import json

import numpy as np
import pytest
from safetensors.numpy import load_file

from conftest import run_cli
from test_model import TINY

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier


def _weights(run):
    return load_file(sorted(run.glob("ckpt-*"))[-1] / "model.safetensors")


@pytest.fixture(scope="module")
def parent(small_grasp, tmp_path_factory):
    """(root, UR10-only store, Baxter-only store, UR10-only run)."""
    root = tmp_path_factory.mktemp("newagent")
    (root / "tiny.toml").write_text(TINY)
    ur, bx = root / "ur10.zarr", root / "baxter.zarr"
    run_cli("dataset", "filter", str(small_grasp), "--agents", "ur10", "--out", str(ur), check_rc=0)
    run_cli("dataset", "filter", str(small_grasp), "--agents", "baxter", "--out", str(bx), check_rc=0)
    run = root / "parent"
    run_cli("train", str(ur), "--out", str(run), "--config", str(root / "tiny.toml"), "--steps", "40", "-q", check_rc=0)
    return root, ur, bx, run


def test_a_new_agent_joins_with_the_shared_space_frozen_or_fine_tuned(parent, small_grasp):
    root, ur, bx, run = parent
    frozen = root / "frozen"
    run_cli("transfer", str(run), "--demo", str(bx), "--new-agent", "baxter", "--shared", "frozen", "--steps", "30",
            "--out", str(frozen), "-q", check_rc=0)
    old, new = _weights(run), _weights(frozen)
    added = set(new) - set(old)
    assert added and all(k.split(".")[1] == "baxter" for k in added)  # encoders.baxter..., decoders.baxter...
    assert all(np.array_equal(v, new[k]) for k, v in old.items())  # frozen: every parent weight as it was
    meta = json.loads((sorted(frozen.glob("ckpt-*"))[-1] / "meta.json").read_text())
    assert [a for a, _ in meta["channels"]["agents"]] == ["ur10", "baxter"] and meta["train_only"] == ["baxter"]
    assert "baxter" in meta["norm"] and {"ur10", "baxter"} <= set(meta["ambiguity"])  # the parent's thresholds kept
    # the newcomer's action generated from another robot's rollout of an object, and the model
    # evaluated on the full store (both agents)
    run_cli("dataset", "export", str(small_grasp), "--rollout", "0", "--out", str(root / "in"), check_rc=0)
    out = json.loads(run_cli("query", "-c", str(frozen), "--object", str(root / "in" / "object.png"), "--agent",
                             f"ur10={root / 'in' / 'ur10.npy'}", "--want", "baxter", "--json", check_rc=0).stdout)
    assert out["outputs"]["baxter"]["shape"][1] == 8  # 7 joints + closure
    ev = json.loads(run_cli("eval", str(frozen), "--dataset", str(small_grasp), "--split", "all", "--json",
                            "--out", str(root / "ev"), check_rc=0).stdout)
    assert "baxter" in ev["generation"]["all"] and "ur10" in ev["generation"]["all"]
    # fine-tuned with replay (the default): every weight trains
    tuned = root / "tuned"
    run_cli("transfer", str(run), "--demo", str(bx), "--new-agent", "baxter", "--steps", "30", "--out", str(tuned), "-q", check_rc=0)
    both = _weights(tuned)
    assert set(both) == set(new) and not all(np.array_equal(v, both[k]) for k, v in old.items())


@pytest.mark.parametrize("args, message", [
    (["--new-agent", "ur10"], "already has an agent 'ur10'"),
    (["--new-agent", "panda"], "has no rollouts of 'panda'"),
    (["--new-agent", "baxter", "--shared", "sometimes"], "--shared must be one of frozen, finetune"),
    (["--shared", "frozen"], "give --new-agent NAME"),
    ([], "is not a channel of the checkpoint"),
])
def test_bad_new_agent_input_is_one_line(parent, args, message, tmp_path):
    root, ur, bx, run = parent
    proc = run_cli("transfer", str(run), "--demo", str(bx), "--steps", "5", "--out", str(tmp_path / "x"), *args)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
    assert not (tmp_path / "x").exists()


def test_the_panda_grasps_what_its_hand_spans_with_bounded_forces(tmp_path):
    """The fifth agent (examples/new-robot/grasp-panda.toml: grasp with the Panda alone), one rollout
    per object: lifted exactly the objects at most 8 cm across (its hand opens to 8 cm), with its 70 N
    grip as the largest contact force and the objects not pressed into the table."""
    from affcli.data.tuples import load_rollouts

    from conftest import REPO

    out = tmp_path / "panda.zarr"
    run_cli("collect", "grasp", "--config", str(REPO / "examples" / "new-robot" / "grasp-panda.toml"), "-k", "1",
            "--out", str(out), "-q", check_rc=0)
    ro = load_rollouts(out)
    assert ro.agents == ["panda"]
    lifted = ro.outcome == ro.manifest["outcomes"].index("lifted")
    for i, code in enumerate(ro.object):
        params = ro.manifest["objects"][code]["params"]
        across = 2 * params["radius"] if params["shape"] == "cylinder" else max(params["size"][:2])
        assert lifted[i] == (across <= 0.0805), (ro.manifest["objects"][code]["name"], across, lifted[i])
    assert ro.extras["max_contact_force"].max() < 80.0 and ro.extras["table_penetration"].max() < 0.002


def test_the_panda_pushes_objects_as_their_shape_says(tmp_path):
    """The Panda in roll (examples/new-robot/roll-panda.toml: roll with the Panda alone, its push
    measured with scripts/hand_geometry.py), one rollout per object and direction: what rolls is what
    the object's shape says (the same rule as the KUKA's and the UR10's pushes, tests/test_roll.py),
    with the forces and table penetration within roll's documented bounds; and the example is the
    default roll.toml but for its agent list and its push."""
    import tomllib

    from affcli.data.tuples import load_rollouts
    from affcli.sim.scenarios import _DIR

    from conftest import REPO

    path = REPO / "examples" / "new-robot" / "roll-panda.toml"
    example, default = tomllib.loads(path.read_text()), tomllib.loads((_DIR / "roll.toml").read_text())
    assert {k: v for k, v in example.items() if k not in ("agents", "actions")} == \
           {k: v for k, v in default.items() if k not in ("agents", "actions")}
    assert example["agents"] == ["panda"] and [a["agent"] for a in example["actions"].values()] == ["panda"]
    out = tmp_path / "panda-roll.zarr"
    run_cli("collect", "roll", "--config", str(path), "-k", "1", "--objects", "sphere", "--objects", "cylinder_lying_across",
            "--objects", "cuboid", "--out", str(out), "-q", check_rc=0)
    ro = load_rollouts(out)
    assert ro.agents == ["panda"] and len(ro.outcome) == 9
    rolled = ro.outcome == ro.manifest["outcomes"].index("rolled")
    for i, code in enumerate(ro.object):
        direction = ro.manifest["directions"][int(ro.extras["direction"][i, 0])]
        expected = direction in ro.manifest["objects"][code]["params"]["rolling"]
        assert rolled[i] == expected, (ro.manifest["objects"][code]["name"], direction)
    assert ro.extras["max_contact_force"].max() < 40.0 and ro.extras["table_penetration"].max() < 0.003
    # the Panda's store merges with a default one: its push joins the action table and the config's
    # [actions.*], and every row keeps its action
    default = tmp_path / "default-roll.zarr"
    run_cli("collect", "roll", "-k", "1", "--objects", "sphere", "--directions", "left", "--out", str(default), "-q", check_rc=0)
    merged = tmp_path / "roll3.zarr"
    run_cli("dataset", "merge", str(default), str(out), "--out", str(merged), check_rc=0)
    both = load_rollouts(merged)
    assert both.agents == ["kuka", "ur10", "panda"] and set(both.manifest["config"]["actions"]) == set(both.manifest["actions"])
    acted = {(both.agents[a], both.manifest["actions"][c]) for a, c in zip(both.agent, both.action)}
    assert acted == {("kuka", "push"), ("ur10", "push_fingers"), ("ur10", "push_palm"), ("panda", "push_panda")}
