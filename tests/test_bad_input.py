"""A table-driven corpus of bad input, across every subcommand, run in-process.

The project's promise (README, "Bad input"): bad input, usage errors included, gets exactly one
`affcli: error: ...` line on stderr and exit code 2, with no traceback; nothing is half-written,
nothing already stored is changed, and nothing is deleted that the tool did not create.

Every case below runs `affcli.cli.app.run(argv)` in a fresh folder of its own (also the working
directory, so that default output paths land there), with small real fixtures built once per session
(an `insert` store and a tiny trained run, a `move --demos` store, a one-object `move` store with a
tiny trained run, and the query inputs `dataset export` writes). Each case checks:
  * rc == 2, exactly one non-empty stderr line, starting with `affcli: error:`, no "Traceback";
    no exception escapes `run()` (a Python warning shown to the user counts as a stderr line);
  * the fixtures and the case's own folder are unchanged, byte for byte and path for path (so any
    output, partial file, lock file or temporary left behind is a failure), and the outputs the case
    names do not exist afterwards.
A case whose bad input would be accepted is built so that the work it then starts stays small
(tiny configs, one object, a few steps), and a 60 s alarm stops a case that runs away.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from affcli.cli.app import run

from conftest import DELETE, TINY_MODEL, set_path

os.environ.setdefault("OMP_NUM_THREADS", "1")

CASE_SECONDS = 60  # a bad-input case must fail fast; one that runs longer started real work

TINY = TINY_MODEL + """\
[train]
steps = 20
batch_size = 8
eval_every = 20
checkpoint_every = 20
latents_every = 0
threads = 1
"""
TINY_STEPS2 = TINY.replace("steps = 20", "steps = 2")  # what a bad train config also holds: small if accepted

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "affcli" / "sim" / "scenarios"


# -- fixtures -----------------------------------------------------------------------------------------
@dataclass
class Fixtures:
    root: Path  # everything below lives here; snapshotted around every case
    store: Path  # insert, -k 1 (10 rollouts, 1 agent)
    run: Path  # tiny blended CNMP trained on `store`
    exp: Path  # `dataset export store --rollout 0`: object.png/.npy, effect.npy, effect_final.npz, ur10.npy
    demos: Path  # `collect move --demos -k 1`
    move: Path  # `collect move -k 1 --objects cube`
    moverun: Path  # tiny run trained on `move`
    tiny: Path  # the tiny training TOML


def _ok(argv: list[str]) -> None:
    rc = run(argv)
    assert rc == 0, f"fixture command failed (rc={rc}): affcli {' '.join(argv)}"


@pytest.fixture(scope="session")
def fx(tmp_path_factory) -> Fixtures:
    root = tmp_path_factory.mktemp("bad_input_fixtures")
    f = Fixtures(root, root / "insert.zarr", root / "insert-run", root / "export", root / "move-demos.zarr",
                 root / "move.zarr", root / "move-run", root / "tiny.toml")
    f.tiny.write_text(TINY)
    _ok(["collect", "insert", "-k", "1", "-j", "1", "--out", str(f.store), "-q"])
    _ok(["train", str(f.store), "--out", str(f.run), "--config", str(f.tiny), "-q"])
    _ok(["dataset", "export", str(f.store), "--rollout", "0", "--out", str(f.exp)])
    _ok(["collect", "move", "--demos", "-k", "1", "-j", "1", "--out", str(f.demos), "-q"])
    _ok(["collect", "move", "-k", "1", "-j", "1", "--objects", "cube", "--out", str(f.move), "-q"])
    _ok(["train", str(f.move), "--out", str(f.moverun), "--config", str(f.tiny), "-q"])
    return f


@dataclass
class Ctx:
    fx: Fixtures
    d: Path  # the case's own folder (and working directory)


# -- argv building blocks: a str stays, a callable gets the Ctx and returns a str/Path or a list -----
Arg = Any


def build(c: Ctx, items: list[Arg]) -> list[str]:
    out: list[str] = []
    for item in items:
        value = item(c) if callable(item) else item
        if isinstance(value, (list, tuple)):
            out += build(c, list(value))
        else:
            out.append(str(value))
    return out


def fxp(name: str, *sub: str) -> Callable[[Ctx], str]:
    """A fixture path (store, run, exp, demos, move, moverun, tiny), optionally a file inside it."""
    return lambda c: str(Path(getattr(c.fx, name), *sub))


STORE, RUN, DEMOS, MOVE, MOVERUN, TINY_TOML = (fxp(n) for n in ("store", "run", "demos", "move", "moverun", "tiny"))
OBJ_PNG, OBJ_NPY, EFF_NPY, EFF_NPZ, UR10_NPY = (fxp("exp", n) for n in
                                                ("object.png", "object.npy", "effect.npy", "effect_final.npz", "ur10.npy"))


def P(name: str) -> Callable[[Ctx], str]:
    """A path in the case folder, not created."""
    return lambda c: str(c.d / name)


def raw(name: str, data: bytes | str) -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        p = c.d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data.encode() if isinstance(data, str) else data)
        return str(p)
    return make


def npy(name: str, make_array: Callable[[], np.ndarray], allow_pickle: bool = False) -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        p = c.d / name
        np.save(p, make_array(), allow_pickle=allow_pickle)
        return str(p)
    return make


def npz(name: str, **arrays: Callable[[], np.ndarray]) -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        p = c.d / name
        np.savez(p, **{k: v() for k, v in arrays.items()})
        return str(p)
    return make


def npy_header(name: str, shape: tuple, descr: str = "<f8", payload: int = 64) -> Callable[[Ctx], str]:
    """A .npy whose header claims `shape` but holds only `payload` bytes of data."""
    def make(c: Ctx) -> str:
        p = c.d / name
        with open(p, "wb") as f:
            np.lib.format.write_array_header_1_0(f, {"descr": descr, "fortran_order": False, "shape": shape})
            f.write(b"\0" * payload)
        return str(p)
    return make


def memmap_npy(name: str, shape: tuple, dtype=np.float32) -> Callable[[Ctx], str]:
    """A real (sparse, zero) .npy of `shape`, written without allocating it."""
    def make(c: Ctx) -> str:
        p = c.d / name
        m = np.lib.format.open_memmap(p, mode="w+", dtype=dtype, shape=shape)
        del m
        return str(p)
    return make


def sparse(name: str, size: int, head: bytes = b"") -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        p = c.d / name
        with open(p, "wb") as f:
            f.write(head)
            f.truncate(size)
        return str(p)
    return make


def png(name: str, make_array: Callable[[], np.ndarray]) -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        import cv2

        p = c.d / name
        assert cv2.imwrite(str(p), make_array())
        return str(p)
    return make


def folder(name: str, files: dict[str, str] | None = None) -> Callable[[Ctx], str]:
    """A folder of the user's (not a store, not a run), with some files in it."""
    def make(c: Ctx) -> str:
        p = c.d / name
        p.mkdir(parents=True, exist_ok=True)
        for rel, text in (files if files is not None else {"notes.txt": "my notes\n", "sub/data.csv": "a,b\n1,2\n"}).items():
            (p / rel).parent.mkdir(parents=True, exist_ok=True)
            (p / rel).write_text(text)
        return str(p)
    return make


USER_DIR = folder("mine")  # the user's own folder with files
USER_FILE = raw("file.txt", "a user's file\n")
UNDER_FILE = lambda c: USER_FILE(c) + "/sub"  # noqa: E731  a path below a regular file


def toml(name: str, text: str) -> Callable[[Ctx], str]:
    return raw(name, text)


def copy(what: str, name: str, mutate: Callable[[Path], None] | None = None) -> Callable[[Ctx], str]:
    """A copy of a fixture (store or run) in the case folder, optionally damaged by `mutate`."""
    def make(c: Ctx) -> str:
        p = c.d / name
        if not p.exists():
            shutil.copytree(getattr(c.fx, what), p)
            if mutate is not None:
                mutate(p)
        return str(p)
    return make


