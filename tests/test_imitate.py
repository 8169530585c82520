"""`affcli imitate` on a tiny real run: a small move collection and demo store (real CLI), a tiny
model trained on it; imitation executes end to end and writes its table, a recorded action replays
to its recorded effect, ambiguous actions are refused, clipping is reported, bad input exits 2."""

import json
import shutil

import numpy as np
import pytest
import torch

from conftest import run_cli
from test_model import TINY  # the tiny model and train settings (threads = 1)
from test_move import quick_config

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier


@pytest.fixture(scope="module")
def move_run(tmp_path_factory):
    """(robot store, demo store, run folder): 2 robot rollouts and 1 demo per object, 200 steps."""
    root = tmp_path_factory.mktemp("imitate")
    robot, demos, run, cfg = root / "move.zarr", root / "demos.zarr", root / "run", quick_config(root)
    # one worker: every worker calibrates the strikes before its first rollout (the same data either way)
    run_cli("collect", "move", "--config", str(cfg), "-k", "2", "--out", str(robot), "-q", "-j", "1", check_rc=0)
    run_cli("collect", "move", "--config", str(cfg), "--demos", "-k", "1", "--out", str(demos), "-q", "-j", "1", check_rc=0)
    (root / "tiny.toml").write_text(TINY)
    run_cli("train", str(robot), "--out", str(run), "--config", str(root / "tiny.toml"), "--steps", "200", "-q", check_rc=0)
    return robot, demos, run


def test_all_executes_and_writes_the_table(move_run, tmp_path):
    _, demos, run = move_run
    out = tmp_path / "all"
    proc = run_cli("imitate", "-c", str(run), "--demo", str(demos), "--all", "--out", str(out), "-q", check_rc=0)
    assert "success" in proc.stdout and "cylinder_lying" in proc.stdout  # the rich table
    res = json.loads((out / "imitation.json").read_text())
    rows = {t["object"]: t for t in res["table"]}
    assert set(rows) == {"cube", "cylinder_upright", "sphere", "cylinder_lying", "all non-rollable", "all rollable", "all"}
    assert rows["all"]["n"] == 4 and rows["all rollable"]["n"] == 2
    for r in res["results"]:
        assert r["executed"] and not r["refused"]
        # scored from the simulated object's real final position against the demonstrated one
        err = np.linalg.norm(np.subtract(r["final"][:2], r["demo_final"][:2]))
        assert r["error"] == pytest.approx(err, abs=1e-6)
        assert r["success"] == (r["error"] < 0.03)
        assert r["rolled"] == (r["travel_after_contact"] > 0.03)
        assert r["behaviour_ok"] == (r["rolled"] == (r["kind"] == "strike"))
        assert 3.5 < r["duration"] < 20
    assert rows["all"]["success"] == sum(r["success"] for r in res["results"])
    md = (out / "imitation.md").read_text()
    assert "| object | class | n | success (< 3 cm)" in md and "## Per demo" in md


def test_recorded_action_replays_to_its_effect(move_run):
    """The execution path itself: a stored robot rollout's joints (T = 100, commanded), played with
    the duration read from them, bring the object where the recording says it went."""
    from affcli import imitation as im
    from affcli.sim.control import AgentFactory
    from affcli.sim.world import World

    torch.set_num_threads(1)
    rollouts, cfg = im.load_demos(move_run[0])  # robot rollouts: same layout as demos
    from affcli.data.store import DatasetStore

    joints = DatasetStore.open(move_run[0]).read("joints/xarm7").astype(float)
    with World() as world:
        agents = AgentFactory(world)
        for i in (0, 2, 4, 6):  # cube, cylinder_upright (push), sphere, cylinder_lying (strike)
            demo, q = rollouts[i], joints[i]
            ex = im.run_execution(world, agents, demo, q, im.playback_duration(q, cfg))
            err = np.linalg.norm(ex.final[:2] - (ex.start + demo.effect[-1])[:2])
            moved = np.linalg.norm(demo.effect[-1, :2])
            # measured: pushes within 0.1 mm, strikes within 2 cm over 10-25 cm of rolling
            assert moved > 0.08 and err < (0.005 if demo.kind == "push" else 0.03), (demo.object, err)
            assert (ex.travel_after_contact > im.ROLLED) == (demo.kind == "strike")


