"""Reliability of the data layer: open() refuses damaged stores cheaply, reads of damaged chunks raise
StoreError (one line), manifest shapes are checked, and arrays describe themselves to plain zarr."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr

import affcli.data.store as store_mod
from affcli.data.inspect import dataset_info, export_rollout
from affcli.data.store import ArraySpec, DatasetStore, _read_manifest_or_none, config_hash
from affcli.data.tuples import load_rollouts
from affcli.errors import StoreError
from conftest import run_cli

T, H, W, N = 6, 4, 5, 10
AGENTS = {
    "ur10": {"dof": 3, "joints": ["a", "b", "gripper_closure"], "lower": [-3, -3, 0], "upper": [3, 3, 1]},
    "baxter": {"dof": 4, "joints": ["c", "d", "e", "gripper_closure"], "lower": [-2] * 3 + [0], "upper": [2] * 3 + [1]},
}
ARRAYS = {
    "agent": ArraySpec((), "int16"),
    "action": ArraySpec((), "int16"),
    "object": ArraySpec((), "int16"),
    "outcome": ArraySpec((), "int16"),
    "seed": ArraySpec((), "int64"),
    "effect": ArraySpec((T, 3), "float32"),
    "depth": ArraySpec((H, W), "float32"),
    "joints/ur10": ArraySpec((T, 3), "float32"),
    "joints/baxter": ArraySpec((T, 4), "float32"),
    "direction": ArraySpec((1,), "float32"),
    "object_pose": ArraySpec((4,), "float32"),
}


def manifest() -> dict:
    return {
        "scenario": "toy",
        "config": {"name": "toy"},
        "agents": AGENTS,
        "objects": [{"name": "box", "params": {}, "split": "train"}, {"name": "cyl", "params": {}, "split": "test"}],
        "actions": ["push"],
        "outcomes": ["moved", "none"],
        "effect": {"name": "wrist_force", "units": "N", "dim": 3},
        "T": T,
        "image_size": [H, W],
        "seed": 3,
        "pybullet_version": "3.2.6",
        "tuple_by": ["object", "outcome", "direction"],
        "directions": ["left", "right"],
    }


def rows(start: int, n: int) -> dict[str, np.ndarray]:
    idx = np.arange(start, start + n)
    agent = idx % 2
    out = {
        "agent": agent, "action": np.zeros(n), "object": idx % 2, "outcome": idx // 2 % 2, "seed": 100 + idx,
        "effect": np.stack([np.full((T, 3), 0.1 * i) for i in idx]),
        "depth": np.stack([np.full((H, W), 1.0 + 0.01 * i) for i in idx]),
        "joints/ur10": np.zeros((n, T, 3)), "joints/baxter": np.zeros((n, T, 4)),
        "direction": (idx % 2)[:, None].astype(float), "object_pose": np.tile(idx[:, None], (1, 4)) * 0.1,
    }
    for k, i in enumerate(idx):
        name = "joints/ur10" if agent[k] == 0 else "joints/baxter"
        out[name][k] = 0.1 * (i + 1)
    return {k: np.asarray(v).astype(ARRAYS[k].dtype) for k, v in out.items()}


def build(path: Path) -> Path:
    store = DatasetStore.create(path, manifest(), ARRAYS, N)
    store.append(rows(0, 4))
    store.append(rows(4, N - 4))
    store.finalize()
    return path


def chunk(path: Path, name: str) -> Path:
    files = sorted(p for p in (path / "rollouts" / name / "c").rglob("*") if p.is_file())
    assert files, name
    return files[0]


def one_line(err: pytest.ExceptionInfo) -> str:
    message = str(err.value)
    assert "\n" not in message, message
    return message


def edit_root(path: Path, edit) -> None:
    meta = path / "zarr.json"
    root = json.loads(meta.read_text())
    edit(root["attributes"]["affcli"])
    meta.write_text(json.dumps(root))


# ---------------------------------------------------------------------- damaged chunks


def test_deleted_chunk_refused_at_open(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    chunk(path, "depth").unlink()
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path)
    message = one_line(err)
    assert "rollouts/depth: chunk c/0/0/0 (rows 0..9) is missing" in message
    assert "affcli dataset validate" in message
    with pytest.raises(StoreError, match="rollouts/depth.*missing"):
        load_rollouts(path)  # what train / imitate use: no more training on zeros
    # validate still lists everything (open(check=False) is what it needs)
    with pytest.raises(StoreError, match=r"rollouts/depth: chunk c/0/0/0 \(rows 0\.\.9\) is missing"):
        DatasetStore.open(path, check=False).validate()


def test_resume_refuses_a_store_with_a_missing_committed_chunk(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    DatasetStore.create(path, manifest(), ARRAYS, N).append(rows(0, 4))
    chunk(path, "effect").unlink()
    with pytest.raises(StoreError, match="rollouts/effect: chunk .* is missing"):
        DatasetStore.open_or_resume(path, manifest(), ARRAYS, N)


def test_zero_byte_chunk_refused_at_open(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    chunk(path, "joints/baxter").write_bytes(b"")
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path)
    assert "rollouts/joints/baxter: chunk c/0/0/0 (rows 0..9) is empty (0 bytes)" in one_line(err)


def test_garbage_chunk_read_raises_store_error(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    chunk(path, "depth").write_bytes(b"\x00garbage")
    store = DatasetStore.open(path)  # file present and non-empty: only decoding shows the damage
    np.testing.assert_array_equal(store.read("seed"), 100 + np.arange(N))  # other arrays still read
    with pytest.raises(StoreError) as err:
        store.read("depth", [2])
    message = one_line(err)
    assert "array rollouts/depth cannot be read" in message and "affcli dataset validate" in message
    with pytest.raises(StoreError, match="rollouts/depth cannot be read"):
        list(store.blocks("depth"))
    with pytest.raises(StoreError) as err:
        load_rollouts(path)
    assert "rollouts/depth cannot be read" in one_line(err)
    with pytest.raises(StoreError, match="rollouts/depth cannot be read"):
        export_rollout(store, 1, tmp_path / "export")
    with pytest.raises(StoreError) as err:
        store.validate()
    assert "array rollouts/depth cannot be read: RuntimeError" in str(err.value)


def test_garbage_code_chunk_under_info(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    chunk(path, "outcome").write_bytes(b"\x01\x02\x03")
    with pytest.raises(StoreError) as err:
        dataset_info(DatasetStore.open(path))
    assert "rollouts/outcome cannot be read" in one_line(err)


def test_out_of_range_codes_are_store_errors(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    edit_root(path, lambda m: m.update(outcomes=["moved"]))  # codes 0..1, table of 1
    store = DatasetStore.open(path)  # content: only validate (or a read) sees it
    with pytest.raises(StoreError, match="does not index the manifest table 'outcomes'"):
        dataset_info(store)
    with pytest.raises(StoreError, match="outcome holds codes 0..1, the manifest table has 1 entries"):
        load_rollouts(path)


def test_cli_show_and_export_of_damaged_store_exit_cleanly(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    chunk(path, "depth").write_bytes(b"\x00garbage")
    proc = run_cli("dataset", "export", str(path), "-r", "0", "-o", str(tmp_path / "out"), timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "rollouts/depth cannot be read" in proc.stderr and "affcli dataset validate" in proc.stderr


# ---------------------------------------------------------------------- manifest shapes


@pytest.mark.parametrize("root", [[1, 2], 5, "text"])
def test_root_json_not_an_object(tmp_path: Path, root) -> None:
    path = build(tmp_path / "s.zarr")
    (path / "zarr.json").write_text(json.dumps(root))
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path)
    assert "zarr.json holds a JSON" in one_line(err)
    assert _read_manifest_or_none(path) is None  # used to crash on .get of a list
    with pytest.raises(StoreError, match="not an affcli dataset; refusing to overwrite"):
        DatasetStore.open_or_resume(path, manifest(), ARRAYS, N, overwrite=True)
    (path / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": [1]}))
    assert _read_manifest_or_none(path) is None


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda m: m.update(agents=list(m["agents"])), "manifest agents is a JSON list"),
        (lambda m: m.pop("agents"), "manifest lacks 'agents'"),
        (lambda m: m.pop("outcomes"), "manifest lacks 'outcomes'"),
        (lambda m: m.update(objects={"box": {}}), "manifest objects is a JSON object"),
        (lambda m: m.update(objects=["box", "cyl"]), r"manifest objects\[0\] is not an object with a string name"),
        (lambda m: m.update(actions="push"), "manifest actions is not a list of names"),
        (lambda m: m["agents"]["ur10"].pop("dof"), r"manifest agents\['ur10'\] has no positive integer dof"),
        (lambda m: m["agents"]["ur10"].update(dof=5), r"agents\['ur10'\] has dof 5, array joints/ur10 has 3 columns"),
        (lambda m: m.update(committed="10"), "manifest committed is '10'"),
        (lambda m: m.update(committed=True), "manifest committed is True"),
        (lambda m: m.update(effect=[1]), "manifest effect is a JSON list"),
    ],
)
def test_bad_manifest_shapes_refused(tmp_path: Path, edit, expect) -> None:
    path = build(tmp_path / "s.zarr")
    edit_root(path, edit)
    with pytest.raises(StoreError, match=expect) as err:
        DatasetStore.open(path)
    one_line(err)
    with pytest.raises(StoreError, match=expect):
        DatasetStore.open(path, check=False).validate()


def test_validate_lists_every_manifest_problem(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    edit_root(path, lambda m: m.update(agents=["ur10", "baxter"], actions=3))
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path, check=False).validate()
    message = str(err.value)
    assert "manifest agents is a JSON list" in message and "manifest actions is not a list" in message


def test_open_message_is_bounded(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    for name in ARRAYS:
        chunk(path, name).unlink()
    with pytest.raises(StoreError) as err:
        DatasetStore.open(path)
    assert f"and {len(ARRAYS) - 5} more" in one_line(err)


def test_negative_depth_refused_by_validate_and_load(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    store = DatasetStore.create(path, manifest(), ARRAYS, N)
    bad = rows(0, N)
    bad["depth"][3, 1, 1] = -0.5
    store.append(bad)
    store.finalize()
    with pytest.raises(StoreError, match=r"rollouts/depth rows 0\.\.9: negative depth -0\.5"):
        DatasetStore.open(path).validate()
    with pytest.raises(StoreError, match="depth holds negative values"):
        load_rollouts(path)


def test_a_duration_of_zero_is_refused_by_validate_and_load(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    store = DatasetStore.create(path, manifest(), {**ARRAYS, "duration": ArraySpec((), "float32")}, N)
    bad = {**rows(0, N), "duration": np.full(N, 4.5)}
    bad["duration"][7] = 0.0
    store.append(bad)
    store.finalize()
    with pytest.raises(StoreError, match=r"rollouts/duration rows 0\.\.9: a duration of 0 s"):
        DatasetStore.open(path).validate()
    with pytest.raises(StoreError, match="duration holds a duration ≤ 0 s"):
        load_rollouts(path)


# ---------------------------------------------------------------------- self-description


def test_arrays_describe_themselves_to_plain_zarr(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    group = zarr.open_group(str(path), mode="r")
    committed = group.attrs["affcli"]["committed"]
    assert "committed" in group["rollouts"].attrs["description"]

    depth = group["rollouts/depth"]
    assert depth.metadata.dimension_names == ("rollout", "y", "x")
    assert depth.attrs["units"] == "m" and depth.attrs["affcli_schema"] == 1

    effect = group["rollouts/effect"]
    assert effect.metadata.dimension_names == ("rollout", "time", "effect_dim")
    assert effect.attrs["units"] == "N" and effect.attrs["effect_name"] == "wrist_force"

    agent = group["rollouts/agent"]
    assert agent.metadata.dimension_names == ("rollout",)
    assert agent.attrs["units"] == "code into manifest agents" and agent.attrs["code_table"] == "agents"
    assert group["rollouts/direction"].attrs["code_table"] == "directions"
    assert group["rollouts/object_pose"].metadata.dimension_names == ("rollout", "axis1")
    assert "units" not in group["rollouts/object_pose"].attrs and "units" not in group["rollouts/seed"].attrs

    codes = agent[:committed]
    for code, name in enumerate(AGENTS):
        joints = group[f"rollouts/joints/{name}"]
        attrs = joints.attrs
        assert joints.metadata.dimension_names == ("rollout", "time", "joint")
        assert attrs["agent"] == name and attrs["agent_code"] == code
        assert attrs["column_names"] == AGENTS[name]["joints"]
        assert attrs["column_units"] == ["rad"] * (AGENTS[name]["dof"] - 1) + ["1"]
        assert attrs["units"] == "mixed" and f"!= {code}" in attrs["padding"]
        data = joints[:committed]
        assert not data[codes != code].any()  # the padding rows really are zeros
        assert data[codes == code].all()
    for name in ARRAYS:
        assert isinstance(group[f"rollouts/{name}"].attrs["description"], str)


def test_attributes_change_no_data_chunking_or_manifest(tmp_path: Path, monkeypatch) -> None:
    new = build(tmp_path / "new.zarr")
    monkeypatch.setattr(store_mod, "array_metadata", lambda name, spec, manifest: ({}, None))
    old = build(tmp_path / "old.zarr")
    monkeypatch.undo()
    for name in ARRAYS:
        a, b = (json.loads((p / "rollouts" / name / "zarr.json").read_text()) for p in (new, old))
        for meta in (a, b):
            meta.pop("attributes", None)
            meta.pop("dimension_names", None)
        assert a == b, name  # shape, chunk grid, codecs, fill value: identical
        files = sorted(f.relative_to(new) for f in (new / "rollouts" / name).rglob("*") if f.is_file() and f.name != "zarr.json")
        assert files
        for f in files:
            assert (new / f).read_bytes() == (old / f).read_bytes(), f  # bit-identical chunks
    m_new, m_old = (DatasetStore.open(p).manifest for p in (new, old))
    m_new.pop("created"), m_old.pop("created")
    assert m_new == m_old and m_new["config_hash"] == config_hash(manifest())


def test_store_without_new_attributes_still_opens_and_validates(tmp_path: Path) -> None:
    path = build(tmp_path / "s.zarr")
    # Make it look as written before this change: no array attributes, no dimension names, an
    # implicit-looking rollouts group.
    for meta in path.rglob("zarr.json"):
        if meta.parent == path:
            continue
        obj = json.loads(meta.read_text())
        obj["attributes"] = {}
        obj.pop("dimension_names", None)
        meta.write_text(json.dumps(obj))
    store = DatasetStore.open(path)
    store.validate()
    ro = load_rollouts(path)
    np.testing.assert_array_equal(ro.depth, rows(0, N)["depth"])
    assert dataset_info(store)["rollouts"] == N


def test_array_with_empty_rows_opens(tmp_path: Path) -> None:
    arrays = {**ARRAYS, "nothing": ArraySpec((0,), "float32")}
    store = DatasetStore.create(tmp_path / "s.zarr", manifest(), arrays, N)
    store.append({**rows(0, N), "nothing": np.zeros((N, 0), np.float32)})
    store.finalize()
    DatasetStore.open(tmp_path / "s.zarr").validate()


def test_open_cost_is_metadata_only(tmp_path: Path, monkeypatch) -> None:
    path = build(tmp_path / "s.zarr")
    calls = []
    monkeypatch.setattr(DatasetStore, "_read", lambda self, *a, **k: calls.append(a))
    DatasetStore.open(path)
    assert calls == []  # no chunk is decoded by open
    shutil.rmtree(tmp_path / "s.zarr" / "rollouts" / "seed")
    with pytest.raises(StoreError, match="array rollouts/seed is missing"):
        DatasetStore.open(path)


def test_joint_units_follow_the_manifest_joint_names(tmp_path: Path) -> None:
    m = manifest()
    m["agents"] = {"ur10": {"dof": 3, "joints": ["a", "b", "c"]}, "baxter": {"dof": 4}}  # no closure named / no names
    DatasetStore.create(tmp_path / "s.zarr", m, ARRAYS, N)
    group = zarr.open_group(str(tmp_path / "s.zarr"), mode="r")
    assert group["rollouts/joints/ur10"].attrs["column_units"] == ["rad"] * 3
    assert group["rollouts/joints/ur10"].attrs["units"] == "rad"
    baxter = group["rollouts/joints/baxter"].attrs  # affcli's convention: arm joints, then the closure
    assert baxter["column_names"] == ["joint0", "joint1", "joint2", "gripper_closure"]
    assert baxter["column_units"] == ["rad", "rad", "rad", "1"] and baxter["units"] == "mixed"
