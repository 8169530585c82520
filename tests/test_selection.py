"""Checkpoint selection on a small real run: validation rows carved from the training objects, the
`best` checkpoint (lowest validation error, or on move the candidate that imitates the validation
rows best, executed) that a run folder resolves to, and resuming from the newest checkpoint, not the best."""

import json
import shutil

import pytest

from conftest import run_cli
from test_model import TINY
from test_move import quick_config

pytestmark = pytest.mark.heavy  # a real collection and training run: not in the fast tier


@pytest.fixture(scope="module")
def move_store(tmp_path_factory):
    """Eight robot rollouts per object (32; 8 held out), read only by the tests."""
    root = tmp_path_factory.mktemp("selection")
    data = root / "move.zarr"
    # one worker: every worker calibrates the strikes before its first rollout (the same data either way)
    run_cli("collect", "move", "--config", str(quick_config(root)), "-k", "8", "--out", str(data), "-q", "-j", "1", check_rc=0)
    return data


def test_best_checkpoint_is_the_lowest_validation_error_and_resume_goes_on_from_the_newest(tmp_path, move_store):
    from affcli import checkpoint
    from affcli.data.tuples import load_rollouts

    data, run = move_store, tmp_path / "run"
    # by the error (move's own default executes its candidates: the next test)
    (tmp_path / "cfg.toml").write_text(TINY + "val_every = 3\nselect = \"error\"\n")
    run_cli("train", str(data), "--out", str(run), "--config", str(tmp_path / "cfg.toml"), "--steps", "300", "-q", check_rc=0)
    log = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(set(r["rms"]) == {"train", "val", "test"} for r in log)
    scores = {r["step"]: r["val_score"] for r in log}
    best = checkpoint.load_record(run)  # a run folder means its best checkpoint
    assert checkpoint.resolve(run) == run / "best"
    assert best.val_score == min(scores.values()) and scores[best.step] == best.val_score
    assert not (run / "best" / "optim.safetensors").exists()
    # the validation rows are training rows, never trained on, and never a held-out object's
    ro = load_rollouts(data)
    val = ro.val_mask(3)
    assert val.any() and not (val & ~ro.train_mask()).any()
    meta = json.loads((run / "best" / "meta.json").read_text())
    assert meta["sources"][0]["rows"] == "fit" and meta["eval_sets"]["val"]["rows"] == "val"
    _whole_validation_objects(data)
    # resuming continues from the newest checkpoint (step 300), not from the best
    assert checkpoint.resolve(run, newest=True).name == "ckpt-00000300"
    run_cli("train", str(data), "--out", str(run), "--steps", "400", "--resume", "-q", check_rc=0)
    steps = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert steps == [100, 200, 300, 400]
    # query, eval and imitate use the best checkpoint by default
    proc = run_cli("eval", str(run), "--out", str(tmp_path / "ev"), "--draws", "1", check_rc=0)
    assert json.loads((tmp_path / "ev" / "table.json").read_text())["checkpoint"].endswith("best")
    # the best checkpoint stores a std map per channel fitted on the validation rows; eval reports the
    # raw and the recalibrated std, and query returns the recalibrated one (the flag reads the raw one)
    from affcli.model.std_map import StdMap

    cal = json.loads((tmp_path / "ev" / "calibration.json").read_text())
    best = checkpoint.load_record(run)  # after the resumed steps
    assert set(best.calibration) == {"object", "effect", "xarm7"} and cal["source"].startswith("the checkpoint's")
    for c, both in cal["channels"].items():
        assert both["recalibrated"]["map"] == best.calibration[c] and both["raw"]["map"]["power"] == 1.0
        assert 0 <= both["raw"]["coverage_1sd"] <= both["raw"]["coverage_2sd"] <= 1
    assert (tmp_path / "ev" / "calibration.png").stat().st_size > 0
    import numpy as np

    from affcli import query

    p = query.load(run)
    ro = load_rollouts(data)
    given = {"object": ro.depth[0], "effect": ro.effect[0]}
    out = p.predict(given, want=["xarm7"])["xarm7"]
    p.std_maps = {}  # the same query without the map: the model's raw std
    raw = p.predict(given, want=["xarm7"])["xarm7"]
    m = StdMap.from_json(best.calibration["xarm7"])
    expect = p.norm.denorm_std("xarm7", m.apply(raw.std / p.norm.std["xarm7"]))
    assert out.recalibrated and not raw.recalibrated
    assert np.allclose(out.std, expect, rtol=1e-4) and np.allclose(out.mean, raw.mean)
    assert out.mean_std_norm == raw.mean_std_norm and out.ambiguous == raw.ambiguous