def test_one_demo_video_csv_json(move_run, tmp_path):
    import cv2

    _, demos, run = move_run
    out, video = tmp_path / "one", tmp_path / "vid" / "demo2.mp4"
    proc = run_cli("imitate", "-c", str(run), "--demo", str(demos), "--index", "2", "--video", str(video),
                   "--video-fps", "5", "--out", str(out), "--export-rate", "50", "--json", check_rc=0)
    res = json.loads(proc.stdout)
    r = res["results"][0]
    assert r["index"] == 2 and r["object"] == "sphere" and r["executed"]
    cap = cv2.VideoCapture(str(video))
    assert cap.isOpened() and cap.get(cv2.CAP_PROP_FRAME_COUNT) >= 5 * r["duration"]
    ok, frame = cap.read()
    assert ok and frame.shape == (300, 800, 3) and frame.std() > 10  # two rendered panels, not blank
    still = cv2.imread(str(video.with_suffix(".png")))
    assert still.shape == (300, 800, 3)
    lines = (out / "xarm7_joints.csv").read_text().splitlines()
    assert lines[0] == "t,j1,j2,j3,j4,j5,j6,j7"
    csv = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    assert csv[0, 0] == 0 and csv[-1, 0] == pytest.approx(r["duration"], abs=1e-5)
    np.testing.assert_allclose(np.diff(csv[:-1, 0]), 1 / 50, atol=1e-5)
    action = np.load(out / "xarm7.npy")
    np.testing.assert_allclose(csv[0, 1:], action[0, :7], atol=1e-5)  # the generated trajectory, in rad
    np.testing.assert_allclose(csv[-1, 1:], action[-1, :7], atol=1e-5)


def _with_threshold(run, tmp_path, value: float, feasibility: float | None = None, name: str = "run-thr"):
    """A copy of the run whose stored xarm7 ambiguity threshold is `value` (and feasibility threshold
    `feasibility`, unless None)."""
    copy = tmp_path / name
    shutil.copytree(run, copy)
    ckpt = copy / (copy / "latest").read_text().strip()
    meta = json.loads((ckpt / "meta.json").read_text())
    original = meta["ambiguity"]["xarm7"]
    meta["ambiguity"]["xarm7"] = value
    if feasibility is not None:
        meta["feasibility"]["xarm7"] = feasibility
    (ckpt / "meta.json").write_text(json.dumps(meta))
    return copy, original


