"""`affcli dataset merge|filter|split|migrate` and `show` of many rollouts, on small stores built
through DatasetStore (one per module) and, marked heavy, on the session's real `insert` collection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from affcli.cli.app import run
from affcli.data.sources import DataSource, source_tuples
from affcli.data.store import ArraySpec, DatasetStore
from affcli.data.rows import parse_rows, rows_text
from affcli.data.tuples import load_rollouts
from affcli.errors import InputError

T, H, W = 6, 8, 8
OBJECTS = [("box", "train"), ("ball", "train"), ("cyl", "test")]
AGENTS = {"ur10": 2, "baxter": 3}


def build(path: Path, seed: int = 0, n: int = 24, T: int = T, noise: float = 0.01, agent_params: dict | None = None) -> Path:
    """A collect-like store: 2 agents, 3 objects, 2 outcomes, a per-row seed; row i's content is a
    function of (seed, i) only, so that two builds with one seed hold the same rollouts."""
    agents = {a: {"dof": d, "joints": [f"{a}{k}" for k in range(d)], "lower": [-1.0] * d, "upper": [1.0] * d,
                  "actions": ["push"]} for a, d in AGENTS.items()}
    manifest = {
        "scenario": "toy", "seed": seed, "T": T, "image_size": [H, W], "pybullet_version": "x",
        "config": {"agents": list(AGENTS), "objects": [{"name": o, "size": 1, "split": s} for o, s in OBJECTS],
                   "rollouts_per_object": 4, "noise": noise, **({"agent_params": agent_params} if agent_params else {})},
        "agents": agents,
        "objects": [{"name": o, "params": {"size": 1}, "split": s} for o, s in OBJECTS],
        "actions": ["push"], "outcomes": ["moved", "fell"],
        "effect": {"name": "object_position", "units": "m", "dim": 2},
        "tuple_by": ["object", "outcome"], "action_channel": "measured",
    }
    arrays = {"agent": ArraySpec((), "int16"), "action": ArraySpec((), "int16"), "object": ArraySpec((), "int16"),
              "outcome": ArraySpec((), "int16"), "seed": ArraySpec((), "int64"),
              "effect": ArraySpec((T, 2), "float32"), "depth": ArraySpec((H, W), "float32"),
              **{f"joints/{a}": ArraySpec((T, d), "float32") for a, d in AGENTS.items()}}
    i = np.arange(n)
    agent = i % 2
    rng = np.random.default_rng(seed)
    rows = {"agent": agent, "action": np.zeros(n, int), "object": (i // 2) % 3, "outcome": (i // 6) % 2,
            "seed": seed * 1000 + i, "effect": rng.random((n, T, 2)), "depth": 1 + rng.random((n, H, W))}
    for code, (a, d) in enumerate(AGENTS.items()):
        rows[f"joints/{a}"] = rng.random((n, T, d)) * (agent == code)[:, None, None]
    store = DatasetStore.create(path, manifest, arrays, n)
    store.append({k: np.asarray(v) for k, v in rows.items()})
    store.finalize()
    return path


def affcli(capsys, *args: str) -> tuple[int, str, str]:
    """Run `affcli ARGS` in this process, as main() does; (exit code, stdout, stderr)."""
    rc = run([str(a) for a in args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def refused(capsys, *args: str) -> str:
    """Assert `affcli ARGS` exits 2 with exactly one `affcli: error:` line; returns it."""
    rc, out, err = affcli(capsys, *args)
    assert rc == 2 and out == "" and err.count("\n") == 1 and err.startswith("affcli: error: "), (rc, out, err)
    return err


def by_seed(path: Path) -> dict[int, tuple]:
    """Row content keyed by the row's seed, with codes turned into names (comparable across tables)."""
    ro = load_rollouts(path)
    names = [o["name"] for o in ro.manifest["objects"]]
    seeds = DatasetStore.open(path).read("seed")
    return {int(s): (ro.agents[ro.agent[r]], names[ro.object[r]], int(ro.outcome[r]), ro.effect[r].tobytes(),
                     ro.depth[r].tobytes(), ro.joints[ro.agents[ro.agent[r]]][r].tobytes()) for r, s in enumerate(seeds)}


@pytest.fixture(scope="module")
def toy(tmp_path_factory) -> Path:
    return build(tmp_path_factory.mktemp("tools") / "toy.zarr")


