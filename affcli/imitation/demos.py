"""Demonstrations: the rows of a `move --demos` store as the model (image, effect) and the simulator
(the placed pose, which rebuilds the start state) need them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affcli.errors import InputError


@dataclass
class Demo:
    """One demonstration as the model and the simulator need it."""

    index: int
    object: str
    params: dict  # manifest object params (shape, sizes, action = push/strike, ...)
    pose: np.ndarray  # (4,) x, y, z, yaw as placed: rebuilds the start state exactly
    depth: np.ndarray  # (H, W) m, the object before the action
    effect: np.ndarray  # (T, 3) m, the object's displacement on normalised time

    @property
    def kind(self) -> str:
        return self.params["action"]  # push (non-rollable) or strike (rollable)


def load_demos(path: Path) -> tuple[list[Demo], dict]:
    """The demo store's rows as `Demo`s, and its scenario config (the manifest's `config`: the move
    scenario's TOML as collected). StoreError/InputError on a missing or foreign store."""
    from affcli.data.tuples import load_rollouts

    path = Path(path)
    ro = load_rollouts(path)
    m = ro.manifest
    if m.get("scenario") != "move" or "object_pose" not in ro.extras:
        raise InputError(f"{path} is a {m.get('scenario')!r} store; imitation needs a `move` store (`affcli collect move --demos`)")
    demos = [Demo(i, m["objects"][int(c)]["name"], m["objects"][int(c)]["params"], ro.extras["object_pose"][i],
                  ro.depth[i], ro.effect[i].astype(float)) for i, c in enumerate(ro.object)]
    return demos, m["config"]


def select(demos: list[Demo], index: int | None, all_: bool, store) -> list[Demo]:
    """The demos a command imitates: all of them, or the one at `index` (default 0)."""
    if all_:
        return demos
    index = 0 if index is None else index
    if not 0 <= index < len(demos):
        raise InputError(f"--index {index} is out of range: {store} holds {len(demos)} demos (0..{len(demos) - 1})")
    return [demos[index]]
