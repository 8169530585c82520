"""What all scenarios share: the config schema and its checks, the manifest and array layout, seeding, and running one
rollout (fresh world, real physics, recording resampled onto T points of normalised time)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from types import ModuleType

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.camera import CameraConfig, camera_problem, view_of
from affcli.sim.robots import AGENTS, AgentSpec, get_agent

SPLITS = ("train", "test")


@dataclass
class Rollout:
    """One rollout as recorded at the control rate, before resampling."""

    effect: np.ndarray  # (n, d_effect) raw samples, one per control tick
    action: np.ndarray  # (n, dof) commanded arm joint targets + closure command, one per control tick
    measured: np.ndarray  # (n, dof) measured arm joints + gripper closure at the same ticks
    depth: np.ndarray  # (H, W) metres: the object before the action
    outcome: int  # code into the scenario's OUTCOMES
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # scenario-specific per-row arrays


# -- config schema -----------------------------------------------------------------------------------
# A scenario's config is checked against a declarative schema: a dict key -> spec per table, where a
# spec is Num/Int (a number in an interval written as text, e.g. "(0, 2]" = 0 < v <= 2), Bool, Str
# (optionally one of `choices`), List (of specs: fixed or bounded length, unique, ordered), Table (a
# nested table with its own schema; unknown keys are refused) or Tables (a table of named subtables,
# e.g. [agent_params.ur10]). `check_table` walks it; every failure is one ConfigError naming the key
# as the file spells it: "insert config: [rod] side must be > 0, got -0.02".
_CONSTANTS = {"inf": math.inf, "pi": math.pi, "2pi": 2 * math.pi}


def _bound(text: str) -> float:
    text = text.strip()
    sign = -1.0 if text.startswith("-") else 1.0
    body = text.lstrip("+-")
    return sign * (_CONSTANTS[body] if body in _CONSTANTS else float(body))


def _show(v) -> str:
    """A value as the user wrote it in TOML (true/false, not True/False)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return repr(v)
    if isinstance(v, dict):
        return "a table"
    return repr(v)


def _type_name(v) -> str:
    return {bool: "a boolean", int: "an integer", float: "a float", str: "a string", list: "a list",
            dict: "a table"}.get(type(v), type(v).__name__)


class Fail(Exception):
    """A problem found by a spec, its label (the key path as the file spells it) in front; check_common
    re-raises it as ConfigError with the scenario in front. Scenario `check(cfg)` functions raise it too."""

    def __init__(self, label: str, problem: str) -> None:
        super().__init__(f"{label} {problem}" if label else problem)


@dataclass(frozen=True)
class Num:
    """A real number (an int is accepted, a bool is not) in `interval`, e.g. "(0, 60]"; units and
    meaning in `doc`."""

    interval: str = "(-inf, inf)"
    doc: str = ""
    optional: bool = False
    integer: bool = False

    def check(self, v, label: str) -> None:
        kind = "an integer" if self.integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (self.integer and not isinstance(v, int)):
            raise Fail(label, f"must be {kind}, got {_show(v)} ({_type_name(v)})")
        if not math.isfinite(v):
            raise Fail(label, f"must be a finite number, got {_show(v)}")
        lo_open, hi_open = self.interval.strip()[0] == "(", self.interval.strip()[-1] == ")"
        lo_text, hi_text = self.interval.strip()[1:-1].split(",")
        lo, hi = _bound(lo_text), _bound(hi_text)
        if v < lo or (lo_open and v == lo):
            raise Fail(label, f"must be {'>' if lo_open else '>='} {lo_text.strip()}, got {_show(v)}")
        if v > hi or (hi_open and v == hi):
            raise Fail(label, f"must be {'<' if hi_open else '<='} {hi_text.strip()}, got {_show(v)}")


def Int(interval: str = "(-inf, inf)", doc: str = "", optional: bool = False) -> Num:
    """An integer (a float such as 10.0 is refused) in `interval`."""
    return Num(interval, doc, optional, integer=True)