def test_ambiguous_action_is_refused_unless_forced(move_run, tmp_path):
    from affcli import imitation as im

    torch.set_num_threads(1)
    _, demos, run = move_run
    plain = im.imitate(im.ImitateConfig(checkpoint=run, demo=demos, index=0)).results[0]
    stored, cfg = im.load_demos(demos)
    dist = im.generate(im.load_predictor(run), [im.demo_given(stored[0], 1)], cfg)[0].feasibility_distance
    # this std is now "ambiguous", and the model predicts the action misses the demo's effect
    strict, original = _with_threshold(run, tmp_path, plain.mean_std_norm / 2, feasibility=dist / 2)
    assert plain.ambiguity_threshold == pytest.approx(original) and not plain.ambiguous and plain.executed
    proc = run_cli("imitate", "-c", str(strict), "--demo", str(demos), "--index", "0")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "ambiguous" in proc.stderr and "--force" in proc.stderr
    assert "misses the effect" in proc.stderr
    # ambiguous, but predicted to cause the effect: the mean is one valid choice and is executed
    loose, _ = _with_threshold(run, tmp_path, plain.mean_std_norm / 2, feasibility=dist * 2, name="run-loose")
    kept = im.imitate(im.ImitateConfig(checkpoint=loose, demo=demos, index=0)).results[0]
    assert kept.ambiguous and kept.feasible and kept.executed and not kept.refused
    assert kept.error == pytest.approx(plain.error)
    forced = im.imitate(im.ImitateConfig(checkpoint=strict, demo=demos, index=0, force=True)).results[0]
    assert forced.ambiguous and forced.executed and forced.error == pytest.approx(plain.error)
    # over a whole store, the ambiguous ones are listed as refused, not executed, and count as failures
    out = im.imitate(im.ImitateConfig(checkpoint=strict, demo=demos, all=True))
    refused = [r.index for r in out.results if r.refused]
    assert 0 in refused and all(not r.executed and not r.success for r in out.results if r.refused)
    assert {t["object"]: t for t in out.table}["all"]["refused"] == len(refused)
    assert any("not executed" in n and "ambiguous" in n for n in out.notes)


def test_joint_limit_clipping_is_reported(move_run, monkeypatch):
    from affcli import imitation as im
    from affcli.sim.control import AgentFactory
    from affcli.sim.world import World

    torch.set_num_threads(1)
    lower, upper, names = im.joint_limits()
    rollouts, cfg = im.load_demos(move_run[0])
    from affcli.data.store import DatasetStore

    q = DatasetStore.open(move_run[0]).read("joints/xarm7")[0].astype(float)
    beyond = q.copy()
    beyond[40:52, 3] = upper[3] + 0.25  # joint4 past its upper limit in 12 samples
    beyond[:, 7] = 1.02  # the closure a little past "closed" everywhere
    clipped, clip = im.clip_to_limits(beyond, lower, upper, names)
    assert (clip.samples, clip.values) == (12, 12) and clip.joints == {"joint4": pytest.approx(0.25)}
    assert clip.closure_samples == 100 and clip.closure_excess == pytest.approx(0.02)
    assert np.all(clipped >= lower) and np.all(clipped <= upper) and clipped[45, 3] == upper[3]
    assert "clipped 12 arm joint values in 12 of 100 samples" in clip.describe(100) and "joint4 by up to 0.25 rad" in clip.describe(100)
    with World() as world:  # what is executed is the clipped action
        ex = im.run_execution(world, AgentFactory(world), rollouts[0], clipped, im.playback_duration(clipped, cfg))
    assert ex.executed[:, 3].max() <= upper[3] + 1e-3

    # through the command: with joint1 narrowed to ±0.01 rad the model's action is clipped, and said so
    narrow_lo, narrow_hi = lower.copy(), upper.copy()
    narrow_lo[0], narrow_hi[0] = -0.01, 0.01
    monkeypatch.setattr(im, "joint_limits", lambda: (narrow_lo, narrow_hi, names))
    out = im.imitate(im.ImitateConfig(checkpoint=move_run[2], demo=move_run[1], index=1))
    r = out.results[0]
    assert r.executed and r.clip.samples > 0 and "joint1" in r.clip.joints
    assert any("joint1 by up to" in n for n in out.notes)
    assert np.all(np.abs(out.generated.action[:, 0]) <= 0.01)


def _fails_cleanly(cli, *args):
    proc = cli(*args)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0, proc.stderr
    assert proc.stderr.startswith("affcli: error: ")
    return proc.stderr


