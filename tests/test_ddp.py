"""Data-parallel training (affcli/distributed.py) with 2 processes on the CPU (gloo, 127.0.0.1): one
run folder written by rank 0 alone, the same seed and world size give the same weights bit for bit
(also through a resume), Ctrl-C stops both ranks at one checkpoint and the run resumes without
duplicated metric rows; a resume with another process count is refused. Plus the split of the batch
and of the free cores between ranks."""

import json
import os
import re

import numpy as np
import pytest

from conftest import run_cli
from test_reliability import TINY, _ctrl_c, _popen, _wait_for


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """test_reliability's tiny run (batch 8, an evaluation every 10 steps, 1 thread per rank), at a
    learning rate at which 40 steps lower every training error."""
    path = tmp_path_factory.mktemp("ddp-cfg") / "tiny.toml"
    path.write_text(TINY + "lr = 0.003\n")  # [train] is its last table
    return path


def _train(store, out, tiny, *extra, check_rc=0):
    return run_cli("train", str(store), "--out", str(out), "--config", str(tiny), "--seed", "3", "--ddp", "2", "-q",
                   *extra, check_rc=check_rc)


def _rows(run):
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def _weights(run, step):
    from safetensors.numpy import load_file

    return load_file(run / f"ckpt-{step:08d}" / "model.safetensors")


@pytest.fixture(scope="module")
def ddp_run(small_insert, tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("ddp") / "run"
    proc = _train(small_insert, out, tiny, "--steps", "40")
    return out, proc


@pytest.mark.heavy
def test_a_two_process_run_is_written_by_rank_0_alone_and_learns(ddp_run):
    run, proc = ddp_run
    assert proc.stdout.count("checkpoint") == 1, proc.stdout  # rank 1's output is not the command's
    assert sorted(p.name for p in run.iterdir()) == ["ckpt-00000040", "latest", "metrics.jsonl"]  # no temporary names
    rows = _rows(run)
    assert [r["step"] for r in rows] == [10, 20, 30, 40]  # one writer: no row twice
    first, last = rows[0], rows[-1]
    assert last["loss"] < first["loss"]  # the loss of the whole batch (both ranks' shares)
    assert all(last["rms"]["train"][c] < first["rms"]["train"][c] for c in first["rms"]["train"])
    meta = json.loads((run / "ckpt-00000040" / "meta.json").read_text())
    assert meta["world_size"] == 2 and len(meta["rank_rngs"]) == 1 and meta["rank_rngs"][0] != meta["rng"]


@pytest.mark.heavy
def test_the_same_seed_gives_the_same_weights_also_through_a_resume(ddp_run, small_insert, tiny, tmp_path):
    straight, _ = ddp_run
    split = tmp_path / "split"
    _train(small_insert, split, tiny, "--steps", "20")
    _train(small_insert, split, tiny, "--steps", "40", "--resume")
    a, b = _weights(straight, 40), _weights(split, 40)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert [r["step"] for r in _rows(split)] == [10, 20, 30, 40]
    assert _rows(split)[-1]["rms"] == _rows(straight)[-1]["rms"]
    # a resume in another number of processes is refused: each rank continues its own random stream
    proc = run_cli("train", str(small_insert), "--out", str(split), "--steps", "50", "--resume", "-q")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--ddp 2" in proc.stderr, proc.stderr


@pytest.mark.heavy
def test_ctrl_c_stops_both_ranks_at_one_checkpoint_and_the_run_resumes(small_insert, tiny, tmp_path):
    run = tmp_path / "run"
    proc = _popen("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--ddp", "2",
                  "--steps", "100000", "-q")
    _wait_for(lambda: (run / "metrics.jsonl").is_file() and (run / "metrics.jsonl").stat().st_size > 0, 240, proc)
    rc, err = _ctrl_c(proc)
    assert rc == 130, err
    assert "Traceback" not in err and err.count("interrupted") == 1, err
    step = int((run / "latest").read_text().strip().removeprefix("ckpt-"))
    assert re.search(rf"saved .*ckpt-{step:08d} \(step {step}\)", err), err
    assert not list(run.glob(".ckpt-*"))
    _train(small_insert, run, tiny, "--steps", str(step + 10), "--resume")
    steps = [r["step"] for r in _rows(run)]
    assert steps == sorted(set(steps)) and steps[-1] == step + 10  # no row twice, none lost
    assert (run / "latest").read_text().strip() == f"ckpt-{step + 10:08d}"


def test_the_ranks_split_the_batch_and_the_free_cores(monkeypatch):
    from affcli import distributed, threads

    worlds = [distributed.World(r, 3, r, ()) for r in range(3)]
    assert [distributed.share(64, w) for w in worlds] == [22, 21, 21] and distributed.share(64, None) == 64
    assert distributed.rank_seed(5, None) == 5 and distributed.rank_seed(5, worlds[1]) == [5, 1]
    monkeypatch.setattr(threads, "usable_cores", lambda: 5)
    me, other = os.getpid(), os.getppid()
    assert threads.free_cores(0.0, (me, other)) == 3 and threads.free_cores(0.0, (other, me)) == 2
    assert threads.free_cores(4.0, (other, me)) == 1  # at least one each
    assert threads.free_cores(1.0) == 4  # alone: every free core