@dataclass(frozen=True)
class Bool:
    doc: str = ""
    optional: bool = False

    def check(self, v, label: str) -> None:
        if not isinstance(v, bool):
            raise Fail(label, f"must be true or false, got {_show(v)} ({_type_name(v)})")


@dataclass(frozen=True)
class Str:
    """A non-empty string; with `choices`, one of them (`noun` names what it is in the message)."""

    doc: str = ""
    optional: bool = False
    choices: tuple[str, ...] | None = None
    noun: str = ""

    def check(self, v, label: str) -> None:
        if not isinstance(v, str) or not v:
            raise Fail(label, f"must be a non-empty string, got {_show(v)} ({_type_name(v)})")
        if self.choices is not None and v not in self.choices:
            if self.noun:
                raise Fail(label, f"is an unknown {self.noun} {v!r} (known: {', '.join(self.choices)})")
            raise Fail(label, f"must be one of {', '.join(self.choices)}, got {v!r}")


@dataclass(frozen=True)
class List:
    """A list of `item`s: exactly `n` long (an int) or (min, max) long (max None: unbounded); `unique`:
    no repeats; `order` "<" (strictly increasing) or "<=" (e.g. [low, high]); `unique_by` a key of
    table items that must differ between them (e.g. objects' names)."""

    item: object
    n: int | tuple[int, int | None] = (0, None)
    doc: str = ""
    optional: bool = False
    unique: bool = False
    order: str | None = None
    unique_by: str | None = None

    def check(self, v, label: str, header: str = "") -> None:
        if not isinstance(v, list):
            raise Fail(label, f"must be a list, got {_show(v)} ({_type_name(v)})")
        lo, hi = (self.n, self.n) if isinstance(self.n, int) else self.n
        if len(v) < lo or (hi is not None and len(v) > hi):
            want = f"exactly {lo}" if lo == hi else f"at least {lo}" if hi is None else f"{lo} to {hi}"
            raise Fail(label, f"must have {want} entr{'y' if (hi if hi is not None else lo) == 1 else 'ies'}, got {len(v)}: {_show(v)}")
        for i, x in enumerate(v):
            if isinstance(self.item, Table):
                name = x.get("name") if isinstance(x, dict) else None
                self.item.check(x, "", f"[[{header}]] " + (repr(name) if isinstance(name, str) and name else f"#{i + 1}"))
            else:
                self.item.check(x, f"{label}[{i}]")
        if self.unique and len({json.dumps(x, sort_keys=True) for x in v}) != len(v):
            raise Fail(label, f"must not repeat an entry, got {_show(v)}")
        if self.unique_by is not None:
            names = [x.get(self.unique_by) for x in v]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise Fail(f"[[{header}]]", f"{self.unique_by}s must be unique; {', '.join(map(repr, dup))} appears more than once")
        if self.order is not None:
            bad = [i for i in range(1, len(v)) if not (v[i - 1] < v[i] if self.order == "<" else v[i - 1] <= v[i])]
            if bad:
                what = "strictly increasing" if self.order == "<" else "in increasing order ([low, high] with low <= high)"
                raise Fail(label, f"must be {what}, got {_show(v)}")


@dataclass(frozen=True)
class Table:
    """A table with the keys of `schema` (key -> spec; a spec with optional=False must be there) and no
    others. `check_extra(table, where)`: a further cross-key check once every key has passed (`where`
    is the table's label followed by a space, e.g. "[[objects]] 'cube' ")."""

    schema: dict
    doc: str = ""
    optional: bool = False
    check_extra: object = None

    def check(self, v, label: str, header: str = "") -> None:
        check_table(v, self.schema, header)
        if self.check_extra is not None:
            self.check_extra(v, _table_label(header) + " ")


