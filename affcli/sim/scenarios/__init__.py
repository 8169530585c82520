"""Scenario registry: each experiment of the paper is one module with a data file beside it.

A scenario module defines `OUTCOMES` (outcome names), `ACTIONS` (action names), `EFFECT` (name, units,
dim), `SCHEMA` (its config keys beyond common.COMMON: key -> spec with type, range and meaning; see
common.check_table), `check(cfg)` for cross-key checks once the schema holds, `plan(cfg) -> list[dict]` (the rollouts to collect, in a
fixed order) and `run(world, cfg, item, rng, agents) -> Rollout` (one rollout, real physics; `agents`
loads an AgentSpec into the world). Optional: `EXTRAS` {name: per-row shape} of scenario arrays,
`TUPLE_BY` (the keys that form one affordance tuple, default object and outcome) and
`manifest_entries(cfg) -> dict` (extra manifest tables, e.g. roll's direction names).

Executing a given action (affcli/execution/): `execute(world, cfg, item, rng, agents, action, duration=None)
-> Rollout` rebuilds the start state of `item` from `rng` (a stored rollout's own seed gives its start
exactly: `run` draws the start first), plays `action` ((T, dof) of item's agent on normalised time)
instead of the script, over `duration` s (a timed model's prediction) or, when None, over the
scenario's own (the script's, or move's read off the action), guarded like the script, and measures
it as `run` does. `item_extras(extras) -> dict`
(optional) reads the plan item's further keys back from a stored row.
"""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path
from types import ModuleType

from affcli.errors import ConfigError

SCENARIOS = ("insert", "grasp", "roll", "move")
_DIR = Path(__file__).parent


def available() -> list[str]:
    return [s for s in SCENARIOS if (_DIR / f"{s}.toml").exists()]


def module(name: str) -> ModuleType:
    if name not in available():
        raise ConfigError(f"unknown scenario {name!r}; available: {', '.join(available())}")
    return importlib.import_module(f"affcli.sim.scenarios.{name}")


def load_config(name: str, path: str | Path | None = None) -> dict:
    """The scenario's shipped config, or a user's TOML file (which must name the same scenario),
    validated (check_config): unknown keys, wrong types and out-of-range values are a ConfigError."""
    src = Path(path) if path is not None else _DIR / f"{name}.toml"
    if path is not None and not src.is_file():
        raise ConfigError(f"config file {src} " + ("is a folder, not a TOML file" if src.is_dir() else "does not exist"))
    try:
        cfg = tomllib.loads(src.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"config {src}: not valid TOML: {err}") from None
    if cfg.get("scenario") != name:
        raise ConfigError(f"config {src} is for scenario {cfg.get('scenario')!r}, not {name!r}")
    try:
        check_config(name, cfg)
    except ConfigError as err:
        raise ConfigError(f"{err} (in {src})" if path is not None else str(err)) from None
    return cfg


def check_config(name: str, cfg: dict) -> None:
    """Validate an already loaded config of scenario `name` (a TOML file's, or a dataset manifest's
    `config`, i.e. after collect's overrides): ConfigError "NAME config: KEY problem" on the first
    problem. Every shipped config passes unchanged."""
    from affcli.sim.scenarios.common import check_common

    mod = module(name)
    if not isinstance(cfg, dict):
        raise ConfigError(f"{name} config: must be a table, got {type(cfg).__name__}")
    check_common(cfg, mod)
