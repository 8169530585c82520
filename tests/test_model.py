"""The blended CNMP on small real collections: training lowers the NLL, more given channels
reconstruct better, resume is bit for bit, checkpoints are atomic and never unpickled, and query /
transfer refuse bad input with exit 2."""

import json
import shutil

import numpy as np
import pytest

from conftest import run_cli

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier

TINY = """
[model]
latent = 32
hidden = 64
layers = 3
conv_channels = [8, 16, 16]
[train]
steps = 400
batch_size = 32
lr = 0.002
eval_every = 100
checkpoint_every = 200
latents_every = 200
threads = 1
"""


@pytest.fixture(scope="session")
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="session")
def grasp_run(small_grasp, tiny_config, tmp_path_factory):
    """A tiny model trained on the small grasp collection through the CLI."""
    out = tmp_path_factory.mktemp("runs") / "grasp"
    proc = run_cli("train", str(small_grasp), "--out", str(out), "--config", str(tiny_config), "-q", check_rc=0)
    assert "checkpoint" in proc.stdout
    return out


def test_training_lowers_nll_and_writes_the_run(grasp_run):
    log = [json.loads(line) for line in (grasp_run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [100, 200, 300, 400]
    assert log[-1]["loss"] < log[0]["loss"] - 0.5
    assert set(log[-1]["rms"]) == {"train", "test"}  # held-out objects are evaluated
    assert set(log[-1]["rms"]["test"]) == {"object", "effect", "ur10", "baxter"}
    assert (grasp_run / "latest").read_text().strip() == "ckpt-00000400"
    assert sorted(p.name for p in grasp_run.glob("ckpt-*")) == ["ckpt-00000200", "ckpt-00000400"]
    lat = np.load(grasp_run / "latents" / "step-00000400.npz")
    assert lat["latent"].shape[1] == 32 and len(lat["latent"]) == len(lat["key_object"])
    meta = json.loads((grasp_run / "ckpt-00000400" / "meta.json").read_text())
    assert meta["step"] == 400 and meta["dataset"]["hash"] and set(meta["norm"]) >= {"object", "effect", "ur10"}
    assert set(meta["ambiguity"]) == {"object", "effect", "ur10", "baxter"}


def test_all_channels_reconstruct_better_than_one(grasp_run):
    from affcli.evaluation.tables import errors_by_configuration, session_for

    s = session_for(grasp_run)
    errors = errors_by_configuration(s, "train")
    std = {c: float(s.evaluator.norm.std[c].mean()) if c != "object" else 1.0 for c in s.model.names}
    total = {config: sum(e[c] / std[c] for c in e) for config, e in errors.items()}  # normalised, summed
    singles = [total[c] for c in s.model.names]
    everything = total["+".join(s.model.names)]
    # the given image is reconstructed better than one inferred from a trajectory, and over all
    # channels the full query beats the single-channel ones on average
    assert errors["+".join(s.model.names)]["object"] < errors["effect"]["object"]
    assert everything < np.mean(singles), (everything, singles)


def test_resume_is_bit_for_bit(small_insert, tiny_config, tmp_path):
    from safetensors.numpy import load_file

    straight, split = tmp_path / "straight", tmp_path / "split"
    common = ["--config", str(tiny_config), "-q"]
    # fresh interpreters, each with its own str hash seed: an order that depends on it (a resumed run
    # once saw its evaluation sets in another order) must show here (tests/cli_server.py)
    run_cli("train", str(small_insert), "--out", str(straight), "--steps", "40", *common, check_rc=0, fresh=True)
    run_cli("train", str(small_insert), "--out", str(split), "--steps", "20", *common, check_rc=0, fresh=True)
    run_cli("train", str(small_insert), "--out", str(split), "--steps", "40", "--resume", *common, check_rc=0, fresh=True)
    a = load_file(straight / "ckpt-00000040" / "model.safetensors")
    b = load_file(split / "ckpt-00000040" / "model.safetensors")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    opt_a = load_file(straight / "ckpt-00000040" / "optim.safetensors")
    opt_b = load_file(split / "ckpt-00000040" / "optim.safetensors")
    assert all(np.array_equal(opt_a[k], opt_b[k]) for k in opt_a)
    # and what is computed from the evaluation sets: the stored ambiguity thresholds and the logged
    # held-out errors (a resumed run once saw its evaluation sets in another order)
    meta_a, meta_b = (json.loads((r / "ckpt-00000040" / "meta.json").read_text()) for r in (straight, split))
    assert meta_a["ambiguity"] == meta_b["ambiguity"]
    last_a, last_b = (json.loads((r / "metrics.jsonl").read_text().splitlines()[-1]) for r in (straight, split))
    assert last_a["step"] == last_b["step"] == 40 and last_a["rms"] == last_b["rms"]
    # an existing run is never silently replaced
    proc = run_cli("train", str(small_insert), "--out", str(split), *common)
    assert proc.returncode == 2 and "--resume" in proc.stderr


def test_weight_average_leaves_training_alone_and_resumes_bit_for_bit(small_insert, tiny_config, tmp_path):
    """[train] ema: the checkpoint's model is the weights' moving average, while the weights being
    trained (training.safetensors) are those of the same run without it, through a resume too."""
    from safetensors.numpy import load_file

    ema_config = tmp_path / "ema.toml"
    ema_config.write_text(tiny_config.read_text().replace("[train]\n", "[train]\nema = 0.9\n"))
    plain, straight, split = tmp_path / "plain", tmp_path / "straight", tmp_path / "split"
    run_cli("train", str(small_insert), "--out", str(plain), "--steps", "40", "--config", str(tiny_config), "-q", check_rc=0)
    common = ["--config", str(ema_config), "-q"]
    run_cli("train", str(small_insert), "--out", str(straight), "--steps", "40", *common, check_rc=0, fresh=True)
    run_cli("train", str(small_insert), "--out", str(split), "--steps", "20", *common, check_rc=0, fresh=True)
    run_cli("train", str(small_insert), "--out", str(split), "--steps", "40", "--resume", *common, check_rc=0, fresh=True)
    weights = load_file(plain / "ckpt-00000040" / "model.safetensors")
    for run in (straight, split):
        trained = load_file(run / "ckpt-00000040" / "training.safetensors")
        assert all(np.array_equal(weights[k], trained[k]) for k in weights)
    a = load_file(straight / "ckpt-00000040" / "model.safetensors")
    b = load_file(split / "ckpt-00000040" / "model.safetensors")
    assert all(np.array_equal(a[k], b[k]) for k in a)
    moved = [k for k in a if not np.array_equal(a[k], weights[k])]
    assert moved and all(np.isfinite(a[k]).all() for k in a)
    # the logged errors are the average's: not the plain run's
    last = [json.loads((r / "metrics.jsonl").read_text().splitlines()[-1]) for r in (plain, straight, split)]
    assert last[1]["rms"] == last[2]["rms"] != last[0]["rms"]


def test_checkpoints_survive_a_kill_and_refuse_corruption(grasp_run, tmp_path):
    from affcli import checkpoint

    run = tmp_path / "run"
    shutil.copytree(grasp_run, run)
    # a kill while writing leaves a temporary folder and maybe a half-written next checkpoint
    (run / ".ckpt-00000600.tmp-123").mkdir()
    (run / ".ckpt-00000600.tmp-123" / "meta.json").write_text("{")
    assert checkpoint.resolve(run).name == "ckpt-00000400"
    (run / "latest").write_text("ckpt-00000999\n")  # dangling pointer: newest complete one is used
    assert checkpoint.resolve(run).name == "ckpt-00000400"

    good = run / "ckpt-00000400"
    np.save(tmp_path / "img.npy", np.zeros((64, 64), np.float32))
    q = ("query", "--checkpoint", str(good), "--object", str(tmp_path / "img.npy"), "--want", "effect")
    assert run_cli(*q).returncode == 0
    # a pickle disguised as the weights must be refused, never executed
    import pickle

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    (good / "model.safetensors").write_bytes(pickle.dumps(Evil()))
    proc = run_cli(*q)
    assert proc.returncode == 2 and "corrupt" in proc.stderr and not marker.exists()
    (good / "meta.json").write_text("not json")
    proc = run_cli(*q)
    assert proc.returncode == 2 and "meta.json" in proc.stderr and "Traceback" not in proc.stderr


def test_query_short_form_and_bad_inputs(grasp_run, small_grasp, tmp_path, cli):
    # the user's short form against the newest checkpoint under ./checkpoints
    (tmp_path / "checkpoints").mkdir()
    shutil.copytree(grasp_run, tmp_path / "checkpoints" / "grasp")
    files = tmp_path / "in"
    run_cli("dataset", "export", str(small_grasp), "-r", "3", "-o", str(files), check_rc=0)
    proc = run_cli("query", "--object", str(files / "object.png"), "--effect", str(files / "effect.npy"),
                   "--want", "ur10", "--out", str(tmp_path / "out"), cwd=tmp_path, check_rc=0)
    assert "checkpoints/grasp" in proc.stderr
    assert np.load(tmp_path / "out" / "ur10.npy").shape == (100, 7)
    assert np.load(tmp_path / "out" / "ur10_std.npy").min() > 0
    summary = json.loads((tmp_path / "out" / "query.json").read_text())
    assert summary["weights"] == {"object": 0.5, "effect": 0.5} and "ambiguous" in summary["outputs"]["ur10"]

    proc = run_cli("query", "--effect", str(files / "effect_final.npz"), "--want", "all", "--json",
                   "--out", str(tmp_path / "out2"), cwd=tmp_path, check_rc=0)
    summary = json.loads(proc.stdout)  # stdout is pure JSON
    assert summary["given"] == ["effect"] and set(summary["wanted"]) == {"object", "effect", "ur10", "baxter"}
    import cv2

    png = cv2.imread(str(tmp_path / "out2" / "object.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16 and png.shape == (64, 64)

    np.save(tmp_path / "nan.npy", np.full((100, 3), np.nan))
    np.save(tmp_path / "wrong.npy", np.zeros((100, 5)))
    np.save(tmp_path / "small.npy", np.zeros((32, 32)))
    bad = {
        "wrong shape": (["--effect", str(tmp_path / "wrong.npy")], "(n, 3)"),
        "nan": (["--effect", str(tmp_path / "nan.npy")], "NaN"),
        "unknown agent": (["--agent", f"kuka={files / 'effect.npy'}"], "unknown agent"),
        "missing file": (["--object", str(tmp_path / "missing.png")], "no such file"),
        "other size": (["--object", str(tmp_path / "small.npy")], "(64, 64)"),
        "nothing given": ([], "at least one"),
        "bad weights": (["--effect", str(files / "effect.npy"), "--weights", "object=1"], "not a given channel"),
        "unknown want": (["--effect", str(files / "effect.npy"), "--want", "kuka"], "unknown wanted"),
    }
    for what, (args, msg) in bad.items():
        proc = cli("query", *args, "--want", "effect", cwd=tmp_path)
        assert proc.returncode == 2 and msg in proc.stderr and "Traceback" not in proc.stderr, what
    proc = cli("query", "--effect", str(files / "effect.npy"), "--want", "effect", cwd=tmp_path / "in")
    assert proc.returncode == 2 and "no checkpoint" in proc.stderr


def test_transfer_continues_with_replay(grasp_run, tmp_path):
    from safetensors.numpy import load_file

    demo = tmp_path / "demo.zarr"
    run_cli("collect", "grasp", "--objects", "cuboid_36", "--agents", "baxter", "-k", "2", "--out", str(demo), "-q", check_rc=0)
    out = tmp_path / "transfer"
    run_cli("transfer", str(grasp_run), "--demo", str(demo), "--steps", "30", "--out", str(out), "-q", check_rc=0)
    meta = json.loads((out / "ckpt-00000030" / "meta.json").read_text())
    assert meta["parent"]["step"] == 400 and meta["parent"]["path"].endswith("ckpt-00000400")
    assert [s["rows"] for s in meta["sources"]] == ["all", "train"] and meta["replay_ratio"] == 0.5
    assert "demo" in json.loads((out / "metrics.jsonl").read_text().splitlines()[-1])["rms"]
    before = load_file(grasp_run / "ckpt-00000400" / "model.safetensors")
    after = load_file(out / "ckpt-00000030" / "model.safetensors")
    assert any(not np.array_equal(before[k], after[k]) for k in before)
    proc = run_cli("transfer", str(grasp_run), "--demo", str(tmp_path / "none.zarr"), "--out", str(tmp_path / "t2"), "-q")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    proc = run_cli("transfer", str(grasp_run), "--demo", str(demo), "--replay-ratio", "1.5", "--out", str(tmp_path / "t3"), "-q")
    assert proc.returncode == 2 and "replay-ratio" in proc.stderr


def _bench(script: str, *args: str) -> dict:
    """Run a benchmarks/ script in a fresh interpreter; its JSON result (no timing is asserted)."""
    import subprocess
    import sys

    from conftest import REPO

    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / script), *args],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_query_benchmark_runs_in_its_smallest_setting(grasp_run, small_grasp):
    """Smoke tests in the smallest settings, so that the benchmark scripts do not rot."""
    res = _bench("bench_query.py", "--checkpoint", str(grasp_run), "--dataset", str(small_grasp),
                 "--repeats", "3", "--batch", "10", "--cold-repeats", "1")
    assert {"trajectory_query", "image_query", "batch", "cold_help", "cold_query"} <= set(res)


def test_train_benchmark_runs_in_its_smallest_setting(small_insert):
    res = _bench("bench_train.py", "--dataset", str(small_insert), "--seconds", "1")
    assert res["batched"]["steps"] > 0 and res["batch1_reference"]["steps"] > 0 and res["tuples_per_s_ratio"] > 0
    widths = _bench("bench_train.py", "--dataset", str(small_insert), "--widths", "16,32,32x4", "--seconds", "0.5", "--repeats", "2")
    assert {k: len(v) for k, v in widths["steps_per_s"].items()} == {"16": 2, "32": 2, "32x4": 2} and widths["time_per_step_vs_first"]["16"] == 1.0


def test_collect_benchmark_runs_in_its_smallest_setting():
    res = _bench("bench_collect.py", "--scenario", "insert", "-k", "1")
    assert res["raw_physics_reference"]["steps_per_rollout"] > 0 and res["raw_physics_reference"]["renders_per_rollout"] == 1
    assert res["collect_1_worker"]["rollouts"] == res["collect_2_workers"]["rollouts"] == 10


def test_memory_benchmark_runs_in_its_smallest_setting():
    res = _bench("bench_memory.py", "-k", "1", "--steps", "5")
    assert all(res[c]["tree_peak_mib"] >= res[c]["largest_process_mib"] > 50 for c in ("collect", "train", "query"))