@dataclass(frozen=True)
class Tables:
    """A table of named subtables ([agent_params.ur10], [actions.push]), each checked against `item`;
    `names`: the names allowed (None: any); `n`: (min, max) number of entries."""

    item: Table
    names: tuple[str, ...] | None = None
    doc: str = ""
    optional: bool = False
    n: tuple[int, int | None] = (0, None)

    def check(self, v, label: str, header: str = "") -> None:
        if not isinstance(v, dict):
            raise Fail(label, f"must be a table, got {_show(v)} ({_type_name(v)})")
        if self.names is not None:
            unknown = [k for k in v if k not in self.names]
            if unknown:
                raise Fail("", f"unknown table [{header}.{unknown[0]}] (known: {', '.join(f'[{header}.{k}]' for k in self.names)})")
        lo, hi = self.n
        if len(v) < lo or (hi is not None and len(v) > hi):
            raise Fail(label, f"must have at least {lo} [{header}.NAME] table{'s' if lo > 1 else ''}, got none" if not v
                        else f"must have {lo} to {hi} entries, got {len(v)}")
        for name, sub in v.items():
            self.item.check(sub, f"[{header}.{name}]", f"{header}.{name}")


def optional(spec):
    """The same spec, but the key may be left out."""
    return replace(spec, optional=True)


def _key_label(header: str, key: str) -> str:
    if not header:
        return key
    return f"{header} {key}" if header.startswith("[[") else f"[{header}] {key}"


def _table_label(header: str) -> str:
    if not header:
        return "the config"
    return header if header.startswith("[[") else f"[{header}]"


def _sub_header(header: str, key: str) -> str:
    if not header:
        return key
    return f"{header} {key}" if header.startswith("[[") else f"{header}.{key}"


def check_table(cfg, schema: dict, header: str = "") -> None:
    """Check a (nested) table against `schema` (see Num, Table, ...): no unknown keys, every required
    key present, every value of its type and in its range. Raises Fail; check_config turns it into
    ConfigError with the scenario's name in front."""
    if not isinstance(cfg, dict):
        raise Fail(_table_label(header), f"must be a table, got {_show(cfg)} ({_type_name(cfg)})")
    unknown = [k for k in cfg if k not in schema]
    if unknown:
        where = "at the top level" if not header else f"in {_table_label(header)}"
        raise Fail("", f"unknown key {unknown[0]!r} {where} (known: {', '.join(schema)})")
    for key, spec in schema.items():
        if key not in cfg:
            if not spec.optional:
                label = f"[{_sub_header(header, key)}]" if isinstance(spec, (Table, Tables)) else _key_label(header, key)
                raise Fail("", f"lacks {label}")
            continue
        value = cfg[key]
        if isinstance(spec, (Table, Tables)):
            spec.check(value, f"[{_sub_header(header, key)}]", _sub_header(header, key))
        elif isinstance(spec, List) and isinstance(spec.item, Table):
            spec.check(value, _key_label(header, key), _sub_header(header, key))
        else:
            spec.check(value, _key_label(header, key))


def check_value(v, spec, label: str) -> None:
    """Check one value against a spec outside a table walk (e.g. check_object); raises ConfigError."""
    try:
        spec.check(v, label)
    except Fail as err:
        raise ConfigError(str(err)) from None


# -- the keys every scenario shares ---------------------------------------------------------------------
AGENT_NAMES = tuple(AGENTS)
MOTION_S = "(0, 60]"  # s: a phase of the motion (a zero-length move is no motion)
WAIT_S = "[0, 60]"  # s: holding still (0: no wait)
# the two recordings of an agent's action (Agent.recorded_actions); the first is the default model channel
ACTION_CHANNELS = ("commanded", "measured")


def action_channel(cfg: dict) -> str:
    """Which recording a dataset's joints/<agent> holds (the config's action_channel, default commanded)."""
    return cfg.get("action_channel", ACTION_CHANNELS[0])

CAMERA = Table({
    "eye": optional(List(Num("[-10, 10]"), 3, "m, camera position")),
    "target": optional(List(Num("[-10, 10]"), 3, "m, the point it looks at (not the eye)")),
    "up": optional(List(Num("[-10, 10]"), 3, "image up direction, non-zero and not along eye -> target")),
    "fov_deg": optional(Num("(0, 180)", "deg, vertical field of view")),
    "near": optional(Num("(0, 10]", "m, near clipping plane (< far); the objects' tops lie beyond it")),
    "far": optional(Num("(0, 100]", "m, far clipping plane (> near); the table lies before it")),
}, "fixed depth camera (missing keys: CameraConfig's defaults)")

