"""Checkpoint selection on a small real run: validation rows carved from the training objects, the
`best` checkpoint (lowest validation error) that a run folder resolves to, and resuming from the
newest checkpoint, not the best."""

import json

import pytest

from conftest import run_cli
from test_model import TINY
from test_move import quick_config

pytestmark = pytest.mark.heavy  # a real collection and training run: not in the fast tier


def test_best_checkpoint_is_the_lowest_validation_error_and_resume_goes_on_from_the_newest(tmp_path):
    from affcli import checkpoint
    from affcli.data.tuples import load_rollouts

    data, run = tmp_path / "move.zarr", tmp_path / "run"
    run_cli("collect", "move", "--config", str(quick_config(tmp_path)), "-k", "8", "--out", str(data), "-q", check_rc=0)
    (tmp_path / "cfg.toml").write_text(TINY + "val_every = 3\n")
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
    # resuming continues from the newest checkpoint (step 300), not from the best
    assert checkpoint.resolve(run, newest=True).name == "ckpt-00000300"
    run_cli("train", str(data), "--out", str(run), "--steps", "400", "--resume", "-q", check_rc=0)
    steps = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert steps == [100, 200, 300, 400]
    # query, eval and imitate use the best checkpoint by default
    proc = run_cli("eval", str(run), "--out", str(tmp_path / "ev"), "--draws", "1", check_rc=0)
    assert json.loads((tmp_path / "ev" / "table.json").read_text())["checkpoint"].endswith("best")
