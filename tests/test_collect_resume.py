"""Collection is deterministic by seed and survives SIGKILL: resuming gives the uninterrupted result."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from affcli.data.store import DatasetStore
from conftest import REPO, run_cli
import pytest

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier


def _committed(path) -> int:
    try:
        return json.loads((path / "zarr.json").read_text())["attributes"]["affcli"]["committed"]
    except (OSError, KeyError, ValueError):
        return 0


def _arrays(path) -> dict[str, np.ndarray]:
    s = DatasetStore.open(path)
    return {name: s.read(name) for name in s.specs}


def test_kill_and_resume_equals_uninterrupted(tmp_path):
    args = ["collect", "insert", "-k", "3", "--seed", "7", "--workers", "1", "-q"]
    ref = tmp_path / "ref.zarr"
    run_cli(*args, "--out", str(ref), check_rc=0)

    out = tmp_path / "killed.zarr"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from affcli.cli.app import main; main()", *args, "--out", str(out)],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while _committed(out) < 8 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "collection finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n = _committed(out)
    assert 8 <= n < 30

    again = run_cli(*args, "--out", str(out), check_rc=0)
    assert "30 rollouts" in again.stdout
    a, b = _arrays(ref), _arrays(out)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # bit-identical, nothing lost or duplicated
    assert DatasetStore.open(out).manifest["stats"] == DatasetStore.open(ref).manifest["stats"]


def test_two_workers_same_as_one(tmp_path):
    one, two = tmp_path / "one.zarr", tmp_path / "two.zarr"
    run_cli("collect", "insert", "-k", "1", "--workers", "1", "-q", "--out", str(one), check_rc=0)
    run_cli("collect", "insert", "-k", "1", "--workers", "2", "-q", "--out", str(two), check_rc=0)
    a, b = _arrays(one), _arrays(two)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_complete_store_not_overwritten(tmp_path, small_insert):
    proc = run_cli("collect", "insert", "-k", "2", "-q", "--out", str(small_insert), check_rc=2)
    assert "--overwrite" in proc.stderr
    DatasetStore.open(small_insert).validate()  # still intact


def test_store_of_another_scenario_refused(small_insert):
    proc = run_cli("collect", "grasp", "-k", "1", "-q", "--out", str(small_insert), check_rc=2)
    assert "insert" in proc.stderr and "Traceback" not in proc.stderr
    DatasetStore.open(small_insert).validate()


def test_user_config_file(tmp_path):
    import tomllib

    from affcli.sim.scenarios import _DIR

    cfg = (_DIR / "insert.toml").read_text()
    data = tomllib.loads(cfg)
    # keep the file as the user would write it, with only two openings
    keep = "\n[[objects]]".join(cfg.split("\n[[objects]]")[:1] + [b for b in cfg.split("\n[[objects]]")[1:] if 'name = "opening_21"' in b or 'name = "opening_43"' in b])
    user = tmp_path / "mine.toml"
    user.write_text(keep)
    out = tmp_path / "mine.zarr"
    run_cli("collect", "insert", "--config", str(user), "-k", "1", "-q", "--out", str(out), check_rc=0)
    s = DatasetStore.open(out)
    assert [o["name"] for o in s.manifest["objects"]] == ["opening_21", "opening_43"]
    assert s.committed == 2 and len(data["objects"]) == 10


def test_bad_config_and_output(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("scenario = 'insert'\nagents = [")
    proc = run_cli("collect", "insert", "--config", str(bad), "-q", "--out", str(tmp_path / "x.zarr"), check_rc=2)
    assert "not valid TOML" in proc.stderr
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("scenario = 'insert'\nagents = ['ur10']\n")
    proc = run_cli("collect", "insert", "--config", str(wrong), "-q", "--out", str(tmp_path / "y.zarr"), check_rc=2)
    assert "lacks" in proc.stderr
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    proc = run_cli("collect", "insert", "-k", "1", "-q", "--out", str(blocker / "z.zarr"), check_rc=2)
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("affcli: error:")
    assert not (tmp_path / "x.zarr").exists() and not (tmp_path / "y.zarr").exists()
