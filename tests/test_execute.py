"""Executing actions in simulation (`affcli execute`, each scenario's `execute`) on small real runs:
a recorded action played through `execute` reproduces its rollout's outcome in every scenario (the
start state, the time base, the guard and the measurement are the collection's own); generated
cross-embodiment actions are executed and scored; --pick resolves roll's ambiguous UR10 action;
bad input is one line and exit 2."""

import json

import numpy as np
import pytest

from conftest import run_cli
from test_model import TINY

pytestmark = pytest.mark.heavy  # real collections, training and physics: not in the fast tier


def replayed(store, every: int = 1) -> list[tuple[int, int, float]]:
    """(recorded outcome, executed outcome, effect RMS) of every `every`-th row's own recorded action
    played by its scenario's `execute` from the row's seed."""
    from affcli.data.store import DatasetStore
    from affcli.data.tuples import load_rollouts
    from affcli.sim import scenarios
    from affcli.sim.control import AgentFactory
    from affcli.sim.scenarios.common import resample
    from affcli.sim.world import World

    ro, seeds = load_rollouts(store), DatasetStore.open(store).read("seed")
    m = ro.manifest
    mod = scenarios.module(m["scenario"])
    world = World()
    agents = AgentFactory(world)
    out = []
    try:
        for r in range(0, ro.n, every):
            agent = ro.agents[ro.agent[r]]
            item = {"agent": agent, "action": m["actions"][ro.action[r]], "object": int(ro.object[r]), "rep": 0,
                    **(mod.item_extras({k: v[r] for k, v in ro.extras.items()}) if hasattr(mod, "item_extras") else {})}
            world.reset()
            got = mod.execute(world, m["config"], item, np.random.default_rng(int(seeds[r])), agents.load, ro.joints[agent][r])
            agents.release()
            rms = float(np.sqrt(np.mean((resample(got.effect, ro.effect.shape[1]) - ro.effect[r]) ** 2)))
            out.append((int(ro.outcome[r]), got.outcome, rms))
    finally:
        world.close()
    return out


@pytest.fixture(scope="module")
def roll_run(tmp_path_factory):
    """A small roll collection (the rolling sphere, the lying cylinder, the held-out cone; 2 rollouts
    per push) and a small model trained on the sphere only: the cylinder is unseen, like the cone."""
    root = tmp_path_factory.mktemp("execute")
    data, run = root / "roll.zarr", root / "run"
    run_cli("collect", "roll", "-k", "2", "--objects", "sphere", "--objects", "cylinder_lying_along", "--objects", "cone",
            "--out", str(data), "-q", check_rc=0)
    (root / "cfg.toml").write_text(TINY)
    run_cli("train", str(data), "--out", str(run), "--config", str(root / "cfg.toml"), "--objects", "sphere", "-q", check_rc=0)
    return data, run


def test_a_recorded_roll_action_executed_reproduces_its_rollout(roll_run):
    data, _ = roll_run
    res = replayed(data, every=2)  # both agents, every push, every object
    assert all(a == b for a, b, _ in res), res
    assert np.median([r for *_, r in res]) < 0.002  # m: the same pushes, the same motion


def test_a_recorded_insert_and_grasp_action_executed_reproduces_its_outcome(small_insert, small_grasp):
    for store, effect_tol in ((small_insert, None), (small_grasp, 0.01)):
        res = replayed(store, every=3)  # every agent and object: the plan cycles through them
        assert all(a == b for a, b, _ in res), (store, res)
        if effect_tol is not None:  # insert's force after contact hinges on sub-mm differences of where the guard stops
            assert np.median([r for *_, r in res]) < effect_tol