COMMON = {
    "scenario": Str("the scenario this file configures"),
    "agents": List(Str(choices=AGENT_NAMES, noun="agent"), (1, None), "agents that act, in this order", unique=True),
    "rollouts_per_object": Int("[1, 1000000]", "rollouts per (agent, action, object, ...)"),
    "T": Int("[10, 1000]", "time points each rollout is resampled onto"),
    "image_size": List(Int("[8, 512]"), 2, "[H, W] pixels of the depth image"),
    "camera": CAMERA,
    "action_channel": optional(Str(choices=ACTION_CHANNELS, doc="what joints/<agent> holds: the commanded motion "
                                   "(joint targets + closure command, the paper's action; default) or the measured one; "
                                   "the other is kept as <other>/<agent>")),
}


def noise(**extra) -> Table:
    """[noise]: per-rollout start pose variation, uniform in ±."""
    return Table({
        "xy": Num("[0, 0.2]", "m, object position noise (uniform in ±xy)"),
        "yaw": Num("[0, pi]", "rad, object yaw noise (uniform in ±yaw)"),
        **extra,
    })


PLACE = Table({"xy": List(Num("[-1, 1]"), 2, "m, nominal object start on the table (x, y)")})

# Object keys (affcli/sim/objects.py): the shape's size parameters (check_object says which shape needs
# which), material and pose. A scenario's [[objects]] schema (object_schema) takes those it honours.
OBJECT_KEYS = {
    "size": List(Num("(0, 2)"), 3, "box, cross: m, full extents (x, y, z)"),
    "thickness": Num("(0, 2)", "cross: m, width of its two bars (< the footprint)"),
    "radius": Num("(0, 2)", "cylinder, sphere, cone: m"),
    "length": Num("(0, 2)", "cylinder: m, along its axis"),
    "height": Num("(0, 2)", "cone: m"),
    "opening": Num("(0, 2)", "plate: m, side of the square well (< width)"),
    "width": Num("(0, 2)", "plate: m, side of the square plate"),
    "depth": Num("(0, 2)", "plate: m, its height above the table"),
    "density": Num("(0, 25000]", "kg/m^3 (the densest metal, osmium, is 22600)"),
    "mass": Num("(0, 1000]", "kg, replaces density x volume"),
    "friction": Num("[0, 10]", "lateral friction coefficient"),
    "rolling_friction": Num("[0, 1]", "m, PyBullet's rolling friction"),
    "spinning_friction": Num("[0, 1]", "m, PyBullet's spinning friction"),
    "color": List(Num("[0, 1]"), 4, "RGBA (the depth camera ignores it)"),
    "lying": Bool("cylinder: rests on its side, axis along x turned by the yaw"),
    "yaw_deg": Num("[-360, 360]", "deg, the object's own yaw about the vertical"),
    "yaw_noise": Num("[0, pi]", "rad, replaces [noise] yaw for this object"),
}
MATERIAL = ("density", "mass", "friction", "rolling_friction", "spinning_friction", "color")
POSE = ("lying", "yaw_deg", "yaw_noise")


def object_schema(shapes: tuple[str, ...], keys: tuple[str, ...], **tags) -> List:
    """The [[objects]] array of a scenario: name (unique), shape (one of `shapes`), split, the size
    parameters of those shapes, the OBJECT_KEYS in `keys`, and the scenario's own `tags` (key -> spec)."""
    from affcli.sim.objects import _REQUIRED, check_object

    params = list(dict.fromkeys(k for s in shapes for k in _REQUIRED[s]))
    schema = {
        "name": Str("unique name of the object"),
        "shape": Str(choices=shapes),
        "split": Str(choices=SPLITS, noun="split"),
        **{k: optional(OBJECT_KEYS[k]) for k in params + [k for k in keys if k not in params]},
        **tags,
    }

    def shape_check(obj: dict, where: str) -> None:
        try:
            check_object(obj, where)
        except ConfigError as err:
            raise Fail("", str(err)) from None

    return List(Table(schema, check_extra=shape_check), (1, None), unique_by="name")


