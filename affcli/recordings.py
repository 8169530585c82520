"""`affcli dataset import`: a folder of real recordings becomes a dataset store of the same schema as
a collected one, so that a lab trains on its own robots' data (docs/datasets-import.md).

    DIR/<episode>/meta.json     {"object": ..., "agent": ..., "action": ..., "outcome": ...}
    DIR/<episode>/depth.png     16-bit depth image of the object before the action (the file's unit:
                                the scenario's [depth] scale, default mm)
    DIR/<episode>/effect.csv    t + the scenario's effect columns
    DIR/<episode>/<agent>.csv   t + that agent's joint columns (the agent of meta.json)

The scenario file (TOML, SCHEMA below) names the agents with their joint columns, the objects with
their split, the actions, outcomes, effect columns, T, the image size and the depth method
(data/depth_image.py). Each episode's trajectories are resampled onto T points evenly spread over the
time all its CSVs cover (linear interpolation on their `t` columns, one clock per episode, in
seconds), as a collected rollout is resampled onto normalised time; the length of that time is the
row's `duration`, as in a collected store.

All or nothing: every episode is read and checked, and its depth image prepared, before the store is
created; the first problem is one InputError naming the episode, and no store is made. The rows then
go into a new store as the derived stores do (data/derive.py:write_whole): written under a temporary
name beside --out, statistics computed at finalize, then renamed into place, so a failure while
writing leaves --out as it was (with --overwrite, the old store is kept).
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from affcli.data.depth_image import DepthMethod, check_window, prepare
from affcli.data.tuples import ROW_KEYS
from affcli.errors import ConfigError, InputError
from affcli.io import read_csv_table, read_image
from affcli.sim.scenarios import SCENARIOS
from affcli.sim.scenarios.common import ACTION_CHANNELS, COMMON, SPLITS, Fail, List, Num, Str, Table, Tables, check_table, optional

META_KEYS = ("object", "agent", "action", "outcome")  # of an episode's meta.json (codes into the scenario's tables)
MAX_META_BYTES = 2**16  # a meta.json is four names
APPEND_ROWS = 256  # rows per append: a crash-free import commits in a few writes
# agent names become array names (joints/<agent>) and file names (<agent>.csv), and must not be a channel's
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*")
RESERVED = ("object", "effect", "all", "meta", "depth", "t")


@dataclass(frozen=True)
class _Free:
    """A table of plain values (numbers, strings, booleans, lists of them): an object's parameters,
    which a lab describes as it likes (check_table calls .check, as on any spec)."""

    doc: str = ""
    optional: bool = True

    def check(self, v, label: str) -> None:
        if not isinstance(v, dict) or any(isinstance(x, dict) for x in v.values()):
            raise Fail(label, "must be a table of plain values (numbers, strings, lists)")


@dataclass(frozen=True)
class _Depth:
    """The [depth] table: the keys of data/depth_image.py's DepthMethod, checked by it."""

    doc: str = ""
    optional: bool = True

    def check(self, v, label: str) -> None:
        try:
            DepthMethod.from_dict(v)
        except InputError as err:
            raise Fail("", str(err)) from None


