import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# torch threads pinned for the whole suite and its subprocesses (affcli/threads.py honours the
# variable): a test that trains twice and compares must not get two counts because something else
# ran on the machine in between. One per core is torch's own default.
# Under pytest-xdist (the README's test command runs one worker per core) each worker gets one
# thread: two workers of two threads each on two cores would oversubscribe them, which is where torch
# slows down by an order of magnitude (docs/performance.md, "Sharing the cores").
# A count the user set is kept; the marker tells our own default (inherited by the workers from the
# controlling process) from it.
if os.environ.get("OMP_NUM_THREADS") in (None, os.environ.get("_AFFCLI_TEST_THREADS")):
    os.environ["OMP_NUM_THREADS"] = os.environ["_AFFCLI_TEST_THREADS"] = (
        "1" if os.environ.get("PYTEST_XDIST_WORKER") else str(len(os.sched_getaffinity(0))))

# The smallest model worth training in a test: seconds on one core.
TINY_MODEL = """\
[model]
latent = 16
hidden = 32
layers = 2
conv_channels = [4, 8, 8]
"""
class _Delete:
    def __repr__(self) -> str:  # a stable test id: pytest-xdist workers must collect the same names
        return "DELETE"


DELETE = _Delete()  # set_path sentinel: remove the key


def set_path(obj, path: tuple, value):
    """obj with the value at `path` (keys / list indices) replaced, or removed for DELETE; returns obj."""
    node = obj
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return obj


# the commands whose start imports torch (about 2 s): run_cli forks them from a pre-imported
# interpreter (tests/cli_server.py) unless the test needs a fresh one
TORCH_COMMANDS = {"train", "eval", "query", "transfer", "imitate", "execute", "ensemble", "report"}