def object_top(obj: dict) -> float:
    """Height of the object's highest point above the table when it rests in its default pose."""
    s = obj["shape"]
    if s in ("box", "cross"):
        return obj["size"][2]
    if s == "cylinder":
        return 2 * obj["radius"] if obj.get("lying", False) else obj["length"]
    if s == "sphere":
        return 2 * obj["radius"]
    if s == "cone":
        return obj["height"]
    return obj["depth"]  # plate


def object_reach(obj: dict) -> float:
    """Horizontal radius of the object about its centre at any yaw (circumscribed circle), m."""
    s = obj["shape"]
    if s == "box":
        return math.hypot(obj["size"][0], obj["size"][1]) / 2.0
    if s == "cross":
        return math.hypot(max(obj["size"][:2]), obj["thickness"]) / 2.0
    if s == "cylinder":
        return math.hypot(obj["length"] / 2.0, obj["radius"]) if obj.get("lying", False) else obj["radius"]
    if s == "plate":
        return obj["width"] / math.sqrt(2.0)
    return obj["radius"]  # sphere, cone


def place_xy(cfg: dict) -> tuple[float, float]:
    """The nominal object start on the table ([place] xy, default the origin)."""
    x, y = cfg.get("place", {}).get("xy", [0.0, 0.0])
    return float(x), float(y)


def check_on_table(cfg: dict, what: str, xy, radius: float) -> None:
    """ConfigError (as Fail) unless the disc of `radius` about `xy` lies on the table top."""
    from affcli.sim.world import WorldConfig

    wc = WorldConfig()
    for axis, name in ((0, "x"), (1, "y")):
        c, h = wc.table_center_xy[axis], wc.table_half_extents[axis]
        lo, hi = xy[axis] - radius, xy[axis] + radius
        if lo < c - h or hi > c + h:
            raise Fail("", f"{what} would reach {name} = [{lo:.3g}, {hi:.3g}] m, off the table ({name} in [{c - h:g}, {c + h:g}] m)")


def _check_scene(cfg: dict) -> None:
    """Cross-key checks of what every scenario shares: every object (with its position noise) stays on
    the table, the camera (above the table) renders a usable view of the place where the objects
    stand, and every object's top lies beyond its near plane."""
    x, y = place_xy(cfg)
    for obj in cfg["objects"]:
        check_on_table(cfg, f"[[objects]] {obj['name']!r} (with [noise] xy)", (x, y), cfg["noise"]["xy"] + object_reach(obj))
    cam = camera(cfg)
    problem = camera_problem(cam)
    if problem is not None:
        raise Fail("[camera]", problem)
    if cam.eye[2] <= 0.0:
        raise Fail("[camera]", f"eye {list(cam.eye)} must be above the table top (z > 0)")
    depth, inside = view_of(cam, [x, y, 0.0])
    if not inside:
        raise Fail("[camera]", f"does not see the objects' place ({x:g}, {y:g}) on the table: it is outside the field of view")
    if not cam.near < depth < cam.far:
        raise Fail("[camera]", f"sees the table at the objects' place at depth {depth:.3g} m, "
                   f"outside near..far = {cam.near:g}..{cam.far:g} m")
    for obj in cfg["objects"]:
        top = object_top(obj)
        d, _ = view_of(cam, [x, y, top])
        if d <= cam.near:
            raise Fail(f"[[objects]] {obj['name']!r}", f"is {top:g} m tall: its top lies at depth {d:.3g} m, "
                       f"not beyond the camera's near plane ({cam.near:g} m)")


def scenario_name(mod: ModuleType) -> str:
    return mod.__name__.rsplit(".", 1)[-1]