JOINT_COLUMNS = List(Str(), (1, 64), "the columns of <agent>.csv besides t, in the order the store keeps them", unique=True)
SCHEMA = {
    "scenario": Str("the name of this lab's experiment (not one of affcli's simulated scenarios)"),
    "T": COMMON["T"],
    "image_size": COMMON["image_size"],
    "action_channel": Str(choices=ACTION_CHANNELS, doc="what the joint CSVs hold: commanded targets or measured angles"),
    "actions": List(Str(), (1, None), "action names (meta.json action)", unique=True),
    "outcomes": List(Str(), (1, None), "outcome names (meta.json outcome)", unique=True),
    "tuple_by": optional(List(Str(choices=(*ROW_KEYS, "rollout")), (1, None), "which rollouts are equivalent "
                              "(default object and outcome)", unique=True)),
    "effect": Table({
        "name": Str("what the effect is, e.g. object_displacement"),
        "units": Str("its unit, e.g. m or N"),
        "columns": List(Str(), (1, 64), "the columns of effect.csv besides t, in the order the store keeps them", unique=True),
    }),
    "agents": Tables(Table({
        "joints": JOINT_COLUMNS,
        "lower": optional(List(Num(), (1, 64), "joint lower limits, one per joint")),
        "upper": optional(List(Num(), (1, 64), "joint upper limits, one per joint")),
        "description": optional(Str()),
    }), n=(1, None), doc="[agents.NAME] per robot, in the order of their codes"),
    "objects": List(Table({
        "name": Str("unique object name (meta.json object)"),
        "split": Str(choices=SPLITS, noun="split"),
        "params": optional(_Free("whatever describes the object (sizes, family, ...)")),
    }), (1, None), unique_by="name"),
    "depth": _Depth("how a recorded depth image becomes the model's input (docs/datasets-import.md)"),
    # recorded in the manifest as it is, so a store says which camera its images came from; nothing
    # is re-projected with it (docs/datasets-import.md, the depth method's limits)
    "camera": optional(_Free("the recording camera: model, intrinsics (fx, fy, cx, cy), width, height, pose, ...")),
}


@dataclass(frozen=True)
class RecordedScenario:
    """A lab scenario file, checked (the module doc and SCHEMA say what each key means)."""

    name: str
    T: int
    image_size: tuple[int, int]  # (H, W) of the stored depth images
    action_channel: str
    actions: tuple[str, ...]
    outcomes: tuple[str, ...]
    tuple_by: tuple[str, ...]
    effect: dict[str, Any]  # name, units, columns
    agents: dict[str, dict[str, Any]]  # name -> joints[, lower, upper, description]
    objects: tuple[dict[str, Any], ...]  # name, split[, params]
    depth: DepthMethod
    config: dict[str, Any]  # the file as read: the manifest's config

    @property
    def agent_names(self) -> list[str]:
        return list(self.agents)


def load_scenario(path: str | Path) -> RecordedScenario:
    """Read and check a lab scenario file; ConfigError naming the file and the key on a problem."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"scenario file {path} " + ("is a folder, not a TOML file" if path.is_dir() else "does not exist"))
    try:
        cfg = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"scenario file {path}: not valid TOML: {err}") from None
    try:
        check_table(cfg, SCHEMA)
        _check_names(cfg)
    except Fail as err:
        raise ConfigError(f"scenario file {path}: {err}") from None
    try:
        depth = DepthMethod.from_dict(cfg.get("depth", {}))
        check_window(depth, tuple(cfg["image_size"]))
    except InputError as err:
        raise ConfigError(f"scenario file {path}: [depth] {err}") from None
    return RecordedScenario(
        name=cfg["scenario"], T=cfg["T"], image_size=tuple(cfg["image_size"]), action_channel=cfg["action_channel"],
        actions=tuple(cfg["actions"]), outcomes=tuple(cfg["outcomes"]),
        tuple_by=tuple(cfg.get("tuple_by", ("object", "outcome"))), effect=dict(cfg["effect"]),
        agents={a: dict(entry) for a, entry in cfg["agents"].items()}, objects=tuple(cfg["objects"]),
        depth=depth, config=cfg,
    )


def _check_names(cfg: dict) -> None:
    """Cross-key checks once the schema holds (raises Fail)."""
    if cfg["scenario"] in SCENARIOS:
        # a store of a simulated scenario's name would be checked, executed and reported as that simulation
        raise Fail("scenario", f"{cfg['scenario']!r} is one of affcli's simulated scenarios ({', '.join(SCENARIOS)}); "
                   "name the lab's experiment otherwise, e.g. 'lab-" + cfg["scenario"] + "'")
    for name, entry in cfg["agents"].items():
        if not NAME.fullmatch(name) or name in RESERVED:
            raise Fail(f"[agents.{name}]", "must be named by letters, digits, _ and - (starting with a letter), and not "
                       f"{', '.join(RESERVED)}: the name is its channel, its array joints/{name} and its file {name}.csv")
        n = len(entry["joints"])
        for key in ("lower", "upper"):
            if key in entry and len(entry[key]) != n:
                raise Fail(f"[agents.{name}] {key}", f"has {len(entry[key])} entries for {n} joints")
        if "lower" in entry and "upper" in entry and any(lo > hi for lo, hi in zip(entry["lower"], entry["upper"])):
            raise Fail(f"[agents.{name}]", "has a lower limit above its upper limit")
        if "t" in entry["joints"]:
            raise Fail(f"[agents.{name}] joints", "must not name a column t (the time column)")
    if "t" in cfg["effect"]["columns"]:
        raise Fail("[effect] columns", "must not name a column t (the time column)")


# -- episodes ------------------------------------------------------------------------------------------
@dataclass
class Episode:
    """One recorded episode, checked and brought to the store's sizes."""

    name: str  # its folder's name
    codes: dict[str, int]  # agent, action, object, outcome -> code into the scenario's tables
    depth: np.ndarray  # (H, W) float32 m
    effect: np.ndarray  # (T, d_effect) float32, the effect columns' units
    joints: np.ndarray  # (T, dof) float32, the acting agent's joint columns
    duration: float  # s: the stretch of time its CSVs share (the resampled span; t is in seconds)


