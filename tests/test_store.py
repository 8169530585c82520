"""The Zarr v3 dataset store: commit protocol, resume, refusals, validation, stats."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from affcli.data.inspect import dataset_info
from affcli.data.stats import compute_stats
from affcli.data.store import (
    FORMAT,
    ArraySpec,
    DatasetStore,
)
from affcli.errors import InputError, StoreError

T, H, W, N = 10, 8, 8, 20
AGENTS = {
    "ur10": {"dof": 6, "joints": [f"u{i}" for i in range(6)], "lower": [-3.0] * 6, "upper": [3.0] * 6,
             "actions": ["push", "lift"]},
    "baxter": {"dof": 7, "joints": [f"b{i}" for i in range(7)], "lower": [-2.0] * 7, "upper": [2.0] * 7,
               "actions": ["push"]},
}


def make_manifest(seed: int = 7, scenario: str = "toy") -> dict:
    return {
        "scenario": scenario,
        "config": {"name": scenario, "rollouts_per_object": 4},
        "agents": AGENTS,
        "objects": [
            {"name": "box", "params": {"size": 0.1}, "split": "train"},
            {"name": "ball", "params": {"radius": 0.05}, "split": "train"},
            {"name": "cyl", "params": {"radius": 0.04, "height": 0.2}, "split": "test"},
        ],
        "actions": ["push", "lift"],
        "outcomes": ["moved", "fell", "none"],
        "effect": {"name": "object_position", "units": "m", "dim": 3},
        "T": T,
        "image_size": [H, W],
        "seed": seed,
        "pybullet_version": "3.2.6",
    }


ARRAYS = {
    "agent": ArraySpec((), "int8"),
    "action": ArraySpec((), "int8"),
    "object": ArraySpec((), "int16"),
    "outcome": ArraySpec((), "int8"),
    "seed": ArraySpec((), "int64"),
    "effect": ArraySpec((T, 3), "float32"),
    "depth": ArraySpec((H, W), "float32"),
    "joints/ur10": ArraySpec((T, 6), "float32"),
    "joints/baxter": ArraySpec((T, 7), "float32"),
}


def make_rows(start: int, n: int) -> dict[str, np.ndarray]:
    """Deterministic rows [start, start+n): row i depends only on i, so reruns reproduce it."""
    idx = np.arange(start, start + n)
    agent = idx % 2  # 0 ur10, 1 baxter
    rows = {
        "agent": agent,
        "action": np.where(agent == 0, idx // 2 % 2, 0),  # baxter only pushes
        "object": idx % 3,
        "outcome": idx // 3 % 3,
        "seed": 1000 + idx,
        "effect": np.stack([np.full((T, 3), 0.01 * i) + np.linspace(0, 1, T)[:, None] for i in idx]),
        "depth": np.stack([np.full((H, W), 1.0 + 0.001 * i) for i in idx]),
        "joints/ur10": np.zeros((n, T, 6)),
        "joints/baxter": np.zeros((n, T, 7)),
    }
    for k, i in enumerate(idx):
        name, dof = ("joints/ur10", 6) if agent[k] == 0 else ("joints/baxter", 7)
        rows[name][k] = np.linspace(-1, 1, T)[:, None] * (1 + np.arange(dof)) * (1 + 0.01 * i)
    return rows


def build(path: Path, batches=(5, 7, 8)) -> DatasetStore:
    store = DatasetStore.create(path, make_manifest(), ARRAYS, N)
    for n in batches:
        store.append(make_rows(store.committed, n))
    store.finalize()
    return store


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "toy.zarr"
    build(path)
    store = DatasetStore.open(path)
    store.validate()
    assert store.complete and store.committed == store.n_rows == N
    expected = make_rows(0, N)
    for name, spec in ARRAYS.items():
        got = store.read(name)
        assert got.shape == (N, *spec.shape) and got.dtype == np.dtype(spec.dtype)
        np.testing.assert_allclose(got, expected[name].astype(spec.dtype))
    np.testing.assert_allclose(store.read("seed", slice(3, 6)), [1003, 1004, 1005])
    np.testing.assert_allclose(store.read("seed", [4, 1]), [1004, 1001])
    m = store.manifest
    assert m["format"] == FORMAT and m["status"] == "complete" and m["arrays"]["effect"]["shape"] == [T, 3]
    assert len(m["config_hash"]) == 64 and m["created"].endswith("+00:00")
    # The manifest property is a copy: editing it changes nothing.
    m["scenario"] = "other"
    assert store.manifest["scenario"] == "toy"


def test_reads_only_committed_rows(tmp_path: Path) -> None:
    store = DatasetStore.create(tmp_path / "s.zarr", make_manifest(), ARRAYS, N)
    store.append(make_rows(0, 6))
    assert store.read("effect").shape == (6, T, 3)
    assert store.read("seed", slice(None)).tolist() == list(range(1000, 1006))
    with pytest.raises(InputError, match="out of range"):
        store.read("seed", [6])
    reopened = DatasetStore.open(tmp_path / "s.zarr")
    assert reopened.committed == 6 and not reopened.complete
    with pytest.raises(StoreError, match="read-only"):
        reopened.append(make_rows(6, 1))


def test_crash_mid_append_then_resume_matches_uninterrupted(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "crash.zarr"
    store = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    store.append(make_rows(0, 8))

    # Crash after some arrays of the next batch were written but before the commit marker:
    # write garbage rows into half the arrays, then fail the manifest write.
    garbage = {name: np.full_like(block, 9) for name, block in make_rows(8, 6).items()}
    for name in list(ARRAYS)[: len(ARRAYS) // 2]:
        store._array(name)[8:14] = garbage[name]
    monkeypatch.setattr(DatasetStore, "_write_manifest", lambda self, *a: (_ for _ in ()).throw(OSError("killed")))
    with pytest.raises(OSError):
        store.append(make_rows(8, 6))
    monkeypatch.undo()
    assert store.committed == 8  # the object never runs ahead of the disk

    resumed = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    assert resumed.committed == 8
    assert resumed.read("effect").shape[0] == 8  # the uncommitted tail is invisible
    while resumed.committed < N:
        resumed.append(make_rows(resumed.committed, min(5, N - resumed.committed)))
    resumed.finalize()
    resumed.validate()

    reference = build(tmp_path / "ref.zarr")
    for name in ARRAYS:
        np.testing.assert_array_equal(resumed.read(name), reference.read(name))
    assert resumed.manifest["stats"] == reference.manifest["stats"]


def test_resume_with_nothing_committed_recreates(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    DatasetStore.create(path, make_manifest(), ARRAYS, N)
    shutil.rmtree(path / "rollouts" / "effect")  # as if killed while creating arrays
    store = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    assert store.committed == 0 and store.read("effect").shape == (0, T, 3)


def test_complete_store_refuses_without_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "done.zarr"
    build(path)
    with pytest.raises(StoreError, match="already complete; use --overwrite"):
        DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    with pytest.raises(StoreError, match="already exists; use --overwrite"):
        DatasetStore.create(path, make_manifest(), ARRAYS, N)
    fresh = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N, overwrite=True)
    assert fresh.committed == 0 and fresh.manifest["status"] == "writing"


def test_different_config_refuses(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    DatasetStore.create(path, make_manifest(), ARRAYS, N).append(make_rows(0, 3))
    with pytest.raises(StoreError, match="scenario 'toy'.*different configuration.*--overwrite"):
        DatasetStore.open_or_resume(path, make_manifest(seed=8), ARRAYS, N)
    with pytest.raises(StoreError, match="different configuration"):
        DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N + 1)
    # Keys outside the hash (e.g. pybullet_version) do not block a resume.
    other = make_manifest() | {"pybullet_version": "3.2.7"}
    assert DatasetStore.open_or_resume(path, other, ARRAYS, N).committed == 3


def test_foreign_directory_refused_even_with_overwrite(tmp_path: Path) -> None:
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"not a dataset")
    for overwrite in (False, True):
        with pytest.raises(StoreError, match="not an affcli dataset; refusing to overwrite"):
            DatasetStore.open_or_resume(foreign, make_manifest(), ARRAYS, N, overwrite=overwrite)
        with pytest.raises(StoreError, match="refusing to overwrite"):
            DatasetStore.create(foreign, make_manifest(), ARRAYS, N, overwrite=overwrite)
    assert (foreign / "holiday.jpg").read_bytes() == b"not a dataset"
    # A plain Zarr v3 group without our manifest is foreign too.
    import zarr

    zarr.open_group(str(tmp_path / "plain.zarr"), mode="w", zarr_format=3).attrs["x"] = 1
    with pytest.raises(StoreError, match="refusing to overwrite"):
        DatasetStore.open_or_resume(tmp_path / "plain.zarr", make_manifest(), ARRAYS, N, overwrite=True)
    assert (tmp_path / "plain.zarr" / "zarr.json").is_file()


def test_open_errors(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no dataset at"):
        DatasetStore.open(tmp_path / "missing.zarr")
    (tmp_path / "file.zarr").write_text("hello")
    with pytest.raises(StoreError, match="it is a file"):
        DatasetStore.open(tmp_path / "file.zarr")
    (tmp_path / "empty").mkdir()
    with pytest.raises(StoreError, match="not a Zarr v3 group"):
        DatasetStore.open(tmp_path / "empty")
    import zarr

    zarr.open_group(str(tmp_path / "plain.zarr"), mode="w", zarr_format=3)
    with pytest.raises(StoreError, match="not an affcli dataset"):
        DatasetStore.open(tmp_path / "plain.zarr")


def test_unwritable_parent_is_reported_before_writing(tmp_path: Path, monkeypatch) -> None:
    import affcli.data.store as store_mod

    # Tests may run as root, where os.access is always True: simulate a read-only directory.
    monkeypatch.setattr(store_mod.os, "access", lambda path, mode: Path(path) != tmp_path)
    with pytest.raises(StoreError, match="is not writable"):
        DatasetStore.open_or_resume(tmp_path / "sub" / "s.zarr", make_manifest(), ARRAYS, N)
    assert not (tmp_path / "sub").exists()


def test_append_rejects_bad_rows(tmp_path: Path) -> None:
    store = DatasetStore.create(tmp_path / "s.zarr", make_manifest(), ARRAYS, N)
    rows = make_rows(0, 4)
    rows["effect"][1, 2, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        store.append(rows)
    rows = make_rows(0, 4)
    rows["depth"] = np.zeros((4, 8, 9))
    with pytest.raises(InputError, match=r"expected \(n, 8, 8\)"):
        store.append(rows)
    rows = make_rows(0, 4)
    rows["seed"] = rows["seed"][:3]
    with pytest.raises(InputError, match="different row counts"):
        store.append(rows)
    rows = make_rows(0, 4)
    del rows["depth"]
    with pytest.raises(InputError, match="missing \\['depth'\\]"):
        store.append(rows)
    rows = make_rows(0, 4)
    rows["agent"] = rows["agent"] + 0.5
    with pytest.raises(InputError, match="cannot be stored as int8"):
        store.append(rows)
    assert store.committed == 0
    store.append(make_rows(0, 18))
    with pytest.raises(StoreError, match="exceed the planned 20"):
        store.append(make_rows(18, 3))
    with pytest.raises(StoreError, match="cannot finalize with 18 of 20"):
        store.finalize()


def test_validate_catches_missing_and_damaged_chunks(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    build(path)
    chunk = next((path / "rollouts" / "effect").rglob("c/*/*/0"))
    chunk.unlink()
    with pytest.raises(StoreError, match=r"rollouts/effect: chunk c/0/0/0 \(rows 0\.\.19\) is missing"):
        DatasetStore.open(path).validate()

    build(tmp_path / "t.zarr")
    depth_chunk = next((tmp_path / "t.zarr" / "rollouts" / "depth").rglob("c/*/*/0"))
    depth_chunk.write_bytes(b"\x00garbage")
    with pytest.raises(StoreError, match="rollouts/depth cannot be read"):
        DatasetStore.open(tmp_path / "t.zarr").validate()


def _edit_manifest(path: Path, edit) -> None:
    meta = path / "zarr.json"
    root = json.loads(meta.read_text())
    edit(root["attributes"]["affcli"])
    meta.write_text(json.dumps(root))


def test_validate_catches_wrong_manifest(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    build(path)

    def shrink_tables(m: dict) -> None:
        m["outcomes"] = ["moved"]
        m["stats"]["effect"]["std"][0] = float("nan")

    _edit_manifest(path, shrink_tables)
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path).validate()
    message = str(err.value)
    assert "outcome codes span 0..2, the manifest table has 1 entries" in message
    assert "stats for 'effect'" in message  # every problem in one message

    _edit_manifest(path, lambda m: m["arrays"]["depth"].update(shape=[4, 4]))
    with pytest.raises(StoreError, match=r"rollouts/depth is \(20, 8, 8\) float32, manifest says \(20, 4, 4\)"):
        DatasetStore.open(path)

    _edit_manifest(path, lambda m: m.update(format_version=99))
    with pytest.raises(StoreError, match="format version 99 is not supported"):
        DatasetStore.open(path)

    unfinished = DatasetStore.create(tmp_path / "u.zarr", make_manifest(), ARRAYS, N)
    unfinished.append(make_rows(0, 5))
    with pytest.raises(StoreError, match="status is 'writing'.*\n.*5 of 20 planned rows committed"):
        unfinished.validate()


def test_stats(tmp_path: Path) -> None:
    store = build(tmp_path / "s.zarr")
    stats = store.manifest["stats"]
    rows = make_rows(0, N)
    effect = rows["effect"].astype(np.float32).reshape(-1, 3)
    np.testing.assert_allclose(stats["effect"]["mean"], effect.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats["effect"]["std"], effect.std(0), rtol=1e-4)
    np.testing.assert_allclose(stats["effect"]["max"], effect.max(0), rtol=1e-6)
    ur10 = rows["joints/ur10"][rows["agent"] == 0].astype(np.float32).reshape(-1, 6)
    np.testing.assert_allclose(stats["joints/ur10"]["mean"], ur10.mean(0), atol=1e-6)
    np.testing.assert_allclose(stats["joints/ur10"]["std"], ur10.std(0), rtol=1e-4)
    assert len(stats["joints/baxter"]["mean"]) == 7
    assert isinstance(stats["depth"]["mean"], float) and stats["depth"]["std"] >= 1e-6
    np.testing.assert_allclose(stats["depth"]["min"], 1.0, rtol=1e-6)
    json.dumps(stats)
    assert compute_stats(store) == stats


def test_info_outcome_counts(tmp_path: Path) -> None:
    store = build(tmp_path / "s.zarr")
    info = dataset_info(store)
    assert info["scenario"] == "toy" and info["rollouts"] == N and info["status"] == "complete"
    assert info["agents"] == ["ur10", "baxter"]
    assert info["objects"][2] == {"name": "cyl", "params": {"radius": 0.04, "height": 0.2}, "split": "test"}
    rows = make_rows(0, N)
    m = make_manifest()
    expected: dict[tuple, int] = {}
    for i in range(N):
        key = (
            list(m["agents"])[rows["agent"][i]],
            m["objects"][rows["object"][i]]["name"],
            m["actions"][rows["action"][i]],
            m["outcomes"][rows["outcome"][i]],
        )
        expected[key] = expected.get(key, 0) + 1
    got = {(r["agent"], r["object"], r["action"], r["outcome"]): r["count"] for r in info["outcomes"]}
    assert got == expected and sum(got.values()) == N
    keys = [(r["agent"], r["object"], r["action"], r["outcome"]) for r in info["outcomes"]]
    assert keys == sorted(keys)


def test_a_ctrl_c_right_after_a_commit_neither_duplicates_nor_loses_rows(tmp_path: Path, monkeypatch) -> None:
    """collect's commit loop: a KeyboardInterrupt that lands after a batch's commit marker but before
    the loop forgets the batch (the window a Ctrl-C right after a commit hits) must not append that
    batch again when the loop flushes on its way out; the resumed store equals the uninterrupted one."""
    from affcli.collect import COMMIT_EVERY, _commit

    path = tmp_path / "c.zarr"
    store = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    real = DatasetStore.append

    def append_then_interrupt(self, rows):
        real(self, rows)
        if self.committed == COMMIT_EVERY:  # the first batch is committed: Ctrl-C now
            raise KeyboardInterrupt

    monkeypatch.setattr(DatasetStore, "append", append_then_interrupt)
    one_row = lambda i: make_rows(i, 1)  # noqa: E731
    with pytest.raises(KeyboardInterrupt):
        _commit(store, "test", (one_row(i) for i in range(N)), False, 0, N)
    monkeypatch.undo()
    resumed = DatasetStore.open_or_resume(path, make_manifest(), ARRAYS, N)
    assert resumed.committed == COMMIT_EVERY
    _commit(resumed, "test", (one_row(i) for i in range(resumed.committed, N)), False, resumed.committed, N)
    resumed.finalize()
    reference = build(tmp_path / "ref.zarr")
    for name in ARRAYS:
        np.testing.assert_array_equal(resumed.read(name), reference.read(name))
