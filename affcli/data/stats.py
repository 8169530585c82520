"""Per-channel statistics of a dataset store, computed once at finalize and kept in the manifest
(normalisation and `dataset validate` read them)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

STD_FLOOR = 1e-6

if TYPE_CHECKING:  # annotations only: the store imports this module
    from affcli.data.store import ArraySpec



def compute_stats(store) -> dict[str, Any]:
    """Per-channel mean/std/min/max over committed rows, for normalisation.

    effect: per dim over rows x time; joints/<agent>: per dof over that agent's rows only;
    depth: scalars over all pixels. std is floored at 1e-6 so that dividing by it is safe.
    """
    specs = store.specs
    agents = list(store.manifest["agents"])
    stats: dict[str, Any] = {}
    if "effect" in specs:
        dim = specs["effect"].shape[-1]
        stats["effect"] = _channel_stats((block for _, block in store.blocks("effect")), dim)
    if "depth" in specs:
        pixels = (block.reshape(-1, 1) for _, block in store.blocks("depth"))
        stats["depth"] = _channel_stats(pixels, 1, scalar=True)
    for code, agent in enumerate(agents):
        name = f"joints/{agent}"
        if name not in specs:
            continue

        def own_rows(name: str = name, code: int = code) -> Iterator[np.ndarray]:
            # Padded layout: keep only this agent's rows; the others are zeros.
            for start, block in store.blocks(name):
                codes = store.read("agent", slice(start, start + len(block)))
                yield block[codes == code]

        stats[name] = _channel_stats(own_rows(), specs[name].shape[-1])
    return stats


def _channel_stats(blocks: Iterator[np.ndarray], channels: int, scalar: bool = False) -> dict[str, Any]:
    """Stats per channel (last axis) over a stream of blocks (..., C); float64 sums keep precision."""
    count, total, total_sq = 0, None, None
    lo, hi = None, None
    for block in blocks:
        if block.size == 0:
            continue
        flat = block.reshape(-1, block.shape[-1]).astype(np.float64)  # (rows*time, C)
        count += len(flat)
        total = flat.sum(0) if total is None else total + flat.sum(0)
        total_sq = (flat**2).sum(0) if total_sq is None else total_sq + (flat**2).sum(0)
        lo = flat.min(0) if lo is None else np.minimum(lo, flat.min(0))
        hi = flat.max(0) if hi is None else np.maximum(hi, flat.max(0))
    if count == 0:
        # No rows (e.g. an agent that never acted): identity normalisation.
        mean, std = np.zeros(channels), np.ones(channels)
        lo, hi = np.zeros(channels), np.zeros(channels)
    else:
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean**2, 0.0))
    std = np.maximum(std, STD_FLOOR)

    def out(v: np.ndarray) -> Any:
        return float(v[0]) if scalar else [float(x) for x in v]

    return {"mean": out(mean), "std": out(std), "min": out(lo), "max": out(hi), "count": int(count)}


def stats_problems(stats: Any, specs: dict[str, ArraySpec]) -> list[str]:
    if not isinstance(stats, dict) or not stats:
        return ["stats are missing (finalize computes them)"]
    problems = []
    for name in specs:
        if (name == "effect" or name == "depth" or name.startswith("joints/")) and name not in stats:
            problems.append(f"stats lack {name!r}")
    for name, entry in stats.items():
        values = _numbers(entry)
        if not values or not all(math.isfinite(v) for v in values):
            problems.append(f"stats for {name!r} are empty or not finite")
    return problems


def _numbers(obj: Any) -> list[float]:
    if isinstance(obj, bool):
        return []
    if isinstance(obj, int | float):
        return [float(obj)]
    if isinstance(obj, dict):
        return [v for value in obj.values() for v in _numbers(value)]
    if isinstance(obj, list):
        return [v for value in obj for v in _numbers(value)]
    return []
