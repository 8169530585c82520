"""`affcli dataset import` (affcli/recordings.py) and the depth-safe camera-image method
(affcli/data/depth_image.py) it shares with `affcli query --object-crop ...`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from affcli.cli import app as root
from affcli.data.depth_image import DepthMethod, cells, centres, prepare, resize
from affcli.data.store import ArraySpec, DatasetStore
from affcli.errors import InputError
from affcli.io import write_image_png

from conftest import REPO, TINY_MODEL, run_cli

T, H, W, N = 12, 16, 16, 6
AGENTS = {"arm": ["j0", "j1", "gripper_closure"], "hand": ["a", "b"]}
TABLE = 0.6  # m from the camera


def affcli(*args: str, capsys) -> tuple[int, list[str]]:
    """Run `affcli ARGS` in this process (the root's error handling included): (rc, stderr lines)."""
    rc = root.run([str(a) for a in args])
    return rc, capsys.readouterr().err.splitlines()


# -- a recordings folder written from a store (the inverse of the import) --------------------------------
def write_recordings(store: DatasetStore, folder: Path, columns: list[str]) -> Path:
    """One episode folder per row: depth.png (mm), effect.csv and AGENT.csv on t = 0..duration (s), meta.json."""
    m = store.manifest
    agents = list(m["agents"])
    for i in range(store.committed):
        t = np.linspace(0.0, float(store.read("duration", [i])[0]), m["T"])
        ep = folder / f"episode_{i:04d}"
        ep.mkdir(parents=True)
        codes = {k: int(store.read(k, [i])[0]) for k in ("agent", "object", "action", "outcome")}
        agent = agents[codes["agent"]]
        json.dump({"object": m["objects"][codes["object"]]["name"], "agent": agent,
                   "action": m["actions"][codes["action"]], "outcome": m["outcomes"][codes["outcome"]]},
                  open(ep / "meta.json", "w"))
        write_image_png(ep / "depth.png", store.read("depth", [i])[0])
        for name, header, values in (("effect", columns, store.read("effect", [i])[0]),
                                     (agent, m["agents"][agent]["joints"], store.read(f"joints/{agent}", [i])[0])):
            lines = [",".join(["t", *header])] + [",".join(repr(float(v)) for v in (tk, *row)) for tk, row in zip(t, values)]
            (ep / f"{name}.csv").write_text("\n".join(lines) + "\n")
    return folder


def scenario_toml(m: dict, name: str, columns: list[str], depth: str = "") -> str:
    """The lab scenario file that describes a store's manifest."""
    v = json.dumps  # a JSON string, number, bool or list of them is TOML too
    out = [f"scenario = {v(name)}", f"T = {m['T']}", f"image_size = {v(m['image_size'])}",
           f"action_channel = {v(m.get('action_channel', 'measured'))}", f"actions = {v(m['actions'])}",
           f"outcomes = {v(m['outcomes'])}", f"tuple_by = {v(m.get('tuple_by', ['object', 'outcome']))}",
           "[effect]", f"name = {v(m['effect']['name'])}", f"units = {v(m['effect']['units'])}", f"columns = {v(columns)}"]
    for a, entry in m["agents"].items():
        out += [f"[agents.{a}]", f"joints = {v(entry['joints'])}"]
    for o in m["objects"]:
        out += ["[[objects]]", f"name = {v(o['name'])}", f"split = {v(o['split'])}"]
        params = {k: x for k, x in o.get("params", {}).items() if not isinstance(x, dict)}
        if params:
            out += ["[objects.params]", *(f"{k} = {v(x)}" for k, x in params.items())]
    return "\n".join(out + [depth]) + "\n"


def lab_store(path: Path) -> DatasetStore:
    """N rows of a box on a table seen from above, two agents, three objects (one held out)."""
    manifest = {
        "scenario": "toy", "config": {}, "seed": 0, "pybullet_version": "-",
        "agents": {a: {"dof": len(j), "joints": j} for a, j in AGENTS.items()},
        "objects": [{"name": "box", "params": {"size": 0.04}, "split": "train"},
                    {"name": "mug", "params": {"family": "cup"}, "split": "train"},
                    {"name": "can", "params": {}, "split": "test"}],
        "actions": ["push", "lift"], "outcomes": ["moved", "still"],
        "effect": {"name": "object_displacement", "units": "m", "dim": 3}, "T": T, "image_size": [H, W],
        "action_channel": "measured",
    }
    arrays = {**{k: ArraySpec((), "int16") for k in ("agent", "action", "object", "outcome")},
              "duration": ArraySpec((), "float32"), "effect": ArraySpec((T, 3), "float32"), "depth": ArraySpec((H, W), "float32"),
              **{f"joints/{a}": ArraySpec((T, len(j)), "float32") for a, j in AGENTS.items()}}
    rng = np.random.default_rng(0)
    agent = np.arange(N) % 2
    depth = np.full((N, H, W), TABLE)
    for i in range(N):
        y, x = rng.integers(2, 8, 2)
        depth[i, y:y + 6, x:x + 5] = TABLE - 0.05 - 0.01 * i
    joints = {a: np.where((agent == k)[:, None, None], rng.normal(size=(N, T, len(j))), 0.0)
              for k, (a, j) in enumerate(AGENTS.items())}
    store = DatasetStore.create(path, manifest, arrays, N)
    store.append({"agent": agent, "action": np.arange(N) // 3, "object": np.arange(N) % 3, "duration": 1.0 + 0.25 * np.arange(N),
                  "outcome": np.arange(N) % 2, "effect": rng.normal(size=(N, T, 3)) * 0.01, "depth": depth,
                  **{f"joints/{a}": v for a, v in joints.items()}})
    store.finalize()
    return store


COLUMNS = ["dx", "dy", "dz"]


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> dict:
    """The store, its recordings folder and scenario file (shared; tests copy what they change)."""
    root_dir = tmp_path_factory.mktemp("lab")
    store = lab_store(root_dir / "source.zarr")
    recs = write_recordings(store, root_dir / "recs", COLUMNS)
    scenario = root_dir / "lab.toml"
    scenario.write_text(scenario_toml(store.manifest, "lab-push", COLUMNS))
    return {"store": store, "recs": recs, "scenario": scenario, "root": root_dir}


def assert_same_rows(a: DatasetStore, b: DatasetStore) -> None:
    """Codes, effect and joints to the float32 bit (t = 0..1 on the store's own grid), depth to the 0.5 mm of a 16-bit PNG."""
    assert b.committed == a.committed
    for name in ("agent", "action", "object", "outcome", "effect", *(f"joints/{x}" for x in a.manifest["agents"])):
        np.testing.assert_array_equal(b.read(name), a.read(name), err_msg=name)
    # the duration: the span of the episode's t column (seconds), the collected one's
    np.testing.assert_allclose(b.read("duration"), a.read("duration"), rtol=1e-6)
    np.testing.assert_allclose(b.read("depth"), a.read("depth"), atol=0.0005 + 1e-6, rtol=0)


# -- the import ------------------------------------------------------------------------------------------
def test_import_round_trips_and_the_store_is_a_valid_dataset(lab, tmp_path, capsys):
    out = tmp_path / "lab.zarr"
    rc, err = affcli("dataset", "import", lab["recs"], "--scenario-file", lab["scenario"], "--out", out, capsys=capsys)
    assert rc == 0, err
    imported = DatasetStore.open(out)
    assert_same_rows(lab["store"], imported)
    m = imported.manifest
    assert m["scenario"] == "lab-push" and m["status"] == "complete" and m["stats"]["depth"]["count"] == N * H * W
    assert m["derivation"]["operation"] == "import"
    source = m["derivation"]["sources"][0]
    assert source["path"] == str(lab["recs"].resolve()) and source["n"] == N and source["episodes"][0] == "episode_0000"
    assert m["agents"]["arm"]["joints"] == AGENTS["arm"] and m["effect"]["dim"] == 3
    assert affcli("dataset", "validate", out, capsys=capsys)[0] == 0
    # an existing store is kept without --overwrite, replaced with it
    rc, err = affcli("dataset", "import", lab["recs"], "-s", lab["scenario"], "--out", out, capsys=capsys)
    assert rc == 2 and len(err) == 1 and "already exists" in err[0]
    assert affcli("dataset", "import", lab["recs"], "-s", lab["scenario"], "-o", out, "--overwrite", capsys=capsys)[0] == 0
    # a store inside the recordings would be read as an episode by the next import
    rc, err = affcli("dataset", "import", lab["recs"], "-s", lab["scenario"], "-o", lab["recs"] / "x.zarr", capsys=capsys)
    assert rc == 2 and len(err) == 1 and "inside the recordings folder" in err[0] and not (lab["recs"] / "x.zarr").exists()


def test_episodes_of_other_lengths_and_rates_are_resampled_on_their_t(lab, tmp_path, capsys):
    """A real recording: seconds, its own rate per logger; the shared span is resampled onto T points."""
    recs = tmp_path / "recs"
    shutil.copytree(lab["recs"], recs)
    ep = recs / "episode_0000"
    t = np.linspace(3.0, 5.0, 41)  # 20 Hz over 2 s, the effect a straight line
    (ep / "effect.csv").write_text("t,dz,dx,dy\n" + "".join(f"{x},{2 * x},{x},{-x}\n" for x in t))  # columns in any order
    t2 = np.linspace(2.5, 6.0, 15)
    (ep / "arm.csv").write_text("t,j0,j1,gripper_closure\n" + "".join(f"{x},{x},0,1\n" for x in t2))
    out = tmp_path / "lab.zarr"
    assert affcli("dataset", "import", recs, "-s", lab["scenario"], "-o", out, capsys=capsys)[0] == 0
    store = DatasetStore.open(out)
    grid = np.linspace(3.0, 5.0, T)  # the span both cover
    np.testing.assert_allclose(store.read("effect", [0])[0], np.stack([grid, -grid, 2 * grid], axis=1), rtol=1e-6)
    np.testing.assert_allclose(store.read("joints/arm", [0])[0][:, 0], grid, rtol=1e-6)


def _set(path: Path, text: str) -> None:
    path.write_text(text)


def _png8(path: Path) -> None:
    import cv2

    cv2.imwrite(str(path), np.full((H, W), 60, np.uint8))


EPISODE = "episode_0003"  # agent hand
CORRUPT = {
    "missing depth": (lambda ep: (ep / "depth.png").unlink(), "lacks depth.png"),
    "missing joints": (lambda ep: (ep / "hand.csv").unlink(), "lacks hand.csv"),
    "wrong columns": (lambda ep: _set(ep / "effect.csv", "t,dx,dy,dq\n0,0,0,0\n1,1,1,1\n"), "missing dz"),
    "no t column": (lambda ep: _set(ep / "hand.csv", "a,b\n0,0\n1,1\n"), "'t' column"),
    "t not increasing": (lambda ep: _set(ep / "hand.csv", "t,a,b\n0,0,0\n0.5,1,1\n0.4,1,1\n1,2,2\n"), "t does not increase at line 4"),
    "NaN": (lambda ep: _set(ep / "hand.csv", "t,a,b\n0,0,0\n1,nan,1\n"), "line 3, column a"),
    "one sample": (lambda ep: _set(ep / "hand.csv", "t,a,b\n0,0,0\n"), "at least 2"),
    "no shared time": (lambda ep: _set(ep / "hand.csv", "t,a,b\n5,0,0\n6,1,1\n"), "share no stretch of time"),
    "8-bit depth": (lambda ep: _png8(ep / "depth.png"), "16-bit"),
    "unknown object": (lambda ep: _set(ep / "meta.json", '{"object": "vase", "agent": "hand", "action": "push", "outcome": "moved"}'),
                       "unknown object 'vase'"),
    "unknown agent": (lambda ep: _set(ep / "meta.json", '{"object": "box", "agent": "r2d2", "action": "push", "outcome": "moved"}'),
                      "unknown agent 'r2d2'"),
    "meta not JSON": (lambda ep: _set(ep / "meta.json", "object: box"), "not valid JSON"),
    "meta key typo": (lambda ep: _set(ep / "meta.json", '{"obj": "box", "agent": "hand", "action": "push", "outcome": "moved"}'),
                      "lacks object; unknown obj"),
    "another agent's file": (lambda ep: shutil.copy(ep.parent / "episode_0000" / "arm.csv", ep / "arm.csv"), "holds arm.csv"),
}


@pytest.mark.parametrize("case", list(CORRUPT))
def test_a_corrupt_episode_is_one_message_and_nothing_is_written(lab, tmp_path, capsys, case):
    recs = tmp_path / "recs"
    shutil.copytree(lab["recs"], recs)
    corrupt, message = CORRUPT[case]
    corrupt(recs / EPISODE)
    out = tmp_path / "sub" / "lab.zarr"
    rc, err = affcli("dataset", "import", recs, "-s", lab["scenario"], "-o", out, capsys=capsys)
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"affcli: error: episode {EPISODE}: ") and message in err[0], err[0]
    assert not (tmp_path / "sub").exists()  # no store, no lock file, no folder


