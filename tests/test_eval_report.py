"""`affcli eval`, the baselines and `affcli report` on tiny real runs: the tables are complete and
shaped like the paper's, the baselines are real models, bad input exits 2."""

import csv
import json

import numpy as np
import pytest
import torch

from conftest import run_cli
from test_model import TINY  # noqa: F401  (the tiny model config, as text)

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier

STEPS = "60"


@pytest.fixture(scope="session")
def tiny_cfg(tmp_path_factory):
    path = tmp_path_factory.mktemp("evalcfg") / "tiny.toml"
    path.write_text(TINY.replace("eval_every = 100", "eval_every = 20"))
    return path


@pytest.fixture(scope="session")
def insert_report(small_insert, tiny_cfg, tmp_path_factory):
    """The whole report pipeline on the small insert collection: 2 seeds, every baseline."""
    root = tmp_path_factory.mktemp("report")
    proc = run_cli("report", "insert", "--dataset", str(small_insert), "--seeds", "2", "--steps", STEPS,
                   "--config", str(tiny_cfg), "--runs", str(root / "runs"), "--out", str(root / "out"),
                   "--draws", "2", check_rc=0, timeout=600)
    assert "report" in proc.stdout
    return root


def test_report_has_every_table_and_figure(insert_report):
    out = insert_report / "out"
    md = (out / "report.md").read_text()
    for section in ("## Our model, per input configuration (mean ± std over 2 seeds: 0, 1)", "The paper's table for this case:",
                    "## Against the baselines", "### 5 observation points per given trajectory", "### Whole given trajectories",
                    "The paper's Table IV", "## The paper's qualitative claims", "![latent PCA](img/latent-pca.png)",
                    "## Calibration of the std", "![calibration](img/calibration.png)", "## Executed in simulation"):
        assert section in md, section
    data = json.loads((out / "report.json").read_text())
    configs = ["object+effect+ur10", "object+effect", "object+ur10", "effect+ur10", "object", "effect", "ur10"]
    assert list(data["ours"]["all"]) == configs  # the paper's Table I columns, in its order
    for row in data["ours"]["all"].values():
        assert set(row) == {"object", "effect", "ur10"}
        assert all(v["seeds"] == 2 and np.isfinite(v["mean"]) and v["std"] >= 0 for v in row.values())
    assert set(data["ours"]) == {"all", "outcome=inserted", "outcome=not_inserted"}
    for obs, gen in data["generation_by_obs"].items():
        assert set(gen) == {"blended-cnmp", "concat-nll-notime", "concat-mse-notime", "concat-nll-time", "concat-mse-time", "knn"}
        assert all(set(g) == {"object", "effect", "ur10"} for g in gen.values())
    assert len(data["claims"]) == 2 and all(isinstance(c[1], bool) for c in data["claims"])
    pca = data["latent_pca"]
    assert pca["steps"][0] == 0 and len(pca["separation"]) == len(pca["steps"])
    # the UR10's action from the object + effect and from the effect, executed, for ours and knn
    assert set(data["execution"]) == {"ur10<-object+effect", "ur10<-effect"}
    for models in data["execution"].values():
        assert {"ours (seed 0)", "knn"} <= set(models)
        assert all(m["table"][-1]["object"] == "all" and 0 <= m["requested"] <= m["n"] for m in models.values())
    cal = data["calibration"]  # both seeds' coverage, raw and recalibrated, for every channel
    assert set(cal) == {"object", "effect", "ur10"} and all(set(v) == {"raw", "recalibrated"} for v in cal.values())
    assert all(0 <= v["raw"]["coverage_1sd"] <= v["raw"]["coverage_2sd"] <= 1 for v in cal.values())
    for img in ("latent-pca.png", "predictions-object.png", "predictions-object+effect+ur10.png", "calibration.png"):
        assert (out / "img" / img).stat().st_size > 5000
    assert (out / "runs" / "knn" / "table.md").exists() and (out / "runs" / "concat-mse-time-whole" / "table.csv").exists()


def test_report_resumes_without_training_again(insert_report, small_insert, tiny_cfg):
    before = {p: p.stat().st_mtime for p in (insert_report / "runs").glob("*/ckpt-*/meta.json")}
    proc = run_cli("report", "insert", "--dataset", str(small_insert), "--seeds", "2", "--steps", STEPS,
                   "--config", str(tiny_cfg), "--runs", str(insert_report / "runs"), "--out", str(insert_report / "out"),
                   "--draws", "2", check_rc=0)
    assert "training" not in proc.stderr
    assert {p: p.stat().st_mtime for p in (insert_report / "runs").glob("*/ckpt-*/meta.json")} == before