# -- damage to copies of stores and checkpoints -----------------------------------------------------
def _write(rel: str, data: bytes | str) -> Callable[[Path], None]:
    def m(p: Path) -> None:
        target = p / rel
        assert target.exists() or target.parent.is_dir(), target
        target.write_bytes(data.encode() if isinstance(data, str) else data)
    return m


def _delete(rel: str) -> Callable[[Path], None]:
    def m(p: Path) -> None:
        target = p / rel
        assert target.exists(), target
        shutil.rmtree(target) if target.is_dir() else target.unlink()
    return m


def _truncate(rel: str) -> Callable[[Path], None]:
    def m(p: Path) -> None:
        target = p / rel
        data = target.read_bytes()
        target.write_bytes(data[: len(data) // 2])
    return m


def _edit_json(rel: str, edit: Callable[[Any], Any]) -> Callable[[Path], None]:
    def m(p: Path) -> None:
        target = p / rel
        obj = json.loads(target.read_text())
        target.write_text(json.dumps(edit(obj), indent=1))
    return m


CKPT = "ckpt-00000020"  # the fixture runs' only checkpoint (steps = 20)


def _add_user_file(p: Path) -> None:
    """A user's own file inside a store or run folder: --overwrite must not delete it."""
    (p / "my-notes.txt").write_text("the user's notes\n")


def store_copy(name: str, mutate=None):
    return copy("store", name, mutate)


def run_copy(name: str, mutate=None, what: str = "run"):
    return copy(what, name, mutate)


STORE_DAMAGE: dict[str, Callable[[Path], None]] = {
    "zarr_json_not_json": _write("zarr.json", "{this is not json"),
    "zarr_json_list": _write("zarr.json", "[1, 2, 3]"),
    "zarr_json_no_manifest": _write("zarr.json", json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}})),
    "deleted_effect_chunk": _delete("rollouts/effect/c/0/0/0"),
    "deleted_depth_chunk": _delete("rollouts/depth/c/0/0/0"),
    "deleted_joints_chunk": _delete("rollouts/joints/ur10/c/0/0/0"),
    "garbage_depth_chunk": _write("rollouts/depth/c/0/0/0", b"garbage, not a compressed chunk"),
    "deleted_outcome_array": _delete("rollouts/outcome"),
    "manifest_T_text": _edit_json("zarr.json", lambda o: set_path(o, ("attributes", "affcli", "T"), "many")),
}

CKPT_DAMAGE: dict[str, Callable[[Path], None]] = {
    "meta_not_json": _write(f"{CKPT}/meta.json", "{not json"),
    "meta_list": _write(f"{CKPT}/meta.json", "[]"),
    "meta_step_text": _edit_json(f"{CKPT}/meta.json", lambda o: set_path(o, ("step",), "fifty")),
    "meta_no_channels": _edit_json(f"{CKPT}/meta.json", lambda o: set_path(o, ("channels",), DELETE)),
    "meta_channels_garbled": _edit_json(f"{CKPT}/meta.json", lambda o: set_path(o, ("channels", "agents"), "ur10")),
    "meta_model_latent_text": _edit_json(f"{CKPT}/meta.json", lambda o: set_path(o, ("model", "latent"), "big")),
    "meta_other_format": _edit_json(f"{CKPT}/meta.json", lambda o: set_path(o, ("format",), "something-else")),
    "no_model_safetensors": _delete(f"{CKPT}/model.safetensors"),
    "truncated_model_safetensors": _truncate(f"{CKPT}/model.safetensors"),
    "garbage_model_safetensors": _write(f"{CKPT}/model.safetensors", b"\x08\x00\x00\x00\x00\x00\x00\x00{garbage"),
    "empty_run_folder": lambda p: [shutil.rmtree(p), p.mkdir()] and None,
}


def _foreign_weights(p: Path) -> None:
    """The insert run's checkpoint with the move run's weights (other channels, other shapes)."""
    src = p.parent / "_move_run_src"
    shutil.copyfile(src / CKPT / "model.safetensors", p / CKPT / "model.safetensors")


def damaged_run(kind: str, name: str = "ck"):
    if kind == "foreign_weights":
        def make(c: Ctx) -> str:
            shutil.copytree(c.fx.moverun, c.d / "_move_run_src")
            out = run_copy(name, _foreign_weights)(c)
            shutil.rmtree(c.d / "_move_run_src")
            return out
        return make
    return run_copy(name, CKPT_DAMAGE[kind])


def scenario_toml(name: str, old: str, new: str, scenario: str = "insert") -> Callable[[Ctx], str]:
    """The shipped scenario TOML with one edit (the edit must apply)."""
    def make(c: Ctx) -> str:
        text = (SCENARIO_DIR / f"{scenario}.toml").read_text()
        assert old in text, f"{old!r} not in {scenario}.toml"
        p = c.d / name
        p.write_text(text.replace(old, new, 1))
        return str(p)
    return make


def scenario_toml_append(name: str, extra: str, scenario: str = "insert") -> Callable[[Ctx], str]:
    def make(c: Ctx) -> str:
        text = (SCENARIO_DIR / f"{scenario}.toml").read_text()
        # top-level keys must come before the first table: insert them after the `scenario = ...` line
        head, sep, rest = text.partition(f'scenario = "{scenario}"\n')
        assert sep
        p = c.d / name
        p.write_text(head + sep + extra + "\n" + rest)
        return str(p)
    return make


def scenario_toml_table(name: str, table: str, extra: str, scenario: str = "insert") -> Callable[[Ctx], str]:
    """Add a line at the top of [table]."""
    return scenario_toml(name, f"[{table}]\n", f"[{table}]\n{extra}\n", scenario)


def _dataset_gone(meta: dict) -> dict:
    """A run whose training dataset was moved away: every dataset path in its meta points nowhere."""
    gone = "/nonexistent/insert.zarr"
    meta["dataset"]["path"] = gone
    for entry in [*meta.get("sources", []), *meta.get("eval_sets", {}).values()]:
        if isinstance(entry, dict) and "path" in entry:
            entry["path"] = gone
    return meta


def _no_objects(c: Ctx) -> str:
    """The insert TOML without any [[objects]] entry."""
    text = (SCENARIO_DIR / "insert.toml").read_text()
    head = text.split("[[objects]]", 1)[0]
    p = c.d / "s.toml"
    p.write_text(head)
    return str(p)


# -- the cases ----------------------------------------------------------------------------------------
@dataclass
class Case:
    id: str
    argv: list[Arg]
    outputs: tuple[str, ...] = ()  # case-folder paths the case names as outputs: must not exist afterwards


CASES: list[Case] = []


def case(id: str, argv: list[Arg], *outputs: str) -> None:
    CASES.append(Case(id, argv, tuple(outputs)))


# ---- the root command
case("root_bare", [])
case("root_dataset_bare", ["dataset"])
case("root_unknown_command", ["nosuch"])
case("root_unknown_option", ["--nosuch"])
case("root_dataset_unknown_command", ["dataset", "nosuch"])
case("root_typo_command", ["colect", "insert"])