def episode_folders(root: Path) -> list[Path]:
    """The episodes of a recordings folder: its subfolders not starting with ".", in name order (the row order)."""
    if not root.is_dir():
        raise InputError(f"recordings folder {root} " + ("is a file, not a folder" if root.exists() else "does not exist"))
    folders = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not folders:
        raise InputError(f"recordings folder {root} holds no episode folders (docs/datasets-import.md)")
    return folders


def read_episode(folder: Path, sc: RecordedScenario) -> Episode:
    """One episode; InputError "episode NAME: problem" on anything wrong."""
    try:
        codes = _read_meta(folder, sc)
        agent = sc.agent_names[codes["agent"]]
        others = [f"{a}.csv" for a in sc.agents if a != agent and (folder / f"{a}.csv").exists()]
        if others:
            raise InputError(f"holds {', '.join(others)} but meta.json says {agent} acted; one episode is one agent's")
        depth = prepare(read_image(_required(folder, "depth.png"), sc.depth.scale), sc.image_size, sc.depth)
        tables = {
            "effect": _read_columns(_required(folder, "effect.csv"), sc.effect["columns"]),
            agent: _read_columns(_required(folder, f"{agent}.csv"), sc.agents[agent]["joints"]),
        }
        resampled, span = _resample(tables, sc.T)
    except InputError as err:  # the io readers name the whole path; the episode's name says the folder
        raise InputError(f"episode {folder.name}: " + str(err).replace(f"{folder}{os.sep}", "")) from None
    return Episode(folder.name, codes, depth, resampled["effect"], resampled[agent], span)