def test_report_refuses_runs_of_other_settings(insert_report, small_insert, tiny_cfg, tmp_path):
    """A run folder trained with other settings (an earlier default, another --config) is not reused
    as if it were this report's: one error line naming the settings, and no run touched."""
    other = tmp_path / "other.toml"
    other.write_text(tiny_cfg.read_text().replace("lr = 0.002", "lr = 0.003"))
    before = {p: p.stat().st_mtime for p in (insert_report / "runs").glob("*/ckpt-*/meta.json")}
    proc = run_cli("report", "insert", "--dataset", str(small_insert), "--seeds", "2", "--steps", STEPS,
                   "--config", str(other), "--runs", str(insert_report / "runs"), "--out", str(tmp_path / "out"),
                   "--draws", "2")
    assert proc.returncode == 2 and proc.stderr.count("affcli: error:") == 1, proc.stderr
    assert "blended-s0 holds a run trained with other settings" in proc.stderr and "train.lr" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()
    assert {p: p.stat().st_mtime for p in (insert_report / "runs").glob("*/ckpt-*/meta.json")} == before


def test_baselines_are_first_class_models(insert_report):
    runs = insert_report / "runs"
    for name, loss, time in (("concat-nll-notime", "nll", False), ("concat-mse-time", "mse", True)):
        meta = json.loads((runs / name / "latest").parent.joinpath((runs / name / "latest").read_text().strip(), "meta.json").read_text())
        assert meta["model_kind"] == "baseline-concat" and meta["baseline"] == {"loss": loss, "time": time}
        log = [json.loads(line) for line in (runs / name / "metrics.jsonl").read_text().splitlines()]
        assert log[-1]["step"] == int(STEPS) and log[-1]["loss"] < log[0]["loss"]  # it trains
    # the nearest neighbour returns a real training rollout: given a training tuple's own image and
    # effect, it finds that rollout and reproduces them exactly
    from affcli.evaluation.tables import evaluate

    res = evaluate(runs / "knn", split="train", draws=1, configs=[("object", "effect")], obs=100)
    row = res.groups["all"]["object+effect"]
    assert row["object"]["mean"] == pytest.approx(0.0, abs=1e-6) and row["effect"]["mean"] == pytest.approx(0.0, abs=1e-5)


def test_eval_cli_tables(insert_report, tmp_path):
    run = insert_report / "runs" / "blended-s0"
    out = tmp_path / "ev"
    proc = run_cli("eval", str(run), "--out", str(out), "--draws", "3", "--json", "--plot-given", "effect+ur10", check_rc=0)
    data = json.loads(proc.stdout)
    assert data["draws"] == 3 and data["obs"] == 5 and data["split"] == "test"
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert {r["given"] for r in rows} == set(data["groups"]["all"]) and len(data["groups"]["all"]) == 7
    assert all(float(r["rms_std"]) >= 0 for r in rows)
    assert (out / "predictions-effect+ur10.png").exists() and "| output \\ given |" in (out / "table.md").read_text()
    # stdout is a pipe here (as in a CI log or `| cat`): the tables come as plain markdown with numbers
    plain = run_cli("eval", str(run), "--out", str(tmp_path / "ev1"), "--draws", "3", check_rc=0).stdout
    assert "| output \\ given |" in plain and "…" not in plain
    assert (out / "table.md").read_text().split("\n## ")[1] in plain
    again = json.loads(run_cli("eval", str(run), "--out", str(tmp_path / "ev2"), "--draws", "3", "--json", check_rc=0).stdout)
    assert again["groups"] == data["groups"]  # seeded draws: the same table
    other = json.loads(run_cli("eval", str(run), "--out", str(tmp_path / "ev3"), "--draws", "3", "--json", "--seed", "5", check_rc=0).stdout)
    assert other["groups"] != data["groups"]


def test_grasp_tables_split_by_outcome(small_grasp, tiny_cfg, tmp_path):
    run = tmp_path / "g"
    run_cli("train", str(small_grasp), "--out", str(run), "--config", str(tiny_cfg), "--steps", "30", "-q", check_rc=0)
    from affcli.evaluation.tables import evaluate

    torch.set_num_threads(1)
    res = evaluate(run, draws=2)
    assert set(res.groups) == {"all", "outcome=lifted", "outcome=not_lifted"}
    # a non-grasped tuple is baxter failing on a large object: no configuration gives ur10 there
    assert res.groups["outcome=not_lifted"] and not any("ur10" in c for c in res.groups["outcome=not_lifted"])
    assert all("ur10" not in row for row in res.groups["outcome=not_lifted"].values())
    assert len(res.groups["all"]) == 15