def test_a_corrupt_import_never_touches_the_store_it_would_replace(lab, tmp_path, capsys):
    out = tmp_path / "lab.zarr"
    shutil.copytree(lab["store"].path, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    recs = tmp_path / "recs"
    shutil.copytree(lab["recs"], recs)
    (recs / EPISODE / "effect.csv").unlink()
    rc, err = affcli("dataset", "import", recs, "-s", lab["scenario"], "-o", out, "--overwrite", capsys=capsys)
    assert rc == 2 and len(err) == 1 and "lacks effect.csv" in err[0]
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("edit, message", [
    (('scenario = "lab-push"', 'scenario = "grasp"'), "simulated scenarios"),
    (("[agents.hand]", "[agents.effect]"), "[agents.effect] must be named"),
    (("\n[effect]", '\nbanana = 1\n[effect]'), "unknown key 'banana'"),
    (("", '[depth]\nresize = "bilinear"'), "resize must be one of nearest, minpool"),
    (("", '[depth]\ncrop = "object"\nwindow = [20, 30]'), "another aspect ratio"),
    (("T = 12", "T = 3"), "T must be >= 10"),
])
def test_a_bad_scenario_file_is_one_message(lab, tmp_path, capsys, edit, message):
    scenario = tmp_path / "s.toml"
    text = lab["scenario"].read_text()
    scenario.write_text(text.replace(*edit) if edit[0] else text + edit[1] + "\n")
    out = tmp_path / "lab.zarr"
    rc, err = affcli("dataset", "import", lab["recs"], "-s", scenario, "-o", out, capsys=capsys)
    assert rc == 2 and len(err) == 1 and message in err[0] and "s.toml" in err[0], err
    assert not out.exists()


# -- the depth method ------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape, size", [((64, 64), (16, 16)), ((50, 70), (7, 9)), ((5, 6), (16, 13)), ((16, 16), (16, 16))])
def test_nearest_takes_a_pixel_of_its_window_and_minpool_the_window_minimum(shape, size):
    image = np.random.default_rng(1).random(shape)
    near, low = resize(image, size, "nearest"), resize(image, size, "minpool")
    rows, cols = cells(shape[0], size[0]), cells(shape[1], size[1])
    for i, (r0, r1) in enumerate(rows):
        for j, (c0, c1) in enumerate(cols):
            window = image[r0:r1, c0:c1]  # the input pixels output pixel (i, j) touches
            assert near[i, j] in window
            assert low[i, j] == window.min()
    assert ((centres(shape[0], size[0]) >= [lo for lo, _ in rows]) & (centres(shape[0], size[0]) < [hi for _, hi in rows])).all()
    if shape == size:  # the model's own size: both are the identity
        np.testing.assert_array_equal(near, image)
        np.testing.assert_array_equal(low, image)


def test_a_camera_image_is_cropped_around_the_object_and_its_holes_filled():
    small = np.full((16, 16), TABLE)
    small[5:11, 6:10] = 0.55  # the object
    big = np.kron(small, np.ones((3, 3)))  # the same scene at 3x the resolution: 48x48
    camera = np.full((120, 160), TABLE)  # a wider view with the scene off centre
    camera[50:98, 90:138] = big
    camera[0:5, :] = 0.0  # no reading
    camera[70, 110] = 0.0  # a hole in the object: the background fills it, minpool keeps the object's depth
    got = prepare(camera, (16, 16), DepthMethod("object", (48, 48), "minpool"))
    np.testing.assert_array_equal(got, small.astype(np.float32))
    # a window of another aspect ratio would stretch the object; a box past the image does not exist
    with pytest.raises(InputError, match="aspect ratio"):
        prepare(camera, (16, 16), DepthMethod("object", (48, 60)))
    with pytest.raises(InputError, match="reaches past"):
        prepare(camera, (16, 16), DepthMethod((100, 0, 220, 120)))
    # a flat table has no object to find
    with pytest.raises(InputError, match="no object found"):
        prepare(np.full((40, 40), TABLE), (16, 16), DepthMethod("object", (32, 32)))
    # center: the largest centred square of a 4:3 image
    wide = np.tile(np.arange(8.0) + 1, (6, 1))  # (6, 8)
    np.testing.assert_array_equal(prepare(wide, (3, 3), DepthMethod()), wide[:, 1:7][[1, 3, 5]][:, [1, 3, 5]])


def test_query_camera_options_are_checked_before_anything_is_loaded(tmp_path, capsys):
    assert DepthMethod.from_options(None, None, None, None, None) is None  # no option: --object as before
    assert DepthMethod.from_options("object", "96x96", "minpool", None, 0.0001) == DepthMethod("object", (96, 96), "minpool", 0.01, 0.0001)
    assert DepthMethod.from_options("1,2,33,34", None, None, None, None).crop == (1, 2, 33, 34)
    for flags, message in ((["--object-crop", "1,2"], "--object-crop expects"), (["--object-window", "9by9"], "--object-window expects"),
                           (["--object-window", "9x9"], "needs crop = object"), (["--object-resize", "bilinear"], "nearest, minpool"),
                           (["--depth-scale", "0"], "scale must be")):
        rc, err = affcli("query", "-c", tmp_path / "no-such-run", "--object", tmp_path / "cam.png", *flags, "--want", "effect",
                         capsys=capsys)
        assert rc == 2 and len(err) == 1 and message in err[0], (flags, err)


# -- a real collection imported, trained on and queried with a camera image -------------------------------
@pytest.mark.heavy
def test_a_collected_store_round_trips_trains_and_answers_a_camera_query(small_insert, tmp_path, capsys):
    source = DatasetStore.open(small_insert)
    m = source.manifest
    columns = [f"e{k}" for k in range(m["effect"]["dim"])]
    recs = write_recordings(source, tmp_path / "recs", columns)
    scenario = tmp_path / "lab.toml"
    scenario.write_text(scenario_toml(m, "lab-insert", columns))
    out = tmp_path / "lab.zarr"
    rc, err = affcli("dataset", "import", recs, "-s", scenario, "-o", out, capsys=capsys)
    assert rc == 0, err
    assert_same_rows(source, DatasetStore.open(out))

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_MODEL + "[train]\nsteps = 4\nbatch_size = 4\neval_every = 4\ncheckpoint_every = 4\nlatents_every = 0\nthreads = 1\n")
    run_cli("train", str(out), "--out", str(tmp_path / "run"), "--config", str(cfg), "-q", check_rc=0)

    # the camera sees the first rollout's scene at twice the resolution, off centre, in a wider view
    depth = source.read("depth", [0])[0]
    Hs, Ws = depth.shape
    camera = np.full((3 * Hs, 4 * Ws), float(depth.max()))
    camera[10:10 + 2 * Hs, 30:30 + 2 * Ws] = np.kron(depth, np.ones((2, 2)))
    write_image_png(tmp_path / "cam.png", camera)
    proc = run_cli("query", "-c", str(tmp_path / "run"), "--object", str(tmp_path / "cam.png"), "--object-crop",
                   f"30,10,{30 + 2 * Ws},{10 + 2 * Hs}", "--object-resize", "minpool", "--want", "effect",
                   "--out", str(tmp_path / "q"), "--json", check_rc=0)
    assert json.loads(proc.stdout)["outputs"]["effect"]["shape"] == [m["T"], m["effect"]["dim"]]
    # the same image without the camera options is refused, as before
    proc = run_cli("query", "-c", str(tmp_path / "run"), "--object", str(tmp_path / "cam.png"), "--want", "effect", check_rc=2)
    assert "the model expects" in proc.stderr