def _required(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        raise InputError(f"lacks {name}" if not path.exists() else f"{name} is not a file")
    return path


def _read_meta(folder: Path, sc: RecordedScenario) -> dict[str, int]:
    """The codes of an episode's meta.json names."""
    path = _required(folder, "meta.json")
    if path.stat().st_size > MAX_META_BYTES:
        raise InputError(f"meta.json is over {MAX_META_BYTES // 1024} KiB; it holds four names")
    try:
        meta = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise InputError(f"meta.json is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise InputError(f"meta.json must hold a JSON object with {', '.join(META_KEYS)}")
    unknown = sorted(set(meta) - set(META_KEYS))
    missing = [k for k in META_KEYS if k not in meta]
    if unknown or missing:
        raise InputError(f"meta.json must have exactly the keys {', '.join(META_KEYS)}"
                         + (f"; it lacks {', '.join(missing)}" if missing else "") + (f"; unknown {', '.join(unknown)}" if unknown else ""))
    tables = {"object": [o["name"] for o in sc.objects], "agent": sc.agent_names,
              "action": list(sc.actions), "outcome": list(sc.outcomes)}
    codes = {}
    for key in META_KEYS:
        if meta[key] not in tables[key]:
            raise InputError(f"meta.json names an unknown {key} {meta[key]!r} (the scenario file has {', '.join(tables[key])})")
        codes[key] = tables[key].index(meta[key])
    return codes


def _read_columns(path: Path, columns: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), values (n, len(columns))) of a CSV whose header is t plus exactly `columns` (any order)."""
    header, data = read_csv_table(path)
    missing = [c for c in columns if c not in header]
    extra = [c for c in header if c not in columns and c != "t"]
    if missing or extra or len(set(header)) != len(header):
        raise InputError(f"{path.name} has the columns {header}; expected t and {', '.join(columns)}"
                         + (f" (missing {', '.join(missing)})" if missing else "") + (f" (unexpected {', '.join(extra)})" if extra else ""))
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        line, col = bad[0]
        raise InputError(f"{path.name} line {line + 2}, column {header[col]}: {data[line, col]} (NaN or infinite)")
    t = data[:, header.index("t")]
    if len(t) < 2:
        raise InputError(f"{path.name} has {len(t)} row{'s' if len(t) != 1 else ''}; a trajectory needs at least 2")
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0])
        raise InputError(f"{path.name}: t does not increase at line {k + 3} ({t[k + 1]:g} after {t[k]:g})")
    return t, data[:, [header.index(c) for c in columns]]


def _resample(tables: dict[str, tuple[np.ndarray, np.ndarray]], T: int) -> tuple[dict[str, np.ndarray], float]:
    """Each (t, values) onto T points evenly spread over the time every table covers (module doc),
    and the length of that time (the episode's duration)."""
    lo = max(t[0] for t, _ in tables.values())
    hi = min(t[-1] for t, _ in tables.values())
    if hi <= lo:
        spans = ", ".join(f"{name} t {t[0]:g}..{t[-1]:g}" for name, (t, _) in tables.items())
        raise InputError(f"its CSVs share no stretch of time ({spans}); they must use one clock")
    grid = lo + (hi - lo) * np.linspace(0.0, 1.0, T)  # (T,)
    return ({name: np.stack([np.interp(grid, t, v[:, j]) for j in range(v.shape[1])], axis=1).astype(np.float32)
             for name, (t, v) in tables.items()}, float(hi - lo))


def read_episodes(root: Path, sc: RecordedScenario, skip_bad: bool = False) -> tuple[list[Episode], list[dict[str, str]]]:
    """(episodes, skipped) of the folder, every one checked. The first problem is raised, naming its
    episode; with skip_bad a bad episode is left out instead and listed ({"episode", "problem"})."""
    episodes, skipped = [], []
    for folder in episode_folders(root):
        try:
            episodes.append(read_episode(folder, sc))
        except InputError as err:
            if not skip_bad:
                raise
            skipped.append({"episode": folder.name, "problem": str(err).removeprefix(f"episode {folder.name}: ")})
    if not episodes:
        raise InputError(f"recordings folder {root}: every episode is bad ({len(skipped)} skipped; "
                         f"the first: {skipped[0]['episode']}: {skipped[0]['problem']})")
    return episodes, skipped


# -- the store -----------------------------------------------------------------------------------------
def layout(sc: RecordedScenario, root: Path, scenario_file: Path, episodes: list[Episode],
           skipped: list[dict[str, str]] = ()):
    """(manifest, array specs) of the imported store: collect.layout's schema for recorded rows."""
    from affcli.data.store import ArraySpec

    H, W = sc.image_size
    agents = {}
    for code, (a, entry) in enumerate(sc.agents.items()):
        used = {e.codes["action"] for e in episodes if e.codes["agent"] == code}
        agents[a] = {"dof": len(entry["joints"]), "joints": list(entry["joints"]),
                     **{k: entry[k] for k in ("lower", "upper", "description") if k in entry},
                     "actions": [act for i, act in enumerate(sc.actions) if i in used]}
    manifest = {
        "scenario": sc.name,
        "config": sc.config,
        "agents": agents,
        "objects": [{"name": o["name"], "params": dict(o.get("params", {})), "split": o["split"]} for o in sc.objects],
        "actions": list(sc.actions),
        "outcomes": list(sc.outcomes),
        "effect": {"name": sc.effect["name"], "units": sc.effect["units"], "dim": len(sc.effect["columns"]),
                   "columns": list(sc.effect["columns"])},
        "T": sc.T,
        "image_size": [H, W],
        "action_channel": sc.action_channel,
        "seed": None,  # recorded, not simulated: no seed and no pybullet behind the rows
        "pybullet_version": None,
        "tuple_by": list(sc.tuple_by),
        **({"camera": sc.config["camera"]} if "camera" in sc.config else {}),
        # where the rows came from: row i is episodes[i] of the folder
        "derivation": {"operation": "import", "options": {"scenario_file": str(scenario_file.resolve()),
                                                           "depth": sc.depth.to_json()},
                       # rows as a derived store states its sources' (START:STOP): every episode, in name order
                       "sources": [{"path": str(root.resolve()), "kind": "recordings", "rows": f"0:{len(episodes)}",
                                    "n": len(episodes), "episodes": [e.name for e in episodes],
                                    **({"skipped": list(skipped)} if skipped else {})}]},
    }
    arrays = {
        **{k: ArraySpec((), "int16") for k in ROW_KEYS},
        "duration": ArraySpec((), "float32"),  # s, as a collected store's
        "effect": ArraySpec((sc.T, len(sc.effect["columns"])), "float32"),
        "depth": ArraySpec((H, W), "float32"),
        **{f"joints/{a}": ArraySpec((sc.T, e["dof"]), "float32") for a, e in agents.items()},
    }
    return manifest, arrays


def rows(sc: RecordedScenario, episodes: list[Episode]) -> dict[str, np.ndarray]:
    """The store's arrays for the episodes, in order: (N,) codes, (N, T, d) effect, (N, H, W) depth,
    (N, T, dof) joints per agent (zero rows where another agent acted, as in a collected store)."""
    out: dict[str, np.ndarray] = {k: np.array([e.codes[k] for e in episodes], np.int16) for k in ROW_KEYS}
    out["duration"] = np.array([e.duration for e in episodes], np.float32)
    out["effect"] = np.stack([e.effect for e in episodes])
    out["depth"] = np.stack([e.depth for e in episodes])
    for code, (a, entry) in enumerate(sc.agents.items()):
        joints = np.zeros((len(episodes), sc.T, len(entry["joints"])), np.float32)
        for i, e in enumerate(episodes):
            if e.codes["agent"] == code:
                joints[i] = e.joints
        out[f"joints/{a}"] = joints
    return out


def import_recordings(root: str | Path, scenario_file: str | Path, out: str | Path, overwrite: bool = False,
                      skip_bad: bool = False):
    """Import the recordings folder `root` as a new complete store at `out` (module doc); returns
    (the store, the episodes skipped as bad: [] unless skip_bad)."""
    from affcli.data.derive import write_whole
    from affcli.data.store import check_output

    root, scenario_file, out = Path(root), Path(scenario_file), Path(out)
    sc = load_scenario(scenario_file)
    if root.is_dir() and out.resolve().is_relative_to(root.resolve()):
        raise InputError(f"--out {out} lies inside the recordings folder {root}; it would be read as an episode next time")
    check_output(out, overwrite)  # an existing --out without --overwrite is refused before the episodes are read
    episodes, skipped = read_episodes(root, sc, skip_bad)
    manifest, arrays = layout(sc, root, scenario_file, episodes, skipped)
    data = rows(sc, episodes)
    blocks = ({k: v[start:start + APPEND_ROWS] for k, v in data.items()} for start in range(0, len(episodes), APPEND_ROWS))
    # written under a temporary name and renamed into place: with --overwrite a failure keeps the old store
    return write_whole(out, manifest, arrays, len(episodes), blocks, "the import", overwrite), skipped