def test_bad_input_exits_2(insert_report, small_insert, tmp_path, cli):
    run = insert_report / "runs" / "blended-s0"
    cases = [
        (["eval", str(tmp_path / "missing")], "does not exist"),
        (["eval", str(run), "--split", "nope"], "--split must be train, test or all"),
        (["eval", str(run), "--plot-given", "object+kuka", "--out", str(tmp_path / "e")], "unknown channel"),
        (["report", "bowling"], "unknown scenario"),
        (["report", "insert", "--baselines", "svm", "--runs", str(tmp_path / "r")], "unknown baseline"),
        (["train", str(small_insert), "--model", "transformer", "--out", str(tmp_path / "t")], "unknown model kind"),
        (["train", str(small_insert), "--objects", "teapot", "--out", str(tmp_path / "t")], "unknown object"),
    ]
    np.save(tmp_path / "x.npy", np.zeros((100, 3)))
    for args, text in cases:
        proc = cli(*args)
        assert proc.returncode == 2 and text in proc.stderr and "Traceback" not in proc.stderr, (args, proc.stderr)
    assert not (tmp_path / "t").exists() and not (tmp_path / "e").exists()
    # a baseline answers a query too (retrieval: a recorded trajectory, no std and no flag)
    proc = run_cli("query", "-c", str(insert_report / "runs" / "knn"), "--effect", str(tmp_path / "x.npy"), "--want", "ur10",
                   "--json", check_rc=0)
    out = json.loads(proc.stdout)["outputs"]["ur10"]
    assert out["mean_std"] == 0.0 and out["ambiguity_threshold"] is None and not out["ambiguous"]


def test_train_on_an_object_subset(small_insert, tiny_cfg, tmp_path):
    run = tmp_path / "subset"
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny_cfg), "--steps", "10",
            "--objects", "opening_18,opening_46", "-q", check_rc=0)
    meta = json.loads((run / (run / "latest").read_text().strip() / "meta.json").read_text())
    names = [o for o in meta["objects"]]
    assert [names[i] for i in meta["dataset"]["objects"]] == ["opening_18", "opening_46"]
    lat = np.load(run / "latents" / "step-00000010.npz")
    assert {names[i] for i in lat["key_object"]} == {"opening_18", "opening_46"}


ROLL_CFG = """
[model]
latent = 32
hidden = 64
conv_channels = [8, 16, 16]
[train]
batch_size = 32
eval_every = 10
latents_every = 0
threads = 1
"""


def test_roll_report_curvature_ambiguity_and_transfer_table(tmp_path):
    """The roll extras on a tiny run: one rollout per object and setting, a few steps per run."""
    cfg = tmp_path / "roll.toml"
    cfg.write_text(ROLL_CFG)
    run_cli("report", "roll", "--dataset", str(tmp_path / "roll.zarr"), "--rollouts-per-object", "1", "--seeds", "1",
            "--baselines", "knn", "--steps", "20", "--transfer-steps", "10", "--no-execution", "--config", str(cfg), "--runs", str(tmp_path / "runs"),
            "--out", str(tmp_path / "out"), "--draws", "1", check_rc=0, timeout=600)
    data = json.loads((tmp_path / "out" / "report.json").read_text())
    assert set(data["curvature"]["true"]) == {"rolled", "not_rolled"}
    assert data["curvature"]["true"]["rolled"]["mean"] > data["curvature"]["true"]["not_rolled"]["mean"]  # real shapes: balls and lying cylinders are curved
    assert [r["given"] for r in data["ambiguity"]] == ["object+effect+kuka", "object+effect+kuka+ur10", "object", "object+ur10"]
    rows = data["transfer"]
    assert [r["demo"] for r in rows] == ["cone", "cone", "sphere", "cone", "cylinder", "cone"]
    for r in rows:
        for q in ("robot_to_robot", "direction"):
            assert r[q]["after"]["n"] > 0 and 0 <= r[q]["after"]["accuracy"] <= 1 and isinstance(r[q]["pass"], bool)
    assert rows[0]["after"] == rows[3]["after"]  # the same objects in our set: one run serves both columns
    # the initial runs train on their objects only
    meta = json.loads(next((tmp_path / "runs" / "init-sphere").glob("ckpt-*/meta.json")).read_text())
    assert [meta["objects"][i] for i in meta["dataset"]["objects"]] == ["sphere"]
    md = (tmp_path / "out" / "report.md").read_text()
    assert "the paper's Table III" in md and "| robot to robot: paper |" in md
    # --no-execution: no section of executed actions, and the regenerating command says so
    assert "execution" not in data and "## Executed in simulation" not in md and "--no-execution" in md.splitlines()[2]