EXAMPLE = REPO / "examples" / "recordings" / "insert-lab"


def test_the_shipped_example_imports_and_a_bad_episode_is_skipped_only_when_asked(tmp_path, capsys):
    """examples/recordings/insert-lab (six episodes of a real insert collection written as a lab's
    recordings, with its camera): imported whole; a broken episode refuses the folder, or with
    --skip-bad is left out, named on stderr and in the manifest."""
    out = tmp_path / "lab.zarr"
    rc, err = affcli("dataset", "import", EXAMPLE / "episodes", "-s", EXAMPLE / "scenario.toml", "-o", out, capsys=capsys)
    assert rc == 0, err
    store = DatasetStore.open(out)
    assert store.committed == 6 and store.manifest["camera"]["width"] == 64
    assert {store.manifest["outcomes"][k] for k in store.read("outcome")} == {"inserted", "not_inserted"}
    np.testing.assert_allclose(store.read("duration"), 2.3, rtol=1e-6)  # its t columns run 0..2.3 s, as the collection did

    bad = tmp_path / "episodes"
    shutil.copytree(EXAMPLE / "episodes", bad)
    (bad / "episode_02" / "effect.csv").write_text("t,fx\n0,1\n1,2\n")
    args = ("dataset", "import", bad, "-s", EXAMPLE / "scenario.toml", "-o", tmp_path / "bad.zarr")
    rc, err = affcli(*args, capsys=capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith("affcli: error: episode episode_02: effect.csv")
    assert not (tmp_path / "bad.zarr").exists()
    rc, err = affcli(*args, "--skip-bad", capsys=capsys)
    assert rc == 0 and err == [next(e for e in err if e.startswith("affcli: skipped episode episode_02: effect.csv"))]
    skipped = DatasetStore.open(tmp_path / "bad.zarr").manifest["derivation"]["sources"][0]
    assert skipped["n"] == 5 and [s["episode"] for s in skipped["skipped"]] == ["episode_02"]