def test_bad_input_exits_2(move_run, small_insert, tmp_path, cli):
    import cv2

    robot, demos, run = move_run
    assert "does not exist" in _fails_cleanly(cli, "imitate", "-c", str(run), "--demo", str(tmp_path / "none.zarr"))
    assert "out of range" in _fails_cleanly(cli, "imitate", "-c", str(run), "--demo", str(demos), "--index", "4")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.full((32, 32), 500, np.uint16))
    np.savez(tmp_path / "final.npz", t=np.array([1.0]), y=np.array([[0.1, 0.0, 0.0]]))
    assert "expects (64, 64)" in _fails_cleanly(cli, "imitate", "-c", str(run), "--object", str(small), "--effect", str(tmp_path / "final.npz"))
    assert "start state" in _fails_cleanly(cli, "imitate", "-c", str(run), "--object", str(small), "--effect",
                                           str(tmp_path / "final.npz"), "--execute")
    # a real checkpoint of another scenario (insert: ur10 only)
    other = tmp_path / "insert-run"
    (tmp_path / "t.toml").write_text(TINY)
    run_cli("train", str(small_insert), "--out", str(other), "--config", str(tmp_path / "t.toml"), "--steps", "10", "-q", check_rc=0)
    assert "no xarm7 channel" in _fails_cleanly(cli, "imitate", "-c", str(other), "--demo", str(demos))


def test_nearest_rollout_replays_the_retrieved_recording(move_run, tmp_path):
    """The retrieval baseline (`--nearest-rollout`): each demo is answered by the recorded action of
    the training rollout of its object with the nearest final displacement, executed like a model's."""
    from affcli.data.tuples import load_rollouts
    from affcli.imitation import load_demos
    from affcli.imitation.retrieve import retrieve

    robot, demos, _ = move_run
    out = tmp_path / "nearest"
    run_cli("imitate", "--nearest-rollout", str(robot), "--demo", str(demos), "--all", "--out", str(out), "-q", check_rc=0)
    res = json.loads((out / "imitation.json").read_text())
    assert all(r["executed"] and not r["refused"] for r in res["results"])
    assert "nearest training rollout" in res["checkpoint"]
    ro = load_rollouts(robot)
    names = np.array([o["name"] for o in ro.manifest["objects"]])[ro.object]
    chosen, cfg = load_demos(demos)
    for d, g in zip(chosen, retrieve(robot, chosen, cfg)):
        rows = np.flatnonzero(ro.train_mask() & (names == d.object))
        best = rows[np.argmin(np.linalg.norm(ro.effect[rows, -1, :2] - d.effect[-1, :2], axis=1))]
        assert np.array_equal(g.action, ro.joints["xarm7"][best])
    for args in (["--nearest-rollout", str(robot), "--object", "x.npy", "--effect", "y.npz"],
                 ["--nearest-rollout", str(robot), "-c", "somewhere", "--demo", str(demos)]):
        proc = run_cli("imitate", *args)
        assert proc.returncode == 2 and proc.stderr.count("affcli: error:") == 1 and "Traceback" not in proc.stderr


def _without_durations(store, out):
    """A copy of `store` as stores were written before the `duration` array (its folder and its
    manifest entry removed): the fixed-length case."""
    shutil.copytree(store, out)
    shutil.rmtree(out / "rollouts" / "duration")
    meta = json.loads((out / "zarr.json").read_text())
    del meta["attributes"]["affcli"]["arrays"]["duration"]
    (out / "zarr.json").write_text(json.dumps(meta))
    return out