# ---- collect: every case limited so that an accepted one stays small (-k 1, -j 1, one object)
SMALL = ["-k", "1", "-j", "1", "-q", "--objects", "opening_18"]
COUT = ["--out", P("out.zarr")]
case("collect_missing_scenario", ["collect"])
case("collect_unknown_scenario", ["collect", "nosuch", *COUT, "-j", "1", "-q"], "out.zarr")
case("collect_unknown_option", ["collect", "insert", "--bogus", *COUT, *SMALL], "out.zarr")
case("collect_seed_negative", ["collect", "insert", "--seed", "-1", *COUT, *SMALL], "out.zarr")
case("collect_seed_text", ["collect", "insert", "--seed", "abc", *COUT, *SMALL], "out.zarr")
case("collect_seed_too_big", ["collect", "insert", "--seed", str(2**32), *COUT, *SMALL], "out.zarr")
case("collect_workers_zero", ["collect", "insert", "--workers", "0", *COUT, "-k", "1", "-q", "--objects", "opening_18"], "out.zarr")
case("collect_workers_text", ["collect", "insert", "-j", "many", *COUT, "-k", "1", "-q"], "out.zarr")
case("collect_k_zero", ["collect", "insert", "-k", "0", *COUT, "-j", "1", "-q"], "out.zarr")
case("collect_k_negative", ["collect", "insert", "-k", "-5", *COUT, "-j", "1", "-q"], "out.zarr")
case("collect_k_float", ["collect", "insert", "-k", "1.5", *COUT, "-j", "1", "-q"], "out.zarr")
case("collect_unknown_agent", ["collect", "insert", "--agents", "nosuch", *COUT, *SMALL], "out.zarr")
case("collect_unknown_object", ["collect", "insert", "--objects", "nosuch", *COUT, "-k", "1", "-j", "1", "-q"], "out.zarr")
case("collect_directions_on_insert", ["collect", "insert", "--directions", "left", *COUT, *SMALL], "out.zarr")
case("collect_demos_on_insert", ["collect", "insert", "--demos", *COUT, *SMALL], "out.zarr")
case("collect_roll_unknown_direction", ["collect", "roll", "--directions", "sideways", *COUT, "-k", "1", "-j", "1", "-q"], "out.zarr")
case("collect_grasp_unknown_agent", ["collect", "grasp", "--agents", "nosuch", *COUT, "-k", "1", "-j", "1", "-q"], "out.zarr")
case("collect_config_missing", ["collect", "insert", "--config", P("nosuch.toml"), *COUT, *SMALL], "out.zarr")
case("collect_config_is_folder", ["collect", "insert", "--config", folder("conf.toml"), *COUT, *SMALL], "out.zarr")
case("collect_config_not_toml", ["collect", "insert", "--config", toml("s.toml", "scenario = insert [[["), *COUT, *SMALL], "out.zarr")
case("collect_config_binary", ["collect", "insert", "--config", raw("s.toml", b"\xff\xfe\x00\x81binary"), *COUT, *SMALL], "out.zarr")
case("collect_config_other_scenario", ["collect", "insert", "--config", scenario_toml("s.toml", 'scenario = "insert"', 'scenario = "grasp"'), *COUT, *SMALL], "out.zarr")
case("collect_config_rod_side_negative", ["collect", "insert", "--config", scenario_toml("s.toml", "side = 0.030", "side = -0.030"), *COUT, *SMALL], "out.zarr")
case("collect_config_rod_side_text", ["collect", "insert", "--config", scenario_toml("s.toml", "side = 0.030", 'side = "thin"'), *COUT, *SMALL], "out.zarr")
case("collect_config_near_gt_far", ["collect", "insert", "--config", scenario_toml("s.toml", "near = 0.05", "near = 2.0"), *COUT, *SMALL], "out.zarr")
case("collect_config_fov_zero", ["collect", "insert", "--config", scenario_toml("s.toml", "fov_deg = 18.0", "fov_deg = 0.0"), *COUT, *SMALL], "out.zarr")
case("collect_config_unknown_top_key", ["collect", "insert", "--config", scenario_toml_append("s.toml", "bogus_key = 3"), *COUT, *SMALL], "out.zarr")
case("collect_config_unknown_rod_key", ["collect", "insert", "--config", scenario_toml_table("s.toml", "rod", "colour = 3"), *COUT, *SMALL], "out.zarr")
case("collect_config_unknown_table", ["collect", "insert", "--config", scenario_toml_append("s.toml", "[bogus]\nx = 1"), *COUT, *SMALL], "out.zarr")
case("collect_config_T_zero", ["collect", "insert", "--config", scenario_toml("s.toml", "T = 100", "T = 0"), *COUT, *SMALL], "out.zarr")
case("collect_config_T_text", ["collect", "insert", "--config", scenario_toml("s.toml", "T = 100", 'T = "many"'), *COUT, *SMALL], "out.zarr")
case("collect_config_image_size_one", ["collect", "insert", "--config", scenario_toml("s.toml", "image_size = [64, 64]", "image_size = [64]"), *COUT, *SMALL], "out.zarr")
case("collect_config_image_size_negative", ["collect", "insert", "--config", scenario_toml("s.toml", "image_size = [64, 64]", "image_size = [-64, 64]"), *COUT, *SMALL], "out.zarr")
case("collect_config_k_float", ["collect", "insert", "--config", scenario_toml("s.toml", "rollouts_per_object = 10", "rollouts_per_object = 1.5"), *COUT, "-j", "1", "-q", "--objects", "opening_18"], "out.zarr")
case("collect_config_unknown_agent", ["collect", "insert", "--config", scenario_toml("s.toml", 'agents = ["ur10"]', 'agents = ["nosuch"]'), *COUT, *SMALL], "out.zarr")
case("collect_config_no_objects", ["collect", "insert", "--config", lambda c: _no_objects(c), *COUT, "-k", "1", "-j", "1", "-q"], "out.zarr")
case("collect_config_object_bad_split", ["collect", "insert", "--config", scenario_toml("s.toml", 'split = "train"', 'split = "banana"'), *COUT, *SMALL], "out.zarr")
case("collect_config_object_bad_shape", ["collect", "insert", "--config", scenario_toml("s.toml", 'shape = "plate"', 'shape = "blob"'), *COUT, *SMALL], "out.zarr")
case("collect_config_object_negative_opening", ["collect", "insert", "--config", scenario_toml("s.toml", "opening = 0.018", "opening = -0.018"), *COUT, *SMALL], "out.zarr")
case("collect_config_duplicate_object", ["collect", "insert", "--config", scenario_toml("s.toml", 'name = "opening_21"', 'name = "opening_18"'), *COUT, "-k", "1", "-j", "1", "-q"], "out.zarr")
case("collect_config_force_limit_negative", ["collect", "insert", "--config", scenario_toml("s.toml", "force_limit = 25.0", "force_limit = -25.0"), *COUT, *SMALL], "out.zarr")
case("collect_out_is_file", ["collect", "insert", "--out", USER_FILE, *SMALL])
case("collect_out_under_file", ["collect", "insert", "--out", UNDER_FILE, *SMALL])
case("collect_out_user_folder", ["collect", "insert", "--out", USER_DIR, *SMALL])
case("collect_out_user_folder_overwrite", ["collect", "insert", "--out", USER_DIR, "--overwrite", *SMALL])
case("collect_out_user_file_overwrite", ["collect", "insert", "--out", USER_FILE, "--overwrite", *SMALL])
case("collect_out_complete_store", ["collect", "insert", "--out", store_copy("s.zarr"), "-k", "1", "-j", "1", "-q"])
case("collect_out_store_other_seed", ["collect", "insert", "--out", store_copy("s.zarr"), "--seed", "7", "-k", "1", "-j", "1", "-q"])
case("collect_out_store_other_k", ["collect", "insert", "--out", store_copy("s.zarr"), "-k", "2", "-j", "1", "-q"])
case("collect_out_other_scenario_store", ["collect", "insert", "--out", copy("move", "m.zarr"), *SMALL])
case("collect_out_store_with_user_file_overwrite", ["collect", "insert", "--out", store_copy("s.zarr", _add_user_file), "--overwrite", *SMALL])
case("collect_out_corrupt_store", ["collect", "insert", "--out", store_copy("s.zarr", STORE_DAMAGE["zarr_json_not_json"]), "-k", "1", "-j", "1", "-q"])

# ---- dataset info / validate / show / export
for damage in ("zarr_json_not_json", "zarr_json_list", "zarr_json_no_manifest", "deleted_outcome_array", "manifest_T_text"):
    case(f"dataset_info_{damage}", ["dataset", "info", store_copy("s.zarr", STORE_DAMAGE[damage])])
for damage in STORE_DAMAGE:
    case(f"dataset_validate_{damage}", ["dataset", "validate", store_copy("s.zarr", STORE_DAMAGE[damage])])