class _CliServer:
    """This test process's tests/cli_server.py, started on first use."""

    proc: subprocess.Popen | None = None

    @classmethod
    def run(cls, args: tuple[str, ...], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
        import json
        import select
        import signal
        import tempfile

        if cls.proc is None or cls.proc.poll() is not None:
            cls.proc = subprocess.Popen([sys.executable, str(REPO / "tests" / "cli_server.py")], cwd=REPO, text=True,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        with tempfile.TemporaryDirectory() as tmp:
            out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
            out.touch()
            err.touch()
            req = {"args": list(args), "cwd": str(cwd), "env": dict(os.environ), "stdout": str(out), "stderr": str(err)}
            cls.proc.stdin.write(json.dumps(req) + "\n")
            cls.proc.stdin.flush()
            pid = json.loads(cls.proc.stdout.readline())["pid"]
            ready, _, _ = select.select([cls.proc.stdout], [], [], timeout)
            if not ready:  # as subprocess.run's timeout: the command is killed
                os.kill(pid, signal.SIGKILL)
                cls.proc.stdout.readline()
                raise subprocess.TimeoutExpired(args, timeout, out.read_text(), err.read_text())
            rc = json.loads(cls.proc.stdout.readline())["rc"]
            return subprocess.CompletedProcess(list(args), rc, out.read_text(), err.read_text())


def run_cli(*args: str, check_rc: int | None = None, timeout: float = 300, fresh: bool = False,
            **kw) -> subprocess.CompletedProcess:
    """Run `affcli ARGS` as a user's shell would: in a fresh interpreter, or, for a command that
    imports torch, in a child forked from one that has imported it (tests/cli_server.py says what
    that child shares with its siblings). fresh=True, or an explicit env, always starts a new one."""
    cwd = kw.pop("cwd", REPO)
    fresh = fresh or os.environ.get("AFFCLI_TEST_FRESH") == "1"  # every command in a new interpreter
    if args and args[0] in TORCH_COMMANDS and not fresh and not kw:
        proc = _CliServer.run(args, Path(cwd), timeout)
    else:
        proc = subprocess.run(
            [sys.executable, "-c", "from affcli.cli.app import main; main()", *args],
            capture_output=True, text=True, timeout=timeout, cwd=cwd, **kw,
        )
    if check_rc is not None:
        assert proc.returncode == check_rc, f"rc={proc.returncode}\nstdout:{proc.stdout}\nstderr:{proc.stderr}"
    return proc


@pytest.fixture
def cli(capfd):
    """`affcli ARGS` in this process, with run_cli's return code and output: for the cases that fail
    at once (bad input), which would otherwise pay a process each (a fresh interpreter with torch,
    2-3 s, or a child of the fork server, about 0.5 s). What must behave as in a shell (Ctrl-C,
    kills, whole runs) stays with run_cli; the corpus of tests/test_bad_input.py checks in-process
    runs the same way."""
    from affcli.cli.app import run

    def call(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
        capfd.readouterr()
        old = os.getcwd()
        os.chdir(cwd or REPO)
        try:
            rc = run([str(a) for a in args])
        finally:
            os.chdir(old)
        out, err = capfd.readouterr()
        return subprocess.CompletedProcess(list(args), rc, out, err)

    return call


def shared_collection(tmp_path_factory, scenario: str, *args: str) -> Path:
    """A real collection made once per test run and read by every pytest-xdist worker: the first
    worker to ask collects it under a file lock, the others wait and read it (a worker's own
    session fixture would collect it once per worker). Tests only read these stores."""
    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base  # this run's, shared by its workers
    out = root / f"shared-{scenario}" / f"{scenario}.zarr"
    with FileLock(str(root / f"shared-{scenario}.lock")):
        done = out.parent / "complete"
        if not done.exists():
            out.parent.mkdir(exist_ok=True)
            run_cli("collect", scenario, *args, "--out", str(out), "-q", check_rc=0)
            done.touch()
    return out


@pytest.fixture(scope="session")
def small_insert(tmp_path_factory):
    """A small real `insert` collection (2 rollouts per opening), shared by several tests."""
    return shared_collection(tmp_path_factory, "insert", "-k", "2")


@pytest.fixture(scope="session")
def small_grasp(tmp_path_factory):
    """A small real `grasp` collection (2 rollouts per agent and object)."""
    return shared_collection(tmp_path_factory, "grasp", "-k", "2")


def tiny_record():
    """A small valid run record (no data behind it) for tests of the record and checkpoint files."""
    import numpy as np

    from affcli.data.normalize import Normalizer
    from affcli.data.sources import DataSource
    from affcli.model.config import Channels, ModelConfig, TrainConfig
    from affcli.run_record import RunRecord

    src = DataSource("/data/insert.zarr", "abc", objects=None)
    norm = Normalizer({"object": np.ones(1, np.float32), "effect": np.zeros(3, np.float32)},
                      {"object": np.ones(1, np.float32), "effect": np.ones(3, np.float32)})
    return RunRecord("blended-cnmp", ModelConfig().for_scenario("insert"), TrainConfig().for_scenario("insert"), Channels((64, 64), 3, (("ur10", 7),), 100, "N"),
                     norm, "insert", src, [src.with_rows("train", 1.0)],
                     {"train": src.with_rows("train"), "test": src.with_rows("test")}, ["a", "b"], ["inserted"])


# Seconds each test file took on two xdist workers (`pytest -n 2 --dist loadfile --junitxml=F`, its
# test times summed per file, 2026-12-17 afternoon). The README's command hands whole files to the two workers; xdist would
# send the files with the most tests first, which left the one-test files that train for a minute
# (test_selection, test_ambiguity) to the end, one worker idle beside them. Longest first instead
# (xdist's own reordering is turned off below). Only the order depends on these figures: a
# stale one costs balance, never a result; files not listed run last, in collection order.
FILE_SECONDS = {
    "test_model.py": 143, "test_eval_report.py": 115, "test_ray_engine.py": 107, "test_imitate.py": 95,
    "test_reliability.py": 85, "test_execute.py": 79, "test_move_ranges.py": 76, "test_ambiguity.py": 67,
    "test_selection.py": 53, "test_ddp.py": 52, "test_ensemble.py": 49, "test_new_agent.py": 48,
    "test_bad_input.py": 47, "test_collect_resume.py": 38, "test_move.py": 35, "test_roll_ranges.py": 25,
    "test_roll.py": 20, "test_grasp_ranges.py": 19, "test_dataset_import.py": 12, "test_dataset_tools.py": 9,
    "test_robots.py": 7, "test_collect_options.py": 6, "test_insert_ranges.py": 5,
}


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: -FILE_SECONDS.get(item.path.name, 0))  # stable: a file's tests keep their order


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):  # pytest-xdist's --dist loadfile: keep the order above
        config.option.loadscopereorder = False