def test_real_durations_are_recorded_predicted_and_played(move_run, tmp_path):
    """The store records each rollout's real duration; a model trained on it predicts the duration
    of what it generates, `query` writes time stamps, `eval` scores the durations, `imitate` plays
    the predicted duration; a store without durations trains a fixed-length model, as before."""
    from affcli import imitation as im
    from affcli.data.tuples import load_rollouts

    robot, demos, run = move_run
    # trained at move's own default, the loss on the actions' speed (model/config.py: SCENARIO_MODEL_DEFAULTS)
    from affcli import checkpoint
    assert checkpoint.load(run).record.model.velocity_loss == 1.0
    assert any("velocity/xarm7" in line for line in (run / "metrics.jsonl").read_text().splitlines())
    ro = load_rollouts(robot)
    rows, cfg = im.load_demos(robot)
    # the recorded sample count over the control rate; the estimate read off the trajectory (when
    # the arm comes to rest) agrees with it for strikes and runs short for pushes, whose cosine
    # deceleration fades out slowly (docs/imitation.md, step 5: -1.5 ... +1.1 % and -6 ... -13 %)
    rest = np.array([im.playback_duration(q.astype(float), cfg) for q in ro.joints["xarm7"]]) / ro.duration - 1
    strike = np.array([r.kind == "strike" for r in rows])
    assert strike.any() and (~strike).any()
    assert np.all(np.abs(rest[strike]) < 0.02) and np.all((rest[~strike] < -0.04) & (rest[~strike] > -0.16)), rest
    # query: the duration in query.json and the time stamps of every sample; --T resamples them
    run_cli("dataset", "export", str(robot), "--rollout", "2", "--out", str(tmp_path / "in"), check_rc=0)
    out = tmp_path / "q"
    run_cli("query", "-c", str(run), "--object", str(tmp_path / "in" / "object.png"), "--effect",
            str(tmp_path / "in" / "effect_final.npz"), "--want", "xarm7", "--T", "40", "--out", str(out), check_rc=0)
    q = json.loads((out / "query.json").read_text())["outputs"]["xarm7"]
    t = np.load(out / "xarm7_t.npy")
    assert t.shape == (40,) and t[0] == 0 and t[-1] == pytest.approx(q["duration_s"], rel=1e-6)
    assert 3.0 < q["duration_s"] < 10.0 and q["duration_std_s"] > 0
    # eval: a duration table per configuration
    ev = json.loads(run_cli("eval", str(run), "--split", "train", "--json", "--out", str(tmp_path / "ev"), check_rc=0).stdout)
    assert set(ev["duration_generation"]["all"]) == {"effect", "xarm7"}
    assert "Predicted durations" in (tmp_path / "ev" / "table.md").read_text()
    # imitate: the model's duration by default, the rest-based one on request
    model, rest_run = (json.loads(run_cli("imitate", "-c", str(run), "--demo", str(demos), "--index", "2", "--no-execute",
                                          "--json", "-q", "--duration", d, check_rc=0).stdout)["results"][0] for d in ("model", "rest"))
    assert model["duration"] == pytest.approx(json.loads(run_cli(
        "query", "-c", str(run), "--object", str(tmp_path / "in" / "object.png"), "--effect", str(tmp_path / "in" / "effect_final.npz"),
        "--want", "xarm7", "--json", check_rc=0).stdout)["outputs"]["xarm7"]["duration_s"], rel=0.5)
    assert model["duration"] != rest_run["duration"]
    # a store without durations: a fixed-length model (no duration heads, no time stamps), and
    # --duration model is refused in one line
    old = _without_durations(robot, tmp_path / "old.zarr")
    fixed = tmp_path / "fixed"
    run_cli("train", str(old), "--out", str(fixed), "--config", str(robot.parent / "tiny.toml"), "--steps", "20", "-q", check_rc=0)
    from safetensors.numpy import load_file

    plain = load_file(sorted(fixed.glob("ckpt-*"))[-1] / "model.safetensors")
    assert not any(k.startswith("durations.") for k in plain)
    # the duration heads are a read-out: trained on the same rows, every other weight is the
    # fixed-length model's, bit for bit
    timed = tmp_path / "timed"
    run_cli("train", str(robot), "--out", str(timed), "--config", str(robot.parent / "tiny.toml"), "--steps", "20", "-q", check_rc=0)
    both = load_file(sorted(timed.glob("ckpt-*"))[-1] / "model.safetensors")
    assert set(both) - set(plain) and all(np.array_equal(v, both[k]) for k, v in plain.items())
    out = tmp_path / "q-fixed"
    run_cli("query", "-c", str(fixed), "--object", str(tmp_path / "in" / "object.png"), "--effect",
            str(tmp_path / "in" / "effect_final.npz"), "--want", "xarm7", "--out", str(out), check_rc=0)
    assert not (out / "xarm7_t.npy").exists() and "duration_s" not in (out / "query.json").read_text()
    proc = run_cli("imitate", "-c", str(fixed), "--demo", str(demos), "--index", "0", "--no-execute", "--duration", "model")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "does not predict durations" in proc.stderr
    proc = run_cli("imitate", "-c", str(run), "--demo", str(demos), "--duration", "sometimes")
    assert proc.returncode == 2 and "--duration must be one of" in proc.stderr