def _whole_validation_objects(data):
    """train.val_objects: the validation rows are every training rollout of the named objects, none
    of which is trained on (or fits the normalisation); the rollout carve is not applied then."""
    import numpy as np

    from affcli.data.normalize import Normalizer
    from affcli.data.sources import source_tuples
    from affcli.data.tuples import load_rollouts
    from affcli.model.config import ModelConfig, TrainConfig
    from affcli.train import new_record

    ro = load_rollouts(data)
    cube = ro.manifest["objects"].index(next(o for o in ro.manifest["objects"] if o["name"] == "cube"))
    rec = new_record(data, ModelConfig(), TrainConfig(val_objects=("cube",)).validate())
    assert rec.sources[0].rows == "fit" and rec.eval_sets["val"].val_objects == [cube]
    cache: dict = {}

    def rows(src):  # the store rows of a set's tuples (members is -1 padded)
        m = source_tuples(src, cache).members
        return np.unique(m[m >= 0])

    val, fit = rows(rec.eval_sets["val"]), rows(rec.sources[0])
    assert set(ro.object[val]) == {cube} and cube not in set(ro.object[fit])
    assert np.array_equal(np.sort(val), np.flatnonzero(ro.train_mask() & (ro.object == cube)))
    assert not set(val) & set(np.flatnonzero(~ro.train_mask()))  # never a held-out row
    assert rec.norm.to_json() == Normalizer.fit(ro, fit).to_json()
    carved = new_record(data, ModelConfig(), TrainConfig().validate())  # the default: every 10th rollout, all objects
    assert set(ro.object[rows(carved.sources[0])]) > {cube}


def test_executed_selection_makes_the_candidate_that_imitates_the_validation_rows_best_best(tmp_path, move_store):
    """move's default: the last quarter's evaluations keep candidates; after training each imitates
    the validation rows in simulation, the one with the most successes becomes `best`, and the
    candidates go. Physics and the query are deterministic, so `best` imitates exactly as scored."""
    import numpy as np

    from affcli import checkpoint
    from affcli.data.sources import source_rows
    from affcli.data.tuples import load_rollouts
    from affcli.selection import SELECTION_FILE, candidates, executed_successes, select_executed, validation_demos

    run = tmp_path / "run"
    (tmp_path / "cfg.toml").write_text(TINY.replace("eval_every = 100", "eval_every = 50") + "val_every = 3\n")
    proc = run_cli("train", str(move_store), "--out", str(run), "--config", str(tmp_path / "cfg.toml"), "--steps", "300",
                   check_rc=0)
    assert "choosing" in proc.stderr and "validation rows reached" in proc.stderr
    sel = json.loads((run / SELECTION_FILE).read_text())
    scored = sel["candidates"]
    steps = [c["step"] for c in scored if c["checkpoint"].startswith(checkpoint.CANDIDATE_PREFIX)]
    assert steps == [250, 300]  # from 3/4 of the run on, one per evaluation
    best = checkpoint.load_record(run)
    assert best.train.select == "executed" and best.step == sel["chosen_step"]
    top = max(c["successes"] for c in scored)
    chosen = next(c for c in scored if c["step"] == sel["chosen_step"])
    assert chosen["successes"] == top and chosen["val_score"] == min(c["val_score"] for c in scored if c["successes"] == top)
    assert not candidates(run) and not list(run.glob(".cand-*"))
    ro = load_rollouts(move_store)
    rows = source_rows(best.eval_sets["val"], ro)
    assert chosen["of"] == len(rows) > 0 and ro.train_mask()[rows].all()  # validation rows: training rollouts, never trained on
    assert sum(executed_successes(run / "best", *validation_demos(move_store, rows))) == chosen["successes"]
    assert select_executed(run) is None  # done: nothing left to choose from
    # stopped after training, before choosing (a candidate left): --resume chooses, and trains nothing
    shutil.copytree(run / "best", run / f"cand-{best.step:08d}")
    (run / SELECTION_FILE).unlink()
    proc = run_cli("train", str(move_store), "--out", str(run), "--resume", check_rc=0)
    assert "already at step 300" in proc.stderr and "validation rows reached" in proc.stderr
    again = json.loads((run / SELECTION_FILE).read_text())
    assert not candidates(run) and [c["step"] for c in again["candidates"]] == [best.step]
    assert again["candidates"][0]["successes"] == chosen["successes"]
