"""What a user's data survives: --overwrite deletes only a run, one writer per store or run folder,
Ctrl-C exits 130 with a checkpoint / the finished rollouts kept and the work resumable."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, TINY_MODEL, run_cli, tiny_record

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier

TINY = TINY_MODEL + """
[train]
batch_size = 8
eval_every = 10
checkpoint_every = 100000
latents_every = 0
threads = 1
"""


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _popen(*args: str, env: dict | None = None) -> subprocess.Popen:
    """`affcli ARGS` in its own process group, as a shell runs a foreground job (Ctrl-C reaches the group)."""
    # a shell's foreground job has Ctrl-C at its default even when the shell itself was started in the
    # background (a background job of a non-interactive shell, e.g. `cmd &`, inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: the test would see the job run to its end)
    return subprocess.Popen([sys.executable, "-c", "from affcli.cli.app import main; main()", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, **(env or {})},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(cond, timeout: float, proc: subprocess.Popen) -> None:
    t0 = time.monotonic()
    while not cond():
        assert proc.poll() is None, f"finished early: {proc.communicate()}"
        assert time.monotonic() - t0 < timeout, "timed out waiting"
        time.sleep(0.1)


def _ctrl_c(proc: subprocess.Popen) -> tuple[int, str]:
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def _tree(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_overwrite_never_empties_a_folder_that_is_not_a_run(small_insert, tiny, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("a user's own file")
    (mine / "sub").mkdir()
    (mine / "sub" / "data.csv").write_text("1,2\n")
    before = _tree(mine)
    for extra in ((), ("--overwrite",)):
        proc = run_cli("train", str(small_insert), "--out", str(mine), "--config", str(tiny), "--steps", "5", "-q", *extra)
        assert proc.returncode == 2, proc.stderr
        assert "not an affcli run folder" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
        assert _tree(mine) == before


def test_overwrite_replaces_a_run(small_insert, tiny, tmp_path):
    run = tmp_path / "run"
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "5", "-q", check_rc=0)
    proc = run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "5", "-q")
    assert proc.returncode == 2 and "--overwrite" in proc.stderr
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "10", "-q", "--overwrite", check_rc=0)
    assert (run / "latest").read_text().strip() == "ckpt-00000010"
    assert sorted(p.name for p in run.iterdir()) == ["ckpt-00000010", "latest", "metrics.jsonl"]


def test_resume_refuses_another_dataset(small_insert, small_grasp, tiny, tmp_path):
    run = tmp_path / "run"
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "5", "-q", check_rc=0)
    before = _tree(run)
    proc = run_cli("train", str(small_grasp), "--out", str(run), "--steps", "10", "--resume", "-q")
    assert proc.returncode == 2 and "was trained on" in proc.stderr
    assert _tree(run) == before


def test_a_second_writer_is_refused_naming_the_holder(small_insert, tiny, tmp_path):
    from affcli.lock import writer_lock

    store, run = tmp_path / "new.zarr", tmp_path / "run"
    with writer_lock(store), writer_lock(run):
        collect = run_cli("collect", "insert", "-k", "1", "--out", str(store), "-q")
        train = run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "5", "-q")
    for proc in (collect, train):
        assert proc.returncode == 2, proc.stderr
        assert "being written by another process" in proc.stderr and f"pid {os.getpid()}" in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert not store.exists() and not run.exists()
    # the lock is gone with its holder: now both go through
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "5", "-q", check_rc=0)


def test_two_collections_into_one_store_started_together(tmp_path):
    store = tmp_path / "both.zarr"
    procs = [_popen("collect", "insert", "-k", "1", "--out", str(store), "-q", "-j", "1") for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    assert "being written by another process" in next(err for rc, err in results if rc == 2)
    run_cli("dataset", "validate", str(store), check_rc=0)


def test_ctrl_c_during_collect_exits_130_and_resumes(tmp_path):
    from affcli.data.store import DatasetStore

    store = tmp_path / "insert.zarr"
    proc = _popen("collect", "insert", "-k", "3", "--out", str(store), "-q", "-j", "2")

    def committed() -> int:
        try:
            return json.loads((store / "zarr.json").read_text())["attributes"]["affcli"]["committed"]
        except (OSError, ValueError, KeyError):
            return 0

    _wait_for(lambda: committed() >= 8, 240, proc)
    rc, err = _ctrl_c(proc)
    assert rc == 130, err
    assert "Traceback" not in err and "interrupted; re-run the same command to resume" in err
    partial = DatasetStore.open(store)
    assert not partial.complete and 8 <= partial.committed < partial.n_rows
    run_cli("collect", "insert", "-k", "3", "--out", str(store), "-q", check_rc=0)
    run_cli("dataset", "validate", str(store), check_rc=0)


def test_ctrl_c_during_train_checkpoints_and_resumes(small_insert, tiny, tmp_path):
    run = tmp_path / "run"
    proc = _popen("train", str(small_insert), "--out", str(run), "--config", str(tiny), "--steps", "100000", "-q")
    _wait_for(lambda: (run / "metrics.jsonl").is_file() and (run / "metrics.jsonl").stat().st_size > 0, 240, proc)
    rc, err = _ctrl_c(proc)
    assert rc == 130, err
    assert "Traceback" not in err and "add --resume" in err
    step = int((run / "latest").read_text().strip().removeprefix("ckpt-"))
    assert step >= 10  # the step reached, not the last periodic checkpoint (there was none)
    meta = json.loads((run / f"ckpt-{step:08d}" / "meta.json").read_text())
    assert meta["step"] == step
    assert not list(run.glob(".ckpt-*"))  # no half-written checkpoint folder
    run_cli("train", str(small_insert), "--out", str(run), "--steps", str(step + 5), "--resume", "-q", check_rc=0)
    assert (run / "latest").read_text().strip() == f"ckpt-{step + 5:08d}"


def test_ctrl_c_between_the_checkpoint_test_and_the_stop_still_checkpoints(small_insert, tiny, tmp_path, monkeypatch):
    """Ctrl-C landing just after a step's checkpoint decision (during the progress update) must not
    stop that step without a checkpoint: the SIGINT is raised there deterministically."""
    from affcli import train as train_mod
    from affcli.model.config import load_config_file

    real = train_mod._progress

    class SigintOnUpdate:
        def __init__(self, bar):
            self.bar, self.sent = bar, False

        def __enter__(self):
            self.bar.__enter__()
            return self

        def __exit__(self, *exc):
            return self.bar.__exit__(*exc)

        def add_task(self, *a, **k):
            return self.bar.add_task(*a, **k)

        def update(self, task, **fields):
            self.bar.update(task, **fields)
            if "completed" in fields and fields["completed"] >= 3 and not self.sent:
                self.sent = True
                os.kill(os.getpid(), signal.SIGINT)  # handled right here, before the loop tests the flag again

    monkeypatch.setattr(train_mod, "_progress", lambda *a: SigintOnUpdate(real(*a)))
    mcfg, tcfg = load_config_file(tiny)
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(train_mod.TrainRun(small_insert, run, mcfg, tcfg), progress=False, steps_override=None)
    assert (run / "latest").read_text().strip() == "ckpt-00000004"  # the step after the one interrupted


def test_wall_clock_checkpoints(small_insert, tiny, tmp_path):
    cfg = tmp_path / "clock.toml"
    cfg.write_text(TINY + "checkpoint_seconds = 0.001\n")
    run = tmp_path / "run"
    run_cli("train", str(small_insert), "--out", str(run), "--config", str(cfg), "--steps", "6", "-q", check_rc=0)
    # every step is past the wall-clock interval: the newest two are kept
    assert sorted(p.name for p in run.glob("ckpt-*")) == ["ckpt-00000005", "ckpt-00000006"]


def test_eval_sets_keep_their_order_through_meta_json():
    from affcli.evaluation.evaluator import eval_order

    fresh = {"train": 1, "demo": 2, "test": 3}  # as new_record / transfer_record build them
    assert eval_order(fresh) == eval_order(json.loads(json.dumps(fresh, sort_keys=True))) == ["demo", "test", "train"]


def test_failed_checkpoint_save_leaves_no_temporary_folder(tmp_path, monkeypatch):
    import torch

    from affcli import checkpoint

    model = torch.nn.Linear(2, 2)
    checkpoint.save(tmp_path, tiny_record().copy(step=1), model, None)

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(checkpoint, "write_meta", full_disk)
    with pytest.raises(OSError):
        checkpoint.save(tmp_path, tiny_record().copy(step=2), model, None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt-00000001", "latest"]
    assert checkpoint.load(tmp_path).step == 1


def test_query_inputs_are_bounded_and_typed(tmp_path):
    from affcli.errors import InputError
    from affcli.io import MAX_FILE_BYTES, read_image, read_trajectory

    big = tmp_path / "big.npy"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)
    cases = {"big.npy": None, "complex.npy": np.ones((10, 3), complex), "bool.npy": np.ones((10, 3), bool),
             "text.npy": np.array([["a", "b", "c"]]), "empty.npy": b""}
    for name, value in cases.items():
        path = tmp_path / name
        if isinstance(value, bytes):
            path.write_bytes(value)
        elif value is not None:
            np.save(path, value)
        with pytest.raises(InputError):
            read_trajectory(path, 3)
    np.save(tmp_path / "neg.npy", -np.ones((8, 8)))
    with pytest.raises(InputError, match="negative depth"):
        read_image(tmp_path / "neg.npy")


def test_transfer_resume_refuses_another_parent(small_insert, tiny, tmp_path):
    """A transfer run continued with --resume must come from the checkpoint given: another parent
    (or the same run at another step) is one line, exit 2, and the run is left as it was."""
    a, b, out = tmp_path / "a", tmp_path / "b", tmp_path / "t"
    run_cli("train", str(small_insert), "--out", str(a), "--config", str(tiny), "--steps", "5", "-q", check_rc=0)
    run_cli("train", str(small_insert), "--out", str(b), "--config", str(tiny), "--steps", "5", "--seed", "1", "-q", check_rc=0)
    run_cli("transfer", str(a), "--demo", str(small_insert), "--steps", "3", "--out", str(out), "-q", check_rc=0)
    before = _tree(out)
    proc = run_cli("transfer", str(b), "--demo", str(small_insert), "--steps", "6", "--out", str(out), "--resume", "-q")
    assert proc.returncode == 2 and "was transferred from" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert _tree(out) == before


def test_report_runs_of_other_steps_are_resumed_or_refused(small_insert, tiny, tmp_path):
    """`affcli report` finds its runs by name: one an earlier, shorter report left is trained on to the
    steps asked (not silently reused at its own), and one of more steps is refused, not cut short."""
    from affcli.errors import InputError
    from affcli.report.plan import ReportPlan
    from affcli.report.runs import ensure_run

    runs = tmp_path / "runs"
    plan = ReportPlan(scenario="insert", dataset=small_insert, runs=runs, out=tmp_path / "out", config=tiny, steps=4)
    ensure_run(plan, "blended-s0")
    assert sorted(p.name for p in (runs / "blended-s0").glob("ckpt-*")) == ["ckpt-00000004"]
    (runs / "blended-s0" / "execution-ur10-from-effect.json").write_text("{}")  # a report's cache beside the run
    longer = ensure_run(ReportPlan(scenario="insert", dataset=small_insert, runs=runs, out=tmp_path / "out", config=tiny, steps=8), "blended-s0")
    assert (runs / "blended-s0" / "ckpt-00000008").is_dir() and json.loads((longer / "meta.json").read_text())["train"]["steps"] == 8
    with pytest.raises(InputError, match="holds a run of 8 steps"):
        ensure_run(plan, "blended-s0")


def test_report_transfer_is_made_again_when_its_parent_has_trained_on(small_insert, tiny, tmp_path):
    """roll's Table III transfers are found by name too: one made from an initial run that has since
    trained on (a longer report) is made again from the new checkpoint, not resumed from the old one."""
    from affcli import checkpoint
    from affcli.report.plan import ReportPlan
    from affcli.report.runs import ensure_run
    from affcli.report.scenarios.roll_transfer import _transfer_run

    runs = tmp_path / "runs"
    plan = lambda steps: ReportPlan(scenario="insert", dataset=small_insert, runs=runs, out=tmp_path / "out",  # noqa: E731
                                    config=tiny, steps=steps, transfer_steps=3)
    out = runs / "init-then-demo"
    first = _transfer_run(plan(4), ensure_run(plan(4), "init"), small_insert, out)
    made = (first / "meta.json").stat().st_mtime
    assert _transfer_run(plan(4), ensure_run(plan(4), "init"), small_insert, out) == first
    assert (first / "meta.json").stat().st_mtime == made  # found, not trained again
    again = _transfer_run(plan(8), ensure_run(plan(8), "init"), small_insert, out)
    assert checkpoint.load(again).record.parent["step"] == 8 and checkpoint.load(again).step == 3
