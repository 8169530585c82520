"""`affcli collect --engine ray`: the same data as the local pool, to the bit, on a local Ray cluster,
through a worker killed mid-run (retried) and the driver killed mid-run (resumed), and through
Ctrl-C (exit 130, resumed): each run ends equal to the local pool's store (an uninterrupted run is the
rows these runs commit before and after the stop, so it has no test of its own). Without Ray, or with an unreachable cluster, one message and exit 2."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from affcli.data.store import DatasetStore
from conftest import REPO, run_cli

# each run starts a local Ray cluster (about 5 s); under pytest-xdist all of them run on one worker,
# so that `--address auto` never finds another test's cluster
pytestmark = [pytest.mark.heavy, pytest.mark.xdist_group("ray")]
pytest.importorskip("ray")

ARGS = ("collect", "insert", "-k", "6", "--seed", "5", "-q")  # 60 rollouts, a few seconds of physics


def _arrays(path: Path) -> dict[str, np.ndarray]:
    s = DatasetStore.open(path)
    return {name: s.read(name) for name in s.specs}


def _same(a: Path, b: Path) -> None:
    x, y = _arrays(a), _arrays(b)
    assert x.keys() == y.keys()
    for k in x:
        np.testing.assert_array_equal(x[k], y[k], err_msg=k)  # bit-identical, nothing lost or duplicated
    assert DatasetStore.open(a).manifest["stats"] == DatasetStore.open(b).manifest["stats"]


def _committed(path: Path) -> int:
    try:
        return json.loads((path / "zarr.json").read_text())["attributes"]["affcli"]["committed"]
    except (OSError, KeyError, ValueError):
        return 0


def _popen(*args: str) -> subprocess.Popen:
    """affcli in its own process group (a shell's foreground job), Ctrl-C at its default."""
    return subprocess.Popen([sys.executable, "-c", "from affcli.cli.app import main; main()", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait(cond, proc: subprocess.Popen, timeout: float = 120) -> None:
    t0 = time.monotonic()
    while not cond():
        assert proc.poll() is None, f"finished early: {proc.communicate()}"
        assert time.monotonic() - t0 < timeout, "timed out waiting"
        time.sleep(0.02)


def _rollout_workers() -> list[int]:
    """PIDs of Ray worker processes running a rollout task now (Ray titles them ray::<function>)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::_ray_rollout"):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


@pytest.fixture(scope="module")
def local(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local") / "local.zarr"
    run_cli(*ARGS, "--out", str(out), "-j", "2", check_rc=0)
    return out


def test_killed_worker_is_retried_and_killed_driver_resumes(local, tmp_path):
    out = tmp_path / "ray.zarr"
    proc = _popen(*ARGS, "--out", str(out), "--engine", "ray")
    _wait(lambda: _committed(out) >= 8 and _rollout_workers(), proc)
    killed = _rollout_workers()
    for pid in killed:  # workers in the middle of a rollout: Ray re-runs their tasks elsewhere
        os.kill(pid, signal.SIGKILL)
    _wait(lambda: _committed(out) >= 24, proc)
    os.kill(proc.pid, signal.SIGKILL)  # then the driver itself, mid-run
    proc.wait()
    # the cluster it started dies with it, but two of Ray's agents linger for a while: stop them
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    n = _committed(out)
    assert killed and 24 <= n < 60
    again = run_cli(*ARGS, "--out", str(out), "--engine", "ray", check_rc=0)  # resumes at row n
    assert "60 rollouts" in again.stdout
    _same(local, out)


def test_ctrl_c_with_ray_exits_130_and_resumes(local, tmp_path):
    out = tmp_path / "ray.zarr"
    proc = _popen(*ARGS, "--out", str(out), "--engine", "ray")
    _wait(lambda: _committed(out) >= 8, proc)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted; re-run the same command to resume" in err
    assert 8 <= _committed(out) < 60
    run_cli(*ARGS, "--out", str(out), "--engine", "ray", check_rc=0)
    _same(local, out)


def test_without_ray_or_its_cluster_one_message_and_nothing_written(tmp_path):
    fake = tmp_path / "noray"
    (fake / "ray").mkdir(parents=True)
    (fake / "ray" / "__init__.py").write_text("raise ImportError('no ray here')\n")  # Ray not installed
    out = tmp_path / "x.zarr"
    cases = [
        (("--engine", "ray"), {"PYTHONPATH": str(fake)}, "pip install 'affcli[ray]'"),
        (("--address", "auto"), {}, "--address names a Ray cluster: it needs --engine ray"),
        (("--engine", "spark"), {}, "--engine must be one of local, ray"),
        # no cluster runs here (the others stop theirs): "auto" finds none
        (("--engine", "ray", "--address", "auto"), {"RAY_ADDRESS": ""}, "cannot connect to an existing Ray cluster"),
        (("--engine", "ray", "--address", "127.0.0.1:1"), {}, "cannot connect to the Ray cluster at 127.0.0.1:1"),
        (("--engine", "ray", "--address", "nonsense"), {}, "--address must be auto or HOST:PORT"),
    ]
    for extra, env, message in cases:
        res = run_cli(*ARGS, "--out", str(out), *extra, env={**os.environ, **env})
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and lines[-1].startswith("affcli: error: ") and message in lines[-1], res.stderr
        assert "Traceback" not in res.stderr
        assert not out.exists()
    res = run_cli("report", "insert", "--address", "auto", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "rep"))
    assert res.returncode == 2 and res.stderr.strip().splitlines() == ["affcli: error: --address names a Ray cluster: it needs --engine ray"]
    assert not (tmp_path / "runs").exists() and not (tmp_path / "rep").exists()


def test_report_trains_seeds_and_baselines_as_ray_tasks(small_insert, tmp_path):
    """The report's runs on Ray are the runs the local engine trains, weight for weight (one thread
    each), and a report run again finds them finished instead of training them again."""
    from safetensors.numpy import load_file

    from affcli.report.pipeline import train_runs
    from affcli.report.plan import ReportPlan
    from test_model import TINY

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)

    def plan(engine: str, runs: str) -> ReportPlan:
        return ReportPlan("insert", seeds=2, baselines=("knn",), dataset=small_insert, config=cfg, steps=30,
                          runs=tmp_path / runs, out=tmp_path / "out", threads=1, engine=engine).validate()

    on_ray, base = train_runs(plan("ray", "ray"))
    local, _ = train_runs(plan("local", "local"))
    assert [p.parent.name for p in on_ray] == ["blended-s0", "blended-s1"] and set(base) == {"knn"}
    for a, b in zip(on_ray, local):
        wa, wb = load_file(a / "model.safetensors"), load_file(b / "model.safetensors")
        assert wa.keys() == wb.keys() and all(np.array_equal(wa[k], wb[k]) for k in wa)
    again, _ = train_runs(plan("ray", "ray"))  # finished runs are found, not trained again
    assert again == on_ray
