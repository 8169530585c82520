"""Scenario registry: each experiment of the paper is one module with a data file beside it.

A scenario module defines `OUTCOMES` (outcome names), `ACTIONS` (action names), `EFFECT` (name, units,
dim), `check(cfg)` for its own config keys, `plan(cfg) -> list[dict]` (the rollouts to collect, in a
fixed order) and `run(world, cfg, item, rng, agents) -> Rollout` (one rollout, real physics; `agents`
loads an AgentSpec into the world). Optional: `EXTRAS` {name: per-row shape} of scenario arrays,
`TUPLE_BY` (the keys that form one affordance tuple, default object and outcome) and
`manifest_entries(cfg) -> dict` (extra manifest tables, e.g. roll's direction names).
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
    """The scenario's shipped config, or a user's TOML file (which must name the same scenario)."""
    src = Path(path) if path is not None else _DIR / f"{name}.toml"
    if path is not None and not src.is_file():
        raise ConfigError(f"config file {src} does not exist")
    try:
        cfg = tomllib.loads(src.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"config {src}: not valid TOML: {err}") from None
    if cfg.get("scenario") != name:
        raise ConfigError(f"config {src} is for scenario {cfg.get('scenario')!r}, not {name!r}")
    return cfg