def test_filter_then_merge_is_the_original(toy: Path, tmp_path: Path, capsys) -> None:
    a, b, merged = tmp_path / "a.zarr", tmp_path / "b.zarr", tmp_path / "m.zarr"
    assert affcli(capsys, "dataset", "filter", toy, "--objects", "box", "--agents", "ur10", "--out", a)[0] == 0
    assert affcli(capsys, "dataset", "filter", toy, "--objects", "ball", "--objects", "cyl", "--out", b)[0] == 0
    c = tmp_path / "c.zarr"  # box rows of baxter: the third part
    assert affcli(capsys, "dataset", "filter", toy, "--objects", "box", "--agents", "baxter", "--out", c)[0] == 0
    ma = DatasetStore.open(a).manifest
    assert [o["name"] for o in ma["objects"]] == ["box"] and list(ma["agents"]) == ["ur10"]
    assert "joints/baxter" not in ma["arrays"] and ma["config"]["agents"] == ["ur10"]
    rc, out, _ = affcli(capsys, "dataset", "merge", a, b, c, "--out", merged)
    assert rc == 0 and out.strip() == f"{merged}: 24 rollouts from 3 stores"
    assert by_seed(merged) == by_seed(toy)  # every rollout, remapped codes and padded joints included
    m, original = DatasetStore.open(merged).manifest, DatasetStore.open(toy).manifest
    assert [o["name"] for o in m["objects"]] == ["box", "ball", "cyl"] and list(m["agents"]) == ["ur10", "baxter"]
    for name in ("effect", "depth", "joints/ur10", "joints/baxter"):  # the stats are the merged rows' own
        np.testing.assert_allclose(m["stats"][name]["mean"], original["stats"][name]["mean"], rtol=1e-6)
    sources = m["derivation"]["sources"]
    assert [s["n"] for s in sources] == [4, 16, 4] and sources[1]["derivation"]["operation"] == "filter"
    assert sources[0]["config_hash"] == ma["config_hash"]
    info = json.loads(affcli(capsys, "dataset", "info", merged, "--json")[1])
    assert info["derivation"]["operation"] == "merge" and info["schema_version"] == 2
    assert "derived   merge of" in affcli(capsys, "dataset", "info", merged)[1]
    assert affcli(capsys, "dataset", "validate", merged)[0] == 0


def test_row_lists_read_back() -> None:
    rows = np.array([0, 1, 2, 5, 7, 8, 3])
    assert rows_text(rows) == "0:3,5,7:9,3" and (parse_rows(rows_text(rows), 10) == rows).all()
    assert parse_rows("8:", 10).tolist() == [8, 9]
    for bad in ("", "1,,2", "a", "3:2", "9:11"):
        with pytest.raises(InputError):
            parse_rows(bad, 10)


def test_filter_by_outcome_and_rows(toy: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "f.zarr"
    rc, text, _ = affcli(capsys, "dataset", "filter", toy, "--outcome", "fell", "--rollouts", "0:12,13", "--out", out)
    assert rc == 0 and text.strip() == f"{out}: 6 rollouts"  # rows 6..11 fell; row 13 is moved
    assert DatasetStore.open(out).manifest["derivation"]["sources"][0]["rows"] == "6:12"
    assert "no rollout" in refused(capsys, "dataset", "filter", toy, "--rollouts", "12:18", "--outcome", "fell", "--out", tmp_path / "x")
    assert "unknown outcome" in refused(capsys, "dataset", "filter", toy, "--outcome", "flew", "--out", tmp_path / "x")
    assert "unknown object" in refused(capsys, "dataset", "filter", toy, "--objects", "cone", "--out", tmp_path / "x")
    assert "--rollouts" in refused(capsys, "dataset", "filter", toy, "--rollouts", "0:99", "--out", tmp_path / "x")
    before = (out / "zarr.json").read_bytes()
    assert "already exists" in refused(capsys, "dataset", "filter", toy, "--out", out)
    assert "one of the input" in refused(capsys, "dataset", "filter", toy, "--out", toy, "--overwrite")
    assert "one of the input" in refused(capsys, "dataset", "filter", toy, "--out", toy / "rollouts" / "x")
    assert (out / "zarr.json").read_bytes() == before and not (tmp_path / "x").exists()
    assert affcli(capsys, "dataset", "filter", toy, "--out", out, "--overwrite")[0] == 0
    assert DatasetStore.open(out).committed == 24 and sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]