def check_common(cfg: dict, mod: ModuleType) -> None:
    """Validate a scenario config against the shared schema (COMMON) plus the module's `SCHEMA`, then
    the shared cross-key checks (camera, table) and the module's `check(cfg)`. Raises ConfigError
    "SCENARIO config: KEY PATH problem" (e.g. "insert config: [rod] side must be > 0, got -0.02")."""
    name = scenario_name(mod)
    schema = {**COMMON, "scenario": Str(choices=(name,)), **mod.SCHEMA}
    try:
        check_table(cfg, schema)
        _check_scene(cfg)
        mod.check(cfg)
    except Fail as err:
        raise ConfigError(f"{name} config: {err}") from None


def require(cfg: dict, scenario: str, table: str | None, keys) -> None:
    """ConfigError naming the first of `keys` missing from the config (or from its [table])."""
    where = cfg if table is None else cfg.get(table)
    if not isinstance(where, dict):
        raise ConfigError(f"{scenario} config lacks [{table}]")
    for key in keys:
        if key not in where:
            raise ConfigError(f"{scenario} config lacks {key!r}" if table is None else f"{scenario} config lacks [{table}] {key}")


def camera(cfg: dict) -> CameraConfig:
    return CameraConfig.from_dict({**cfg["camera"], "size": tuple(cfg["image_size"])})


def object_start(cfg: dict, rng: np.random.Generator, obj: dict) -> tuple[np.ndarray, float]:
    """Start position (resting on the table) and yaw of the object: the config's nominal place
    (`[place] xy`, default the origin) plus uniform noise of ±`noise.xy` (m) and ±`noise.yaw` (rad;
    an object's own `yaw_noise` replaces the latter)."""
    from affcli.sim.objects import rest_height

    n = cfg["noise"]
    xy = np.asarray(cfg.get("place", {}).get("xy", [0.0, 0.0]), dtype=float) + rng.uniform(-n["xy"], n["xy"], size=2)
    yaw_noise = obj.get("yaw_noise", n["yaw"])
    yaw = float(rng.uniform(-yaw_noise, yaw_noise))
    return np.array([xy[0], xy[1], rest_height(obj)]), yaw


SETTLE_STEPS = 24  # physics steps between placing an object and taking its picture


def place_object(world, obj: dict, pose) -> int:
    """Create the object at the start pose (x, y, z, yaw about the vertical) and let it settle.

    The pose is rounded to float32 first, as datasets store it, so that a stored `object_pose`
    rebuilds exactly the start state of its rollout (e.g. to replay a demonstration with a robot)."""
    from affcli.sim.objects import create_object, rest_orientation

    x, y, z, yaw = (float(v) for v in np.asarray(pose, dtype=np.float32))
    body = create_object(world, obj, [x, y, z], rest_orientation(world.p, obj, yaw))
    world.step(SETTLE_STEPS)
    return body


def item_seed(seed: int, index: int) -> int:
    """A rollout's own seed: a pure function of the run seed and its index (so order, workers and
    resumption never change what a rollout does)."""
    h = hashlib.sha256(f"affcli:{seed}:{index}".encode()).digest()
    return int.from_bytes(h[:8], "little") & 0x7FFF_FFFF_FFFF_FFFF


def resample(samples: np.ndarray, T: int) -> np.ndarray:
    """(n, d) samples at uniform ticks over [0, 1] -> (T, d) at t = linspace(0, 1, T)."""
    n = samples.shape[0]
    if n == 1:
        return np.repeat(samples, T, axis=0)
    src = np.linspace(0.0, 1.0, n)
    dst = np.linspace(0.0, 1.0, T)
    return np.stack([np.interp(dst, src, samples[:, j]) for j in range(samples.shape[1])], axis=1)


def agent_table(cfg: dict) -> dict[str, dict]:
    """Manifest entry per agent: joint names, limits, actions (the codes index manifest['actions'])."""
    from affcli.sim.urdf import joint_limits

    out = {}
    for name in cfg["agents"]:
        spec: AgentSpec = get_agent(name)
        lower, upper = joint_limits(spec.composition, spec.arm_joints)
        out[name] = {
            "dof": spec.dof,
            "joints": [*spec.arm_joints, "gripper_closure"],
            "lower": [*lower, 0.0],
            "upper": [*upper, 1.0],
            "description": spec.description,
        }
    return out