def test_execute_plays_a_timed_models_predicted_duration(move_run, tmp_path):
    """`affcli execute` with a model that predicts durations plays each generated action over its
    predicted duration (recorded per result), and a scenario's `execute` plays exactly the duration
    it is given (one effect sample per control tick), or its own when given none."""
    from affcli.data.tuples import load_rollouts
    from affcli.sim import scenarios
    from affcli.sim.control import CONTROL_HZ, AgentFactory
    from affcli.sim.world import World

    robot, demos, run = move_run
    queries = tmp_path / "queries.zarr"  # the tiny store has no held-out rows: give it some
    run_cli("dataset", "split", str(robot), "--by", "row", "--test-fraction", "0.5", "--out", str(queries), check_rc=0)
    res = json.loads(run_cli("execute", str(run), "--agent", "xarm7", "--from", "object+effect", "--dataset", str(queries),
                             "--limit", "2", "--json", "-q", check_rc=0).stdout)
    assert len(res["results"]) == 2 and all(3.0 < r["duration"] < 10.0 for r in res["results"])
    ro = load_rollouts(robot)
    mod, cfg = scenarios.module("move"), ro.manifest["config"]
    action = ro.joints["xarm7"][0].astype(float)
    with World() as world:
        agents = AgentFactory(world)
        lengths = []
        for duration in (4.0, None):
            world.reset()
            item = {"agent": "xarm7", "action": "push", "object": int(ro.object[0]), "rep": 0, **mod.item_extras({k: v[0] for k, v in ro.extras.items()})}
            lengths.append(len(mod.execute(world, cfg, item, np.random.default_rng(0), agents.load, action, duration).effect))
            agents.release()
    assert lengths[0] == round(4.0 * CONTROL_HZ)
    assert lengths[1] == round(mod.playback_duration(action, cfg) * CONTROL_HZ)


def test_query_weights_blend_the_imitation_query(move_run):
    """--weights sets the object image's and the effect's share of the model's query (as `query
    --weights` does); bad weights, or weights for retrieval, are one line and exit 2."""
    from affcli import imitation as im

    robot, demos, run = move_run
    rows, cfg = im.load_demos(demos)
    predictor, givens = im.load_predictor(run), [im.demo_given(rows[1], 1)]
    w = {"object": 0.8, "effect": 0.2}
    equal, weighted = (im.generate(predictor, givens, cfg, weights=v)[0] for v in (None, w))
    assert not np.allclose(equal.mean, weighted.mean)
    # the feasibility check reads the requested effect with the weights that generated the action
    assert weighted.feasibility_distance == pytest.approx(
        predictor.feasibility_many(givens, im.AGENT, [weighted.action], weights=w)[0].distance, rel=1e-6)
    assert weighted.feasibility_distance != pytest.approx(
        predictor.feasibility_many(givens, im.AGENT, [weighted.action])[0].distance, rel=1e-6)
    for args, message in ((["-c", str(run), "--weights", "xarm7=1"], "not a given channel"),
                          (["--nearest-rollout", str(robot), "--weights", "object=1"], "retrieval")):
        proc = run_cli("imitate", *args, "--demo", str(demos), "--index", "1", "--no-execute")
        assert proc.returncode == 2 and message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