def test_an_interrupted_write_leaves_nothing(toy: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    out = tmp_path / "f.zarr"
    assert affcli(capsys, "dataset", "filter", toy, "--outcome", "fell", "--out", out)[0] == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def interrupted(self, stats=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(DatasetStore, "finalize", interrupted)  # Ctrl-C after every row is copied
    assert affcli(capsys, "dataset", "filter", toy, "--out", out, "--overwrite")[0] == 130
    assert affcli(capsys, "dataset", "filter", toy, "--out", tmp_path / "new.zarr")[0] == 130
    # the old output is intact, the new one was never created, no temporary store is left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.zarr"]
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_merge_refuses_duplicates_and_mismatches(toy: Path, tmp_path: Path, capsys) -> None:
    again = build(tmp_path / "again.zarr")  # the same seed: the same 24 rollouts
    out = tmp_path / "m.zarr"
    assert "24 rollouts occur twice" in refused(capsys, "dataset", "merge", toy, again, "--out", out)
    rc, text, _ = affcli(capsys, "dataset", "merge", toy, again, "--out", out, "--dedupe")
    assert rc == 0 and text.strip() == f"{out}: 24 rollouts from 2 stores (24 duplicates dropped)"
    other_seed = build(tmp_path / "s1.zarr", seed=1)
    assert affcli(capsys, "dataset", "merge", toy, other_seed, "--out", out, "--overwrite")[0] == 0
    assert DatasetStore.open(out).manifest["seed"] == [0, 1] and DatasetStore.open(out).committed == 48
    assert "manifest T differs" in refused(capsys, "dataset", "merge", toy, build(tmp_path / "t.zarr", T=5), "--out", tmp_path / "x")
    assert "config differs in noise" in refused(capsys, "dataset", "merge", toy, build(tmp_path / "n.zarr", noise=0.5), "--out", tmp_path / "x")
    assert not (tmp_path / "x").exists()
    # per-agent settings ([agent_params.NAME]): stores may bring other agents' own; the merge holds
    # them all, and one agent with two settings is refused
    a = build(tmp_path / "pa.zarr", agent_params={"ur10": {"h": 1.0}})
    b = build(tmp_path / "pb.zarr", seed=1, agent_params={"baxter": {"h": 2.0}})
    assert affcli(capsys, "dataset", "merge", a, b, "--out", tmp_path / "pab.zarr")[0] == 0
    assert DatasetStore.open(tmp_path / "pab.zarr").manifest["config"]["agent_params"] == {"ur10": {"h": 1.0}, "baxter": {"h": 2.0}}
    clash = build(tmp_path / "pc.zarr", seed=2, agent_params={"ur10": {"h": 5.0}})
    assert "[agent_params.ur10] differs" in refused(capsys, "dataset", "merge", a, clash, "--out", tmp_path / "x")


def test_split_by_object_and_by_row(toy: Path, tmp_path: Path, capsys) -> None:
    obj = tmp_path / "obj.zarr"
    rc, text, _ = affcli(capsys, "dataset", "split", toy, "--by", "object", "--test", "ball", "--out", obj)
    assert rc == 0 and text.strip() == f"{obj}: 24 rollouts, 16 train, 8 test"
    ro = load_rollouts(obj)
    assert [o["split"] for o in ro.manifest["objects"]] == ["train", "test", "train"]
    assert [o["split"] for o in ro.manifest["config"]["objects"]] == ["train", "test", "train"]
    train = source_tuples(DataSource(str(obj), rows="train"), {})  # what the trainer reads
    assert sorted({k["object"] for k in train.keys}) == [0, 2]

    row = tmp_path / "row.zarr"
    assert affcli(capsys, "dataset", "split", toy, "--by", "row", "--test-fraction", "0.34", "--seed", "3", "--out", row)[0] == 0
    ro = load_rollouts(row)
    test = ~ro.train_mask()
    assert all(o["split"] == "train" for o in ro.manifest["objects"]) and 0 < test.sum() < ro.n
    for obj_code in range(3):  # an affordance tuple (object, outcome) is on one side only
        for outcome in range(2):
            rows = (ro.object == obj_code) & (ro.outcome == outcome)
            assert len(set(test[rows])) == 1
    assert DatasetStore.open(row).manifest["derivation"]["options"]["test_groups"] == 2  # round(0.34 * 6)
    same = tmp_path / "same.zarr"
    affcli(capsys, "dataset", "split", toy, "--by", "row", "--test-fraction", "0.34", "--seed", "3", "--out", same)
    assert (load_rollouts(same).extras["split"] == ro.extras["split"]).all()  # the seed decides
    loose = tmp_path / "loose.zarr"
    affcli(capsys, "dataset", "split", toy, "--by", "row", "--test-fraction", "0.25", "--split-tuples", "--out", loose)
    assert (~load_rollouts(loose).train_mask()).sum() == 6
    assert "--test-fraction" in refused(capsys, "dataset", "split", toy, "--by", "row", "--test", "box", "--out", tmp_path / "x")
    assert "every object" in refused(capsys, "dataset", "split", toy, "--by", "object", "--test", "box", "--test", "ball",
                                     "--test", "cyl", "--out", tmp_path / "x")


def _as_version_1(path: Path) -> None:
    """Make the store look as one written before schema_version: no key, no tuple_by/action_channel."""
    meta = path / "zarr.json"
    root = json.loads(meta.read_text())
    for key in ("schema_version", "tuple_by", "action_channel"):
        root["attributes"]["affcli"].pop(key)
    meta.write_text(json.dumps(root))


def test_schema_versions_and_migrate(toy: Path, tmp_path: Path, capsys) -> None:
    old = build(tmp_path / "old.zarr")
    _as_version_1(old)
    before = (old / "zarr.json").read_bytes()
    assert json.loads(affcli(capsys, "dataset", "info", old, "--json")[1])["schema_version"] == 1  # still read
    copy = tmp_path / "copy.zarr"
    rc, text, _ = affcli(capsys, "dataset", "migrate", old, "--out", copy)
    assert rc == 0 and text.strip() == f"{copy}: schema version 1 -> 2"
    assert (old / "zarr.json").read_bytes() == before  # --out leaves the original as it was
    m = DatasetStore.open(copy).manifest
    assert (m["schema_version"], m["tuple_by"], m["action_channel"]) == (2, ["object", "outcome"], "measured")
    assert by_seed(copy) == by_seed(old)
    assert affcli(capsys, "dataset", "migrate", old)[1].strip() == f"{old}: schema version 1 -> 2"
    assert DatasetStore.open(old).manifest["schema_version"] == 2
    assert "nothing to do" in affcli(capsys, "dataset", "migrate", old)[1]

    meta = old / "zarr.json"
    root = json.loads(meta.read_text())
    root["attributes"]["affcli"]["schema_version"] = 3
    meta.write_text(json.dumps(root))
    for command in ("info", "validate", "migrate"):
        err = refused(capsys, "dataset", command, old)
        assert "written by a newer affcli (manifest schema_version 3" in err and "reads versions 1..2" in err
    assert "newer affcli" in refused(capsys, "dataset", "merge", toy, old, "--out", tmp_path / "x")


def test_show_many_rollouts(toy: Path, tmp_path: Path, capsys) -> None:
    sheet = tmp_path / "sheet.png"
    rc, text, _ = affcli(capsys, "dataset", "show", toy, "--rollouts", "0:12", "--out", sheet)
    assert rc == 0 and text.split() == [str(sheet), str(tmp_path / "sheet-effects.png")]
    for path in text.split():
        assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, text, _ = affcli(capsys, "dataset", "show", toy, "--per-outcome", "2", "--out", tmp_path)
    assert rc == 0 and text.split()[0] == str(tmp_path / "toy-rollouts.png")
    assert "one of --rollout" in refused(capsys, "dataset", "show", toy, "--rollout", "1", "--rollouts", "0:3")


@pytest.mark.heavy
def test_real_collection_filter_merge_split(small_insert: Path, tmp_path: Path, capsys) -> None:
    """The real `insert` collection: objects apart and back together, then a split the trainer reads."""
    m = DatasetStore.open(small_insert).manifest
    names = [o["name"] for o in m["objects"]]
    low, high = tmp_path / "low.zarr", tmp_path / "high.zarr"
    for part, out in ((names[5:], high), (names[:5], low)):
        options = [x for name in part for x in ("--objects", name)]
        assert affcli(capsys, "dataset", "filter", small_insert, *options, "--out", out)[0] == 0
    merged = tmp_path / "merged.zarr"
    assert affcli(capsys, "dataset", "merge", high, low, "--out", merged)[0] == 0
    assert by_seed(merged) == by_seed(small_insert)
    assert [o["name"] for o in DatasetStore.open(merged).manifest["config"]["objects"]] == names[5:] + names[:5]
    split = tmp_path / "split.zarr"
    assert affcli(capsys, "dataset", "split", merged, "--by", "object", "--test", names[0], "--out", split)[0] == 0
    test = source_tuples(DataSource(str(split), rows="test"), {})
    assert {DatasetStore.open(split).manifest["objects"][k["object"]]["name"] for k in test.keys} == {names[0]}
    assert affcli(capsys, "dataset", "validate", split)[0] == 0
