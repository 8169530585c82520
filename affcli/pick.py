"""Resolving an ambiguous query by choosing one valid action (`--pick` of `affcli query` and
`affcli execute`).

Roll's UR10 pushes an object with its fingers or with its palm. Given only the object and the KUKA's
push, both fit, and the model's answer is their blurred mean: flagged ambiguous, and when executed it
often pushes with neither. A pick turns the ambiguity into a decision:

1. the effect to reach: the given effect, or the model's effect from the given channels;
2. the candidates: the agent's recorded training actions, one per tuple and action (each one a
   trajectory a robot ran);
3. the model predicts, for each candidate, its effect on this object (object image + candidate),
   and keeps the candidate whose predicted effect is nearest to the one to reach (RMS, normalised);
4. the answer is the agent's action generated from the given channels plus `obs` points of that
   candidate: one sharp alternative, adapted to this object by the model, and the picked candidate
   (its row and action name) is reported.

The forward check of step 3 is the same one that tells whether the agent can cause the effect at
all (the feasibility of `--want`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affcli.data.tuples import Rollouts, key_column, tuple_keys
from affcli.query import ChannelResult, Predictor

MAX_CANDIDATES = 256  # recorded actions tried per agent (evenly spread when the store has more groups)


@dataclass
class Picked:
    result: ChannelResult  # the picked action (mean, std) in physical units
    row: int  # the candidate's row in the store
    action: str  # its action name
    effect_distance: float  # RMS (normalised) between its predicted effect and the effect to reach


def candidates(ro: Rollouts, agent: str, trained_objects: list[int] | None = None) -> np.ndarray:
    """Rows of `agent`'s recorded training actions, one per (tuple, action): the alternatives a pick
    chooses from."""
    rows = ro.train_mask() & (ro.agent == ro.agents.index(agent))
    if trained_objects is not None:
        rows &= np.isin(ro.object, trained_objects)
    rows = np.flatnonzero(rows)
    keys = tuple_keys(ro)  # move's tuples are single rollouts: each is a candidate
    table = np.stack([key_column(ro, k, rows) for k in keys] + [ro.action[rows]], axis=1)
    _, first = np.unique(table, axis=0, return_index=True)
    picked = rows[np.sort(first)]
    if len(picked) > MAX_CANDIDATES:
        picked = picked[np.linspace(0, len(picked) - 1, MAX_CANDIDATES).round().astype(int)]
    return picked


def _observe(y: np.ndarray, obs: int) -> tuple[np.ndarray, np.ndarray]:
    """`obs` evenly spaced points of a (T, d) trajectory (start and end included)."""
    idx = np.unique(np.linspace(0, len(y) - 1, max(obs, 2)).round().astype(int))
    return idx / (len(y) - 1), y[idx]


def pick(p: Predictor, given: dict, agent: str, ro: Rollouts, rows: np.ndarray, obs: int = 5) -> Picked:
    """One valid action of `agent` for the query `given` (see the module text); `rows`: the
    candidates (`candidates`)."""
    T = p.channels.T
    effect = given.get("effect")
    if not (isinstance(effect, np.ndarray) and effect.shape[0] == T):  # observations only, or no effect
        effect = p.predict(given, want=["effect"])["effect"].mean  # the model's effect from what is given
    target = p.norm.norm("effect", np.asarray(effect))  # (T, d)
    forward = [{**({"object": given["object"]} if "object" in given else {}), agent: ro.joints[agent][r]} for r in rows]
    effects = np.stack([p.norm.norm("effect", q["effect"].mean) for q in p.predict_many(forward, want=["effect"], T=T)])
    dist = np.sqrt(((effects - target[None]) ** 2).mean(axis=(1, 2)))  # (n,)
    best = int(np.argmin(dist))
    row = int(rows[best])
    result = p.predict({**given, agent: _observe(ro.joints[agent][row], obs)}, want=[agent])[agent]
    return Picked(result, row, ro.manifest["actions"][int(ro.action[row])], float(dist[best]))