case("dataset_info_missing_arg", ["dataset", "info"])
case("dataset_info_nosuch", ["dataset", "info", P("nosuch.zarr")])
case("dataset_info_file", ["dataset", "info", USER_FILE])
case("dataset_info_user_folder", ["dataset", "info", USER_DIR])
case("dataset_info_empty_folder", ["dataset", "info", folder("empty.zarr", {})])
case("dataset_info_unknown_option", ["dataset", "info", STORE, "--bogus"])
case("dataset_validate_nosuch", ["dataset", "validate", P("nosuch.zarr")])
case("dataset_validate_file", ["dataset", "validate", USER_FILE])
case("dataset_validate_user_folder", ["dataset", "validate", USER_DIR])
case("dataset_validate_two_args", ["dataset", "validate", STORE, STORE])
case("dataset_show_rollout_999", ["dataset", "show", STORE, "--rollout", "999", "--out", P("fig.png")], "fig.png")
case("dataset_show_rollout_999_default_out", ["dataset", "show", STORE, "--rollout", "999"], "insert-rollout999.png")
case("dataset_show_rollout_negative", ["dataset", "show", STORE, "--rollout", "-1", "--out", P("fig.png")], "fig.png")
case("dataset_show_rollout_text", ["dataset", "show", STORE, "--rollout", "first", "--out", P("fig.png")], "fig.png")
case("dataset_show_out_missing_folder", ["dataset", "show", STORE, "--out", P("nodir/fig.png")], "nodir")
case("dataset_show_out_under_file", ["dataset", "show", STORE, "--out", lambda c: USER_FILE(c) + "/fig.png"])
case("dataset_show_out_unknown_format", ["dataset", "show", STORE, "--out", P("fig.xyz")], "fig.xyz")
case("dataset_show_deleted_depth_chunk", ["dataset", "show", store_copy("s.zarr", STORE_DAMAGE["deleted_depth_chunk"]), "--out", P("fig.png")], "fig.png")
case("dataset_show_nosuch", ["dataset", "show", P("nosuch.zarr"), "--out", P("fig.png")], "fig.png")
case("dataset_export_rollout_999", ["dataset", "export", STORE, "--rollout", "999", "--out", P("ex")], "ex")
case("dataset_export_rollout_negative", ["dataset", "export", STORE, "--rollout", "-1", "--out", P("ex")], "ex")
case("dataset_export_out_is_file", ["dataset", "export", STORE, "--out", USER_FILE])
case("dataset_export_out_under_file", ["dataset", "export", STORE, "--out", UNDER_FILE])
case("dataset_export_missing_out", ["dataset", "export", STORE])
case("dataset_export_nosuch_store", ["dataset", "export", P("nosuch.zarr"), "--out", P("ex")], "ex")
case("dataset_export_deleted_effect_chunk", ["dataset", "export", store_copy("s.zarr", STORE_DAMAGE["deleted_effect_chunk"]), "--out", P("ex")], "ex")
case("dataset_export_garbage_depth_chunk", ["dataset", "export", store_copy("s.zarr", STORE_DAMAGE["garbage_depth_chunk"]), "--out", P("ex")], "ex")

# ---- train: an accepted case stays tiny (the tiny config, or 2 steps)
TOUT = ["--out", P("run")]
TCFG = ["--config", TINY_TOML]


def tcfg(text: str) -> list[Arg]:
    return ["--config", toml("t.toml", text)]


