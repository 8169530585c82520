"""What `affcli execute` asks: one query per held-out source rollout of the store. Each holds what the
model is given (the rollout's object image and effect, or another agent's action), what is
requested (the rollout's effect), the seed that rebuilds its start state, and the outcome the target
agent's own recordings show for that object: the outcome its executed action should have."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affcli.data.tuples import Rollouts, key_column, tuple_keys
from affcli.errors import InputError
from affcli.execution.config import ExecuteConfig


@dataclass
class Query:
    row: int  # the source rollout's row in the store
    object: int  # its object (index into the manifest's objects)
    source_agent: str  # the agent of the source rollout
    source_outcome: str
    expected: str  # the outcome the target agent's recordings have for this object and tuple keys
    expected_share: float  # the share of those recordings with that outcome (1: they all agree)
    given: dict  # the model's input: "object" (H, W) m, trajectories as (t (n,), y (n, d))
    effect: np.ndarray  # (T, d) the source rollout's effect: what the executed action should cause
    seed: int  # the source rollout's own seed: rebuilds its start state


def source_rows(ro: Rollouts, ec: ExecuteConfig, trained_objects: list[int] | None = None) -> np.ndarray:
    """The held-out rows that give queries: the rollouts the model never trained on (the store's
    held-out split, and every object outside `trained_objects`, a run's object subset), of the
    source agent, or (an effect source) of every agent; `--index` picks one row (which must be such a
    row), `--limit` spreads N over them."""
    trained = ro.train_mask()
    if trained_objects is not None:
        trained &= np.isin(ro.object, trained_objects)
    held = ~trained
    if ec.source not in ("effect", "object+effect"):
        held &= ro.agent == ro.agents.index(ec.source)
    rows = np.flatnonzero(held)
    if ec.index is not None:
        if not 0 <= ec.index < ro.n:
            raise InputError(f"--index {ec.index} is out of range: the store has rows 0..{ro.n - 1}")
        if ec.index not in rows:
            raise InputError(f"--index {ec.index} is not a held-out rollout"
                             + ("" if ec.source in ("effect", "object+effect") else f" of {ec.source}")
                             + f" (held-out rows: {_ranges(rows)})")
        return np.array([ec.index])
    if not len(rows):
        raise InputError(f"{ro.path} has no held-out rollouts" + ("" if ec.source in ("effect", "object+effect") else f" of {ec.source}")
                         + ": execution queries the held-out split")
    if ec.limit is not None and ec.limit < len(rows):
        rows = rows[np.unique(np.linspace(0, len(rows) - 1, ec.limit).round().astype(int))]
    return rows


def _ranges(rows: np.ndarray) -> str:
    return f"{rows[0]}..{rows[-1]} ({len(rows)} rows)" if len(rows) else "none"


def expected_outcome(ro: Rollouts, row: int, agent: str) -> tuple[str, float]:
    """The outcome `agent`'s executed action should have for the source `row`, and the share of the
    agent's recordings that back it. The agent's recordings of the row's object (and of its tuple
    keys other than the outcome, e.g. roll's direction) are what it can do there: the row's own
    outcome (the requested effect) if some of them have it, otherwise their most common outcome (a
    Baxter asked to lift a box too wide for its hand should fail, as it always did). The row's own
    outcome where the agent has no such recording (a tuple of one rollout, as move's)."""
    outcomes = ro.manifest["outcomes"]
    keys = [k for k in tuple_keys(ro) if k not in ("outcome", "rollout")]
    if "object" not in keys:
        keys.append("object")
    same = ro.agent == ro.agents.index(agent)
    everything = np.arange(ro.n)
    for k in keys:
        same &= key_column(ro, k, everything) == key_column(ro, k, np.array([row]))[0]
    if not same.any():
        return outcomes[int(ro.outcome[row])], 1.0
    counts = np.bincount(ro.outcome[same], minlength=len(outcomes))
    code = int(ro.outcome[row]) if counts[ro.outcome[row]] > 0 else int(counts.argmax())
    return outcomes[code], float(counts[code] / counts.sum())


def build_queries(ro: Rollouts, seeds: np.ndarray, ec: ExecuteConfig, trained_objects: list[int] | None = None) -> list[Query]:
    """One query per source row: `ec.obs` observation points of each given trajectory at random
    times (seeded by ec.seed and the row, as reproducible as `affcli eval`'s draws)."""
    T = ro.effect.shape[1]
    out = []
    for r in source_rows(ro, ec, trained_objects):
        rng = np.random.default_rng([ec.seed, int(r)])
        given: dict = {}
        for name in ec.given:
            if name == "object":
                given[name] = ro.depth[r]
                continue
            y = ro.effect[r] if name == "effect" else ro.joints[name][r]
            idx = np.sort(rng.choice(T, size=min(ec.obs, T), replace=False)) if ec.obs < T else np.arange(T)
            given[name] = (idx / (T - 1), y[idx])
        expected, share = expected_outcome(ro, int(r), ec.agent)
        out.append(Query(int(r), int(ro.object[r]), ro.agents[int(ro.agent[r])], ro.manifest["outcomes"][int(ro.outcome[r])],
                         expected, share, given, ro.effect[r], int(seeds[r])))
    return out
