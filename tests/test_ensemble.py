"""`affcli ensemble`: runs of one model on one dataset answer as one checkpoint (affcli/ensemble.py,
affcli/model/ensemble.py): the mixture's mean and std, its own thresholds and calibration, and every
command that takes a checkpoint (query, eval, execute) on tiny real runs; bad input is one line."""

import json

import numpy as np
import pytest
import torch

from conftest import run_cli
from test_model import TINY


def test_the_mixture_of_gaussians():
    """Equal weights: the mean of the means; the variance is the mean variance plus the variance of
    the means (their disagreement)."""
    from affcli.model.ensemble import mix

    mean, std = mix([torch.zeros(3), torch.full((3,), 2.0)], [torch.ones(3), torch.ones(3)])
    assert torch.allclose(mean, torch.ones(3)) and torch.allclose(std, torch.full((3,), 2.0 ** 0.5))
    mean, std = mix([torch.ones(2)] * 3, [torch.full((2,), 0.5)] * 3)  # members that agree: their own std
    assert torch.allclose(mean, torch.ones(2)) and torch.allclose(std, torch.full((2,), 0.5))


@pytest.fixture(scope="module")
def members(tmp_path_factory):
    """(folder, store, two runs of seeds 0 and 1): insert with 10 rollouts of each of four openings,
    so that the runs have validation rows (every 10th) to calibrate on, and two held-out ones."""
    root = tmp_path_factory.mktemp("ensemble")
    (root / "tiny.toml").write_text(TINY)
    store = root / "insert.zarr"
    run_cli("collect", "insert", "-k", "10", *(a for o in ("opening_18", "opening_24", "opening_29", "opening_40") for a in ("--objects", o)),
            "--out", str(store), "-q", check_rc=0)
    runs = [root / f"s{s}" for s in (0, 1)]
    for s, run in enumerate(runs):
        run_cli("train", str(store), "--out", str(run), "--config", str(root / "tiny.toml"), "--steps", "30",
                "--seed", str(s), "-q", check_rc=0)
    return root, store, runs


@pytest.mark.heavy
def test_an_ensemble_is_one_checkpoint_for_query_eval_and_execute(members, tmp_path):
    from affcli import query

    root, small_insert, runs = members
    ens = tmp_path / "ens"
    run_cli("ensemble", *map(str, runs), "--out", str(ens), check_rc=0)
    data = json.loads((ens / "ensemble.json").read_text())
    assert len(data["members"]) == 2 and set(data["calibration"]) == {"object", "effect", "ur10"}
    assert set(data["ambiguity"]) == {"object", "effect", "ur10"} and set(data["feasibility"]) == {"ur10"}
    # query: the mean of the members' means, and a std at least the members' mean std where they disagree
    run_cli("dataset", "export", str(small_insert), "--rollout", "0", "--out", str(tmp_path / "in"), check_rc=0)
    out = tmp_path / "q"
    run_cli("query", "-c", str(ens), "--object", str(tmp_path / "in" / "object.png"), "--effect", str(tmp_path / "in" / "effect.npy"),
            "--want", "ur10", "--out", str(out), check_rc=0)
    given = {"object": np.load(tmp_path / "in" / "object.npy"), "effect": np.load(tmp_path / "in" / "effect.npy")}
    means = [query.load(r).predict(given, want=["ur10"])["ur10"].mean for r in runs]
    assert np.allclose(np.load(out / "ur10.npy"), np.mean(means, axis=0), atol=1e-5)
    # eval: the ensemble's table, labelled as one
    ev = json.loads(run_cli("eval", str(ens), "--draws", "1", "--json", "--out", str(tmp_path / "ev"), check_rc=0).stdout)
    assert ev["model"] == "ensemble of 2 blended-cnmp" and set(ev["generation"]["all"]) == {"object", "effect", "ur10"}
    # execute: its generated actions run in the simulator (the held-out openings 24 and 40 are the queries)
    ex = json.loads(run_cli("execute", str(ens), "--agent", "ur10", "--from", "object+effect", "--limit", "2", "--json", "-q",
                            check_rc=0).stdout)
    assert ex["model"] == "ensemble of 2 blended-cnmp" and len(ex["results"]) == 2


@pytest.mark.heavy
def test_bad_ensembles_are_one_line(members, tmp_path, cli):
    root, store, runs = members
    other = tmp_path / "subset-run"  # the same store, other training rows
    run_cli("train", str(store), "--out", str(other), "--config", str(root / "tiny.toml"), "--steps", "2",
            "--objects", "opening_18", "--objects", "opening_29", "-q", check_rc=0)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    done = tmp_path / "done"
    run_cli("ensemble", *map(str, runs), "--out", str(done), check_rc=0)
    for args, message in (((str(runs[0]),), "at least two"), ((str(runs[0]), str(other)), "differ in their")):
        proc = cli("ensemble", *args, "--out", str(tmp_path / "new"))
        assert proc.returncode == 2 and message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert not (tmp_path / "new").exists()
    proc = cli("ensemble", *map(str, runs), "--out", str(busy))
    assert proc.returncode == 2 and "holds other files" in proc.stderr and (busy / "notes.txt").read_text() == "mine"
    proc = cli("ensemble", *map(str, runs), "--out", str(done))
    assert proc.returncode == 2 and "--overwrite" in proc.stderr
    run_cli("ensemble", *map(str, runs), "--out", str(done), "--overwrite", check_rc=0)
    # a command that takes one run says so
    proc = cli("transfer", str(done), "--demo", str(store), "--steps", "2", "--out", str(tmp_path / "t"))
    assert proc.returncode == 2 and "is an ensemble of runs" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