def test_execute_scores_cross_embodiment_and_pick_resolves_the_ambiguity(roll_run, tmp_path):
    from affcli.data.tuples import load_rollouts

    data, run = roll_run
    ro = load_rollouts(data)
    out = tmp_path / "ex"
    run_cli("execute", str(run), "--agent", "ur10", "--from", "kuka", "--out", str(out), "-q", check_rc=0)
    res = json.loads((out / "execution.json").read_text())
    # every held-out kuka rollout (the cone, and the cylinder the run never trained on) is one query
    names = [o["name"] for o in ro.manifest["objects"]]
    kuka_unseen = [r for r in range(ro.n) if ro.agents[ro.agent[r]] == "kuka" and names[ro.object[r]] != "sphere"]
    assert sorted(r["row"] for r in res["results"]) == kuka_unseen
    assert {r["object"] for r in res["results"]} == {"cone", "cylinder_lying_along"}
    assert all(r["outcome"] in ro.manifest["outcomes"] and r["action"] in ("push_fingers", "push_palm") for r in res["results"])
    # beforehand, the model says whether the ur10's action causes the requested outcome (thresholds of the run)
    assert all(isinstance(r["feasible"], bool) for r in res["results"])
    total = res["table"][-1]
    assert total["object"] == "all" and total["n"] == len(kuka_unseen) and 0 <= total["success_rate"] <= 1
    assert "| **all** |" in (out / "execution.md").read_text()
    # --pick replaces every flagged action by one recorded UR10 action's adaptation, and says which
    run_cli("execute", str(run), "--agent", "ur10", "--from", "kuka", "--pick", "--out", str(tmp_path / "pick"), "-q", check_rc=0)
    picked = json.loads((tmp_path / "pick" / "execution.json").read_text())["results"]
    for r in picked:
        assert (r["picked"] is not None) == r["ambiguous"]
        if r["picked"] is not None:
            assert ro.agents[ro.agent[r["picked"]]] == "ur10" and names[ro.object[r["picked"]]] == "sphere"  # a training action
    # query reports the same check for a wanted agent: can it cause the effect asked for at all?
    from affcli import checkpoint

    thresholds = checkpoint.load_record(run).feasibility
    assert set(thresholds) == {"kuka", "ur10"} and all(v > 0 for v in thresholds.values())
    np.save(tmp_path / "kuka.npy", ro.joints["kuka"][kuka_unseen[0]])
    np.save(tmp_path / "obj.npy", ro.depth[kuka_unseen[0]])
    proc = run_cli("query", "-c", str(run), "--object", str(tmp_path / "obj.npy"), "--agent", f"kuka={tmp_path / 'kuka.npy'}",
                   "--want", "ur10", "--json", check_rc=0)
    f = json.loads(proc.stdout)["feasibility"]["ur10"]
    assert f["threshold"] == pytest.approx(thresholds["ur10"]) and f["feasible"] == (f["distance"] <= f["threshold"])
    # the effect source, one row, as JSON on stdout
    proc = run_cli("execute", str(run), "--agent", "kuka", "--from", "effect", "--index", str(kuka_unseen[0]), "--json", check_rc=0)
    assert [r["row"] for r in json.loads(proc.stdout)["results"]] == [kuka_unseen[0]]


def test_execute_bad_input_is_one_line_and_exit_2(roll_run, small_grasp, tmp_path, cli):
    from affcli.data.tuples import load_rollouts

    data, run = roll_run
    ro = load_rollouts(data)
    names = [o["name"] for o in ro.manifest["objects"]]
    trained = next(r for r in range(ro.n) if ro.agents[ro.agent[r]] == "kuka" and names[ro.object[r]] == "sphere")
    cases = [
        (["--agent", "franka"], "is not an agent of this model"),
        (["--agent", "ur10", "--from", "ur10"], "the source agent is the agent to generate"),
        (["--agent", "ur10", "--from", "baxter"], "--from 'baxter'"),
        (["--agent", "ur10", "--dataset", str(small_grasp)], "is a grasp store"),
        (["--agent", "ur10", "--index", "100000"], "out of range"),
        (["--agent", "ur10", "--from", "kuka", "--index", str(trained)], "is not a held-out rollout of kuka"),
        (["--agent", "ur10", "--limit", "0"], "--limit must be ≥ 1"),
        (["--agent", "ur10", "--dataset", str(tmp_path / "none.zarr")], "does not exist"),
    ]
    for args, text in cases:
        proc = cli("execute", str(run), *args, "--out", str(tmp_path / "o"), "-q")
        assert proc.returncode == 2 and text in proc.stderr, (args, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()