case("train_missing_dataset", ["train"])
case("train_nosuch_dataset", ["train", P("nosuch.zarr"), *TOUT, *TCFG], "run")
case("train_dataset_is_file", ["train", USER_FILE, *TOUT, *TCFG], "run")
case("train_dataset_user_folder", ["train", USER_DIR, *TOUT, *TCFG], "run")
case("train_unknown_option", ["train", STORE, *TOUT, *TCFG, "--bogus"], "run")
case("train_steps_text", ["train", STORE, *TOUT, *TCFG, "--steps", "abc"], "run")
case("train_steps_negative", ["train", STORE, *TOUT, *TCFG, "--steps", "-5"], "run")
case("train_steps_zero", ["train", STORE, *TOUT, *TCFG, "--steps", "0"], "run")
case("train_batch_size_zero", ["train", STORE, *TOUT, *TCFG, "--batch-size", "0"], "run")
case("train_lr_text", ["train", STORE, *TOUT, *TCFG, "--lr", "fast"], "run")
case("train_lr_negative", ["train", STORE, *TOUT, *TCFG, "--lr", "-0.001", "--steps", "2"], "run")
case("train_lr_zero", ["train", STORE, *TOUT, *TCFG, "--lr", "0", "--steps", "2"], "run")
case("train_lr_nan", ["train", STORE, *TOUT, *TCFG, "--lr", "nan", "--steps", "2"], "run")
case("train_lr_too_big", ["train", STORE, *TOUT, *TCFG, "--lr", "5", "--steps", "2"], "run")
case("train_seed_negative", ["train", STORE, *TOUT, *TCFG, "--seed", "-1"], "run")
case("train_unknown_model", ["train", STORE, *TOUT, *TCFG, "--model", "nosuch"], "run")
case("train_unknown_loss", ["train", STORE, *TOUT, *TCFG, "--model", "baseline-concat", "--loss", "nosuch"], "run")
case("train_unknown_object", ["train", STORE, *TOUT, *TCFG, "--objects", "nosuch"], "run")
case("train_val_objects_unknown", ["train", STORE, *TOUT, *TCFG, "--val-objects", "nosuch"], "run")
case("train_val_objects_held_out", ["train", STORE, *TOUT, *TCFG, "--val-objects", "opening_24"], "run")
case("train_val_objects_not_trained", ["train", STORE, *TOUT, *TCFG, "--objects", "opening_18", "--val-objects", "opening_21"], "run")
case("train_val_objects_every_object", ["train", STORE, *TOUT, *TCFG, "--objects", "opening_18", "--val-objects", "opening_18"], "run")
case("train_config_select_unknown", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + 'select = "lowest"\n')], "run")
# an insert store has no executed query to choose by (move's imitation)
case("train_config_select_executed_not_move", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + 'select = "executed"\n')], "run")
case("train_config_val_objects_not_names", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "val_objects = [18]\n")], "run")
case("train_config_missing", ["train", STORE, *TOUT, "--config", P("nosuch.toml")], "run")
case("train_config_is_folder", ["train", STORE, *TOUT, "--config", folder("t.toml")], "run")
case("train_config_not_toml", ["train", STORE, *TOUT, *tcfg("[model\nlatent = ")], "run")
case("train_config_binary", ["train", STORE, *TOUT, "--config", raw("t.toml", b"\xff\xfe\x81\x00")], "run")
case("train_config_latent_text", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("latent = 16", 'latent = "big"'))], "run")
case("train_config_latent_float", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("latent = 16", "latent = 16.5"))], "run")
case("train_config_latent_zero", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("latent = 16", "latent = 0"))], "run")
case("train_config_threads_float", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("threads = 1", "threads = 1.5"))], "run")
case("train_config_threads_negative", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("threads = 1", "threads = -1"))], "run")
case("train_config_steps_bool", ["train", STORE, *TOUT, *tcfg(TINY.replace("steps = 20", "steps = true"))], "run")
case("train_config_unknown_key", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "bogus = 1\n")], "run")
case("train_config_unknown_table", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "[bogus]\nx = 1\n")], "run")
case("train_config_model_not_table", ["train", STORE, *TOUT, *tcfg("model = 3\n[train]\nsteps = 2\nthreads = 1\n")], "run")
case("train_config_conv_two", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[4, 8, 8]", "[4, 8]"))], "run")
case("train_config_conv_negative", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[4, 8, 8]", "[4, 8, -8]"))], "run")
case("train_config_lr_too_big", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "lr = 2.0\n")], "run")
case("train_config_lr_nan", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "lr = nan\n")], "run")
case("train_config_keep_prob_zero", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "keep_prob = 0.0\n")], "run")
case("train_config_speed_targets_above_one", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "speed_targets = 1.5\n")], "run")
case("train_config_ema_one", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "ema = 1.0\n")], "run")
case("train_config_query_share_above_one", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "query_share = 1.5\n")], "run")
case("train_config_query_given_unknown", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + 'query_share = 0.5\nquery_given = ["objekt"]\n')], "run")
case("train_config_query_given_number", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + "query_given = [1]\n")], "run")
case("train_config_device_tpu", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + 'device = "tpu"\n')], "run")
case("train_config_image_target_unknown", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2 + 'image_target = "pose"\n')], "run")
case("train_config_velocity_loss_text", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[model]\n", '[model]\nvelocity_loss = "on"\n'))], "run")
case("train_config_velocity_loss_negative", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[model]\n", "[model]\nvelocity_loss = -1.0\n"))], "run")
case("train_config_hidden_fraction", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[model]\n", "[model]\nhidden = 64.5\n"))], "run")
case("train_config_time_frequencies_big", ["train", STORE, *TOUT, *tcfg(TINY_STEPS2.replace("[model]\n", "[model]\ntime_frequencies = 99\n"))], "run")
case("train_out_is_file", ["train", STORE, "--out", USER_FILE, *TCFG])
case("train_out_under_file", ["train", STORE, "--out", UNDER_FILE, *TCFG])
case("train_out_user_folder", ["train", STORE, "--out", USER_DIR, *TCFG])
case("train_out_user_folder_overwrite", ["train", STORE, "--out", USER_DIR, "--overwrite", *TCFG])
case("train_out_run_with_user_file_overwrite", ["train", STORE, "--out", run_copy("r", _add_user_file), "--overwrite", *TCFG])
case("train_out_existing_run", ["train", STORE, "--out", run_copy("r"), *TCFG])
# (--resume where no run is yet starts a fresh run: by design, not bad input)
case("train_resume_user_folder", ["train", STORE, "--out", USER_DIR, "--resume", "--steps", "2"])
case("train_resume_other_dataset", ["train", MOVE, "--out", run_copy("r"), "--resume"])
case("train_resume_corrupt_meta", ["train", STORE, "--out", damaged_run("meta_step_text", "r"), "--resume"])
for damage in ("zarr_json_not_json", "zarr_json_list", "zarr_json_no_manifest", "deleted_joints_chunk", "garbage_depth_chunk",
               "manifest_T_text"):
    case(f"train_store_{damage}", ["train", store_copy("s.zarr", STORE_DAMAGE[damage]), *TOUT, *TCFG, "--steps", "2"], "run")

# ---- query
QC = ["-c", RUN]
case("query_missing_want", ["query", *QC, "--object", OBJ_NPY])
case("query_nothing_given", ["query", *QC, "--want", "ur10"])
case("query_unknown_option", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--bogus"])
case("query_no_checkpoint_anywhere", ["query", "--object", OBJ_NPY, "--want", "ur10"])
case("query_checkpoint_nosuch", ["query", "-c", P("nosuch"), "--object", OBJ_NPY, "--want", "ur10"])
case("query_checkpoint_is_file", ["query", "-c", USER_FILE, "--object", OBJ_NPY, "--want", "ur10"])
case("query_checkpoint_user_folder", ["query", "-c", USER_DIR, "--object", OBJ_NPY, "--want", "ur10"])
for damage in [*CKPT_DAMAGE, "foreign_weights"]:
    case(f"query_checkpoint_{damage}", ["query", "-c", damaged_run(damage), "--object", OBJ_NPY, "--want", "ur10"])
case("query_want_unknown", ["query", *QC, "--object", OBJ_NPY, "--want", "nosuch"])
case("query_want_empty", ["query", *QC, "--object", OBJ_NPY, "--want", ""])
case("query_agent_unknown", ["query", *QC, "--agent", lambda c: "nosuch=" + UR10_NPY(c), "--want", "effect"])
case("query_agent_no_equals", ["query", *QC, "--agent", "ur10", "--want", "effect"])
case("query_agent_no_name", ["query", *QC, "--agent", lambda c: "=" + UR10_NPY(c), "--want", "effect"])
case("query_agent_missing_file", ["query", *QC, "--agent", lambda c: f"ur10={c.d / 'nosuch.npy'}", "--want", "effect"])
case("query_agent_wrong_dof", ["query", *QC, "--agent", lambda c: "ur10=" + npy("a.npy", lambda: np.zeros((100, 6)))(c), "--want", "effect"])
case("query_agent_as_effect", ["query", *QC, "--agent", lambda c: "effect=" + EFF_NPY(c), "--want", "ur10"])
case("query_weights_text", ["query", *QC, "--object", OBJ_NPY, "--effect", EFF_NPY, "--want", "ur10", "--weights", "object=abc"])
case("query_weights_no_value", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--weights", "object"])
case("query_weights_unknown_channel", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--weights", "nosuch=1"])
case("query_weights_not_given_channel", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--weights", "object=0.5,effect=0.5"])
case("query_weights_negative", ["query", *QC, "--object", OBJ_NPY, "--effect", EFF_NPY, "--want", "ur10", "--weights", "object=-1,effect=2"])
case("query_weights_nan", ["query", *QC, "--object", OBJ_NPY, "--effect", EFF_NPY, "--want", "ur10", "--weights", "object=nan,effect=1"])
case("query_weights_inf", ["query", *QC, "--object", OBJ_NPY, "--effect", EFF_NPY, "--want", "ur10", "--weights", "object=inf,effect=1"])
case("query_weights_all_zero", ["query", *QC, "--object", OBJ_NPY, "--effect", EFF_NPY, "--want", "ur10", "--weights", "object=0,effect=0"])
case("query_T_zero", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--T", "0"])
case("query_T_huge", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--T", "10000000"])
case("query_T_text", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--T", "abc"])
case("query_out_is_file", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--out", USER_FILE])
case("query_out_under_file", ["query", *QC, "--object", OBJ_NPY, "--want", "ur10", "--out", UNDER_FILE])
case("query_out_with_bad_input", ["query", *QC, "--object", P("nosuch.png"), "--want", "ur10", "--out", P("q")], "q")

EFFECT_NPY_BAD: dict[str, Callable[[Ctx], str]] = {
    "empty_file": raw("e.npy", b""),
    "text_not_npy": raw("e.npy", "0.1, 0.2, 0.3\n"),
    "truncated": lambda c: raw("e.npy", (c.fx.exp / "effect.npy").read_bytes()[:200])(c),
    "string_dtype": npy("e.npy", lambda: np.full((100, 3), "x")),
    "complex": npy("e.npy", lambda: np.zeros((100, 3), complex)),
    "bool": npy("e.npy", lambda: np.zeros((100, 3), bool)),
    "structured": npy("e.npy", lambda: np.zeros(100, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])),
    "object_pickle": npy("e.npy", lambda: np.array([{"a": 1}, None, "x"], dtype=object), allow_pickle=True),
    "wrong_dim": npy("e.npy", lambda: np.zeros((100, 2))),
    "one_d": npy("e.npy", lambda: np.zeros(100)),
    "three_d": npy("e.npy", lambda: np.zeros((100, 3, 2))),
    "zero_d": npy("e.npy", lambda: np.array(1.0)),
    "no_points": npy("e.npy", lambda: np.zeros((0, 3))),
    "nan": npy("e.npy", lambda: np.where(np.arange(300).reshape(100, 3) == 7, np.nan, 0.0)),
    "inf": npy("e.npy", lambda: np.full((100, 3), np.inf)),
    "too_many_points": memmap_npy("e.npy", (200_000, 3)),
    "huge_header_shape": npy_header("e.npy", (10**12, 3)),
    "huge_sparse_file": sparse("e.npy", 80 * 2**20, b"\x93NUMPY"),
    "is_folder": lambda c: folder("e.npy", {})(c),
    "unknown_suffix": raw("e.txt", "0 0 0\n"),
}
for bad, maker in EFFECT_NPY_BAD.items():
    case(f"query_effect_npy_{bad}", ["query", *QC, "--effect", maker, "--want", "ur10"])

EFFECT_NPZ_BAD = {
    "missing_t": npz("e.npz", y=lambda: np.zeros((1, 3))),
    "missing_y": npz("e.npz", t=lambda: np.ones(1)),
    "not_a_zip": raw("e.npz", "this is no zip file\n"),
    "t_out_of_range": npz("e.npz", t=lambda: np.array([2.0]), y=lambda: np.zeros((1, 3))),
    "t_y_length_mismatch": npz("e.npz", t=lambda: np.array([0.5, 1.0]), y=lambda: np.zeros((3, 3))),
    "t_two_d": npz("e.npz", t=lambda: np.ones((1, 1)), y=lambda: np.zeros((1, 3))),
    "y_complex": npz("e.npz", t=lambda: np.ones(1), y=lambda: np.zeros((1, 3), complex)),
    "y_object": npz("e.npz", t=lambda: np.ones(1), y=lambda: np.array([[None, 1, "x"]], dtype=object)),
    "y_nan": npz("e.npz", t=lambda: np.ones(1), y=lambda: np.full((1, 3), np.nan)),
    "empty": npz("e.npz", t=lambda: np.zeros(0), y=lambda: np.zeros((0, 3))),
}
for bad, maker in EFFECT_NPZ_BAD.items():
    case(f"query_effect_npz_{bad}", ["query", *QC, "--effect", maker, "--want", "ur10"])

EFFECT_CSV_BAD = {
    "no_t_column": raw("e.csv", "x,y,z\n0,0,0\n1,1,1\n"),
    "ragged_rows": raw("e.csv", "t,x,y,z\n0,0,0,0\n1,1,1\n"),
    "text_values": raw("e.csv", "t,x,y,z\n0,a,b,c\n1,1,1,1\n"),
    "header_only": raw("e.csv", "t,x,y,z\n"),
    "empty_file": raw("e.csv", ""),
    "blank_lines_only": raw("e.csv", "\n\n\n"),
    "wrong_dim": raw("e.csv", "t,x,y\n0,0,0\n1,1,1\n"),
    "nan_value": raw("e.csv", "t,x,y,z\n0,0,0,0\n1,nan,1,1\n"),
    "t_out_of_range": raw("e.csv", "t,x,y,z\n0,0,0,0\n5,1,1,1\n"),
    "binary": raw("e.csv", b"\xff\xfe\x00\x81\x93"),
}
for bad, maker in EFFECT_CSV_BAD.items():
    case(f"query_effect_csv_{bad}", ["query", *QC, "--effect", maker, "--want", "ur10"])

OBJECT_BAD = {
    "png_8bit": png("o.png", lambda: np.full((64, 64), 200, np.uint8)),
    "png_rgb16": png("o.png", lambda: np.full((64, 64, 3), 400, np.uint16)),
    "png_not_png": raw("o.png", "not a png at all\n"),
    "png_empty": raw("o.png", b""),
    "png_truncated": lambda c: raw("o.png", (c.fx.exp / "object.png").read_bytes()[:40])(c),
    "npy_negative_depth": npy("o.npy", lambda: np.full((64, 64), -0.4)),
    "npy_nan_depth": npy("o.npy", lambda: np.where(np.eye(64) > 0, np.nan, 0.4)),
    "npy_three_d": npy("o.npy", lambda: np.full((64, 64, 1), 0.4)),
    "npy_one_d": npy("o.npy", lambda: np.full(64, 0.4)),
    "npy_bool": npy("o.npy", lambda: np.ones((64, 64), bool)),
    "npy_complex": npy("o.npy", lambda: np.ones((64, 64), complex)),
    "npy_string": npy("o.npy", lambda: np.full((64, 64), "d")),
    "npy_huge_side": memmap_npy("o.npy", (8, 20_000), np.uint8),
    "npy_huge_header": npy_header("o.npy", (100_000, 100_000)),
    "npy_empty_image": npy("o.npy", lambda: np.zeros((0, 64))),
    "jpg_suffix": raw("o.jpg", b"\xff\xd8\xff\xe0 jpeg-ish"),
    "is_folder": folder("o.png", {}),
}
for bad, maker in OBJECT_BAD.items():
    case(f"query_object_{bad}", ["query", *QC, "--object", maker, "--want", "ur10"])

# ---- transfer: an accepted case trains 2 steps
XS = ["--steps", "2", "-q"]
XOUT = ["--out", P("xfer")]
case("transfer_missing_args", ["transfer"])
case("transfer_missing_demo", ["transfer", RUN, *XOUT, *XS], "xfer")
case("transfer_demo_other_scenario", ["transfer", RUN, "--demo", DEMOS, *XOUT, *XS], "xfer")
case("transfer_demo_nosuch", ["transfer", RUN, "--demo", P("nosuch.zarr"), *XOUT, *XS], "xfer")
case("transfer_demo_is_file", ["transfer", RUN, "--demo", USER_FILE, *XOUT, *XS], "xfer")
case("transfer_demo_corrupt", ["transfer", RUN, "--demo", store_copy("s.zarr", STORE_DAMAGE["zarr_json_not_json"]), *XOUT, *XS], "xfer")
case("transfer_demo_deleted_chunk", ["transfer", RUN, "--demo", store_copy("s.zarr", STORE_DAMAGE["deleted_effect_chunk"]), *XOUT, *XS], "xfer")
case("transfer_replay_nosuch", ["transfer", RUN, "--demo", STORE, "--replay", P("nosuch.zarr"), *XOUT, *XS], "xfer")
case("transfer_replay_other_scenario", ["transfer", RUN, "--demo", STORE, "--replay", MOVE, *XOUT, *XS], "xfer")
case("transfer_replay_ratio_1_5", ["transfer", RUN, "--demo", STORE, "--replay-ratio", "1.5", *XOUT, *XS], "xfer")
case("transfer_replay_ratio_1", ["transfer", RUN, "--demo", STORE, "--replay-ratio", "1", *XOUT, *XS], "xfer")
case("transfer_replay_ratio_negative", ["transfer", RUN, "--demo", STORE, "--replay-ratio", "-0.1", *XOUT, *XS], "xfer")
case("transfer_replay_ratio_nan", ["transfer", RUN, "--demo", STORE, "--replay-ratio", "nan", *XOUT, *XS], "xfer")
case("transfer_replay_ratio_text", ["transfer", RUN, "--demo", STORE, "--replay-ratio", "half", *XOUT, *XS], "xfer")
case("transfer_steps_zero", ["transfer", RUN, "--demo", STORE, "--steps", "0", *XOUT, "-q"], "xfer")
case("transfer_steps_text", ["transfer", RUN, "--demo", STORE, "--steps", "abc", *XOUT, "-q"], "xfer")
case("transfer_seed_negative", ["transfer", RUN, "--demo", STORE, "--seed", "-1", *XOUT, *XS], "xfer")
case("transfer_unknown_option", ["transfer", RUN, "--demo", STORE, "--bogus", *XOUT, *XS], "xfer")
case("transfer_checkpoint_nosuch", ["transfer", P("nosuch"), "--demo", STORE, *XOUT, *XS], "xfer")
case("transfer_checkpoint_user_folder", ["transfer", USER_DIR, "--demo", STORE, *XOUT, *XS], "xfer")
for damage in ("meta_not_json", "meta_step_text", "no_model_safetensors", "truncated_model_safetensors", "foreign_weights"):
    case(f"transfer_checkpoint_{damage}", ["transfer", damaged_run(damage), "--demo", STORE, *XOUT, *XS], "xfer")
case("transfer_out_is_file", ["transfer", RUN, "--demo", STORE, "--out", USER_FILE, *XS])
case("transfer_out_under_file", ["transfer", RUN, "--demo", STORE, "--out", UNDER_FILE, *XS])
case("transfer_out_user_folder", ["transfer", RUN, "--demo", STORE, "--out", USER_DIR, *XS])
case("transfer_out_user_folder_overwrite", ["transfer", RUN, "--demo", STORE, "--out", USER_DIR, "--overwrite", *XS])
case("transfer_out_run_with_user_file_overwrite", ["transfer", RUN, "--demo", STORE, "--out", run_copy("r", _add_user_file), "--overwrite", *XS])
case("transfer_out_existing_run", ["transfer", RUN, "--demo", STORE, "--out", run_copy("r"), *XS])
case("transfer_out_is_parent", ["transfer", run_copy("r"), "--demo", STORE, "--out", P("r"), *XS])
case("transfer_resume_user_folder", ["transfer", RUN, "--demo", STORE, "--resume", "--out", USER_DIR, *XS])

# ---- imitate (the move run; --no-execute where execution is not the point)
IC = ["-c", MOVERUN]
IOUT = ["--out", P("imi")]
case("imitate_unknown_option", ["imitate", *IC, "--demo", DEMOS, "--bogus", *IOUT], "imi")
case("imitate_no_checkpoint_anywhere", ["imitate", "--demo", DEMOS, "--no-execute", *IOUT], "imi")
case("imitate_nothing_given", ["imitate", *IC, *IOUT], "imi")
case("imitate_checkpoint_without_xarm", ["imitate", "-c", RUN, "--demo", DEMOS, "--no-execute", *IOUT], "imi")
case("imitate_checkpoint_nosuch", ["imitate", "-c", P("nosuch"), "--demo", DEMOS, "--no-execute", *IOUT], "imi")
case("imitate_checkpoint_no_weights", ["imitate", "-c", run_copy("ck", CKPT_DAMAGE["no_model_safetensors"], "moverun"), "--demo", DEMOS, "--no-execute", *IOUT], "imi")
case("imitate_demo_nosuch", ["imitate", *IC, "--demo", P("nosuch.zarr"), "--no-execute", *IOUT], "imi")
case("imitate_demo_not_demos", ["imitate", *IC, "--demo", STORE, "--no-execute", *IOUT], "imi")
case("imitate_demo_corrupt", ["imitate", *IC, "--demo", copy("demos", "d.zarr", STORE_DAMAGE["zarr_json_list"]), "--no-execute", *IOUT], "imi")
case("imitate_index_999", ["imitate", *IC, "--demo", DEMOS, "--index", "999", "--no-execute", *IOUT], "imi")
case("imitate_index_negative", ["imitate", *IC, "--demo", DEMOS, "--index", "-1", "--no-execute", *IOUT], "imi")
case("imitate_index_text", ["imitate", *IC, "--demo", DEMOS, "--index", "first", "--no-execute", *IOUT], "imi")
case("imitate_index_and_all", ["imitate", *IC, "--demo", DEMOS, "--index", "0", "--all", "--no-execute", "-q", *IOUT], "imi")
case("imitate_effect_points_zero", ["imitate", *IC, "--demo", DEMOS, "--effect-points", "0", "--no-execute", *IOUT], "imi")
case("imitate_threshold_negative", ["imitate", *IC, "--demo", DEMOS, "--threshold", "-1", "--no-execute", *IOUT], "imi")
case("imitate_threshold_nan", ["imitate", *IC, "--demo", DEMOS, "--threshold", "nan", "--no-execute", *IOUT], "imi")
case("imitate_video_fps_zero", ["imitate", *IC, "--demo", DEMOS, "--index", "0", "--video", P("v.mp4"), "--video-fps", "0", *IOUT], "imi", "v.mp4")
case("imitate_video_not_mp4", ["imitate", *IC, "--demo", DEMOS, "--index", "0", "--video", P("v.avi"), *IOUT], "imi", "v.avi")
case("imitate_video_with_no_execute", ["imitate", *IC, "--demo", DEMOS, "--video", P("v.mp4"), "--no-execute", *IOUT], "imi", "v.mp4")
case("imitate_video_under_file", ["imitate", *IC, "--demo", DEMOS, "--index", "0", "--video", lambda c: USER_FILE(c) + "/v.mp4", *IOUT], "imi")
case("imitate_video_with_all", ["imitate", *IC, "--demo", DEMOS, "--all", "--video", P("v.mp4"), "-q", *IOUT], "imi", "v.mp4")
case("imitate_export_rate_negative", ["imitate", *IC, "--demo", DEMOS, "--export-rate", "-5", "--no-execute", *IOUT], "imi")
case("imitate_export_rate_zero", ["imitate", *IC, "--demo", DEMOS, "--export-rate", "0", "--no-execute", *IOUT], "imi")
case("imitate_export_rate_without_out", ["imitate", *IC, "--demo", DEMOS, "--export-rate", "50", "--no-execute"])
case("imitate_seed_negative", ["imitate", *IC, "--demo", DEMOS, "--seed", "-1", "--no-execute", *IOUT], "imi")
case("imitate_demo_and_object", ["imitate", *IC, "--demo", DEMOS, "--object", OBJ_NPY, "--no-execute", *IOUT], "imi")
case("imitate_effect_without_object", ["imitate", *IC, "--effect", EFF_NPZ, "--no-execute", *IOUT], "imi")
case("imitate_object_without_effect", ["imitate", *IC, "--object", OBJ_NPY, "--no-execute", *IOUT], "imi")
case("imitate_object_execute", ["imitate", *IC, "--object", OBJ_NPY, "--effect", EFF_NPZ, "--execute", *IOUT], "imi")
case("imitate_object_bad_png", ["imitate", *IC, "--object", OBJECT_BAD["png_8bit"], "--effect", EFF_NPZ, *IOUT], "imi")
case("imitate_effect_bad_npz", ["imitate", *IC, "--object", OBJ_NPY, "--effect", EFFECT_NPZ_BAD["missing_y"], *IOUT], "imi")
case("imitate_out_is_file", ["imitate", *IC, "--demo", DEMOS, "--no-execute", "--out", USER_FILE])
case("imitate_out_under_file", ["imitate", *IC, "--demo", DEMOS, "--no-execute", "--out", UNDER_FILE])

# ---- eval (draws 1, obs 2: an accepted case stays quick)
ES = ["--draws", "1", "--obs", "2"]
EOUT = ["--out", P("rep")]
case("eval_missing_checkpoint", ["eval"])
case("eval_checkpoint_nosuch", ["eval", P("nosuch"), *EOUT, *ES], "rep")
case("eval_checkpoint_is_file", ["eval", USER_FILE, *EOUT, *ES], "rep")
case("eval_checkpoint_user_folder", ["eval", USER_DIR, *EOUT, *ES], "rep")
for damage in ("meta_not_json", "meta_list", "meta_step_text", "no_model_safetensors", "truncated_model_safetensors", "empty_run_folder"):
    case(f"eval_checkpoint_{damage}", ["eval", damaged_run(damage), *EOUT, *ES], "rep")
case("eval_split_nonsense", ["eval", RUN, "--split", "nonsense", *EOUT, *ES], "rep")
case("eval_split_nonsense_with_dataset", ["eval", RUN, "--dataset", STORE, "--split", "nonsense", *EOUT, *ES], "rep")
case("eval_plot_given_bogus", ["eval", RUN, "--plot-given", "bogus", *EOUT, *ES], "rep")
case("eval_plot_given_partly_bogus", ["eval", RUN, "--plot-given", "object+bogus", *EOUT, *ES], "rep")
case("eval_plot_given_empty", ["eval", RUN, "--plot-given", "", *EOUT, *ES], "rep")
case("eval_draws_zero", ["eval", RUN, "--draws", "0", *EOUT], "rep")
case("eval_draws_text", ["eval", RUN, "--draws", "many", *EOUT], "rep")
case("eval_obs_zero", ["eval", RUN, "--obs", "0", "--draws", "1", *EOUT], "rep")
case("eval_seed_negative", ["eval", RUN, "--seed", "-1", *EOUT, *ES], "rep")
case("eval_unknown_option", ["eval", RUN, "--bogus", *EOUT, *ES], "rep")
case("eval_dataset_nosuch", ["eval", RUN, "--dataset", P("nosuch.zarr"), *EOUT, *ES], "rep")
case("eval_dataset_other_scenario", ["eval", RUN, "--dataset", MOVE, "--split", "all", *EOUT, *ES], "rep")
case("eval_dataset_deleted_chunk", ["eval", RUN, "--dataset", store_copy("s.zarr", STORE_DAMAGE["deleted_effect_chunk"]), "--split", "all", *EOUT, *ES], "rep")
case("eval_dataset_corrupt", ["eval", RUN, "--dataset", store_copy("s.zarr", STORE_DAMAGE["zarr_json_list"]), *EOUT, *ES], "rep")
case("eval_run_dataset_gone", ["eval", run_copy("ck", _edit_json(f"{CKPT}/meta.json", _dataset_gone)), *EOUT, *ES], "rep")
case("eval_out_is_file", ["eval", RUN, "--out", USER_FILE, *ES])
case("eval_out_under_file", ["eval", RUN, "--out", UNDER_FILE, *ES])
case("eval_default_out_bad_split", ["eval", RUN, "--split", "nonsense", *ES], "reports")

# ---- report: everything small so that an accepted case would stay short; must fail before any work
RS = ["--dataset", STORE, "--runs", P("runs"), "--out", P("rep"), "--config", TINY_TOML, "--steps", "2", "--draws", "1"]
ROUT = ("runs", "rep")
case("report_missing_scenario", ["report"])
case("report_unknown_scenario", ["report", "nosuch", "--runs", P("runs"), "--out", P("rep")], *ROUT)
case("report_seeds_text", ["report", "insert", "--seeds", "x", "--baselines", "none", *RS], *ROUT)
case("report_seeds_zero", ["report", "insert", "--seeds", "0", "--baselines", "none", *RS], *ROUT)
case("report_seeds_negative", ["report", "insert", "--seeds", "-1", "--baselines", "none", *RS], *ROUT)
case("report_seeds_list_with_text", ["report", "insert", "--seeds", "0,x", "--baselines", "none", *RS], *ROUT)
case("report_seeds_list_negative", ["report", "insert", "--seeds", "0,-2", "--baselines", "none", *RS], *ROUT)
case("report_seeds_empty", ["report", "insert", "--seeds", "", "--baselines", "none", *RS], *ROUT)
case("report_baselines_nosuch", ["report", "insert", "--seeds", "1", "--baselines", "nosuch", *RS], *ROUT)
case("report_baselines_partly_nosuch", ["report", "insert", "--seeds", "1", "--baselines", "knn,nosuch", *RS], *ROUT)
case("report_steps_zero", ["report", "insert", "--seeds", "1", "--baselines", "none", *RS, "--steps", "0"], *ROUT)
case("report_draws_zero", ["report", "insert", "--seeds", "1", "--baselines", "none", *RS, "--draws", "0"], *ROUT)
case("report_threads_negative", ["report", "insert", "--seeds", "1", "--baselines", "none", *RS, "--threads", "-1"], *ROUT)
case("report_seed_negative", ["report", "insert", "--seeds", "1", "--baselines", "none", *RS, "--seed", "-1"], *ROUT)
case("report_unknown_option", ["report", "insert", "--seeds", "1", "--baselines", "none", *RS, "--bogus"], *ROUT)
case("report_dataset_other_scenario", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", MOVE, "--runs", P("runs"), "--out", P("rep"), "--config", TINY_TOML, "--steps", "2", "--draws", "1"], *ROUT)
case("report_dataset_is_file", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", USER_FILE, "--runs", P("runs"), "--out", P("rep"), "--config", TINY_TOML, "--steps", "2", "--draws", "1"], *ROUT)
case("report_dataset_corrupt", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", store_copy("s.zarr", STORE_DAMAGE["zarr_json_not_json"]), "--runs", P("runs"), "--out", P("rep"), "--config", TINY_TOML, "--steps", "2", "--draws", "1"], *ROUT)
case("report_config_bad_type", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", STORE, "--runs", P("runs"), "--out", P("rep"), *tcfg(TINY_STEPS2.replace("latent = 16", 'latent = "big"')), "--draws", "1"], *ROUT)
case("report_config_missing", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", STORE, "--runs", P("runs"), "--out", P("rep"), "--config", P("nosuch.toml"), "--steps", "2", "--draws", "1"], *ROUT)
case("report_out_is_file", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", STORE, "--runs", P("runs"), "--out", USER_FILE, "--config", TINY_TOML, "--steps", "2", "--draws", "1"], "runs")
case("report_runs_is_file", ["report", "insert", "--seeds", "1", "--baselines", "none", "--dataset", STORE, "--runs", USER_FILE, "--out", P("rep"), "--config", TINY_TOML, "--steps", "2", "--draws", "1"], "rep")


# -- the check ----------------------------------------------------------------------------------------
def snapshot(root: Path) -> dict[str, str]:
    """Every path under root: files by sha256 (with their mode), folders and links marked."""
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            p = Path(dirpath, name)
            out[str(p.relative_to(root)) + "/"] = "link" if p.is_symlink() else "dir"
        for name in filenames:
            p = Path(dirpath, name)
            rel = str(p.relative_to(root))
            if p.is_symlink() or not p.is_file():
                out[rel] = "special"
                continue
            h = hashlib.sha256()
            with open(p, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            out[rel] = h.hexdigest()
    return out


def diff(before: dict[str, str], after: dict[str, str]) -> list[str]:
    lines = [f"created {p}" for p in sorted(set(after) - set(before))]
    lines += [f"deleted {p}" for p in sorted(set(before) - set(after))]
    lines += [f"changed {p}" for p in sorted(set(before) & set(after)) if before[p] != after[p]]
    return lines


class CaseTimeout(BaseException):
    pass


def _alarm(signum, frame):
    raise CaseTimeout(f"the case ran for more than {CASE_SECONDS} s: it started real work instead of refusing its input")


IGNORED_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)  # hidden by Python's defaults


@pytest.mark.parametrize("bad", CASES, ids=[c.id for c in CASES])
def test_bad_input(bad: Case, fx: Fixtures, tmp_path: Path, monkeypatch, capfd) -> None:
    d = tmp_path / "case"
    d.mkdir()
    monkeypatch.chdir(d)
    c = Ctx(fx, d)
    argv = build(c, bad.argv)
    for out in bad.outputs:
        assert not (d / out).exists(), f"case setup error: output {out} exists before the run"
    fixtures_before, case_before = snapshot(fx.root), snapshot(d)
    capfd.readouterr()

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_SECONDS)
    escaped = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rc = run(argv)
            except (Exception, CaseTimeout, SystemExit) as err:  # noqa: BLE001  anything escaping run() is a bug
                rc, escaped = None, err
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    captured = capfd.readouterr()
    print("stderr:", captured.err.strip()[:400])  # shown with -rA
    shown = [f"{w.category.__name__}: {w.message}" for w in caught if not issubclass(w.category, IGNORED_WARNINGS)]
    err_lines = [ln for ln in captured.err.strip().splitlines() if ln.strip()] + shown

    problems: list[str] = []
    if escaped is not None:
        import traceback

        tb = "".join(traceback.format_exception(escaped)).strip().splitlines()
        problems.append(f"exception escaped run(): {type(escaped).__name__}: {escaped}\n    " + "\n    ".join(tb[-6:]))
    else:
        if rc != 2:
            problems.append(f"rc={rc}, expected 2")
        if len(err_lines) != 1:
            problems.append(f"{len(err_lines)} stderr lines, expected exactly 1")
        if not err_lines or not err_lines[0].startswith("affcli: error:"):
            problems.append("stderr does not start with 'affcli: error:'")
        if "Traceback" in captured.err:
            problems.append("a traceback on stderr")
    for out in bad.outputs:
        if (d / out).exists():
            problems.append(f"output {out} was created")
    problems += [f"fixtures: {x}" for x in diff(fixtures_before, snapshot(fx.root))]
    problems += [f"case folder: {x}" for x in diff(case_before, snapshot(d))]
    if problems:
        pytest.fail(f"affcli {' '.join(argv)}\n  " + "\n  ".join(problems)
                    + "\n  stderr: " + "\n          ".join(err_lines[:4] or ["(empty)"]), pytrace=False)
