"""The paper's blend (§III-B): which channels a sample is given (channel dropping in training) and
the convex weights that combine their latents into L^F. Used by training batches
(affcli/data/sampler.py) and by queries (affcli/query.py), so both blend the same way."""

from __future__ import annotations

import numpy as np

from affcli.errors import InputError

NON_AGENT = ("object", "effect")  # the channels that are not an agent's action


def agent_columns(names: list[str]) -> np.ndarray:
    """(C,) bool: which channels (in the model's order) are agents' actions."""
    return np.array([n not in NON_AGENT for n in names])


def drop_channels(present: np.ndarray, keep_prob: float, rng: np.random.Generator) -> np.ndarray:
    """(B, C) bool: the channels each training sample is given. Each present channel is kept with
    keep_prob; a sample that would keep none keeps one present channel at random, so that every
    non-empty subset of a tuple's channels is trained on. Draws two (B, C) uniforms from rng."""
    B, C = present.shape
    keep = present & (rng.random((B, C)) < keep_prob)
    none = ~keep.any(axis=1)
    forced = np.argmax(rng.random((B, C)) * present, axis=1)  # a random present channel
    keep[none, forced[none]] = True
    return keep


def blend_weights(given: np.ndarray, agent_cols: np.ndarray, raw: np.ndarray | None = None) -> np.ndarray:
    """Per-channel weights of the paper's two-level convex blend, for rows of given channels.

    given: (B, C) bool. agent_cols: (C,) bool, the agent channels. raw: (B, C) positive numbers
    (random for training); None gives the query-time equal weights. Agents are combined into L^a
    with weights raw_r / sum(raw_agents); then L^F = p^a L^a + p^e L^e + p^o L^o with the groups'
    raw numbers (the action group uses the mean raw of its agents) normalised over present groups.
    Returns (B, C) float32 weights that sum to 1 over each row's given channels.
    """
    raw = np.ones(given.shape) if raw is None else raw
    r = np.where(given, raw, 0.0)
    agents = r * agent_cols
    n_agents = (given & agent_cols).sum(axis=1, keepdims=True)
    agent_total = agents.sum(axis=1, keepdims=True)
    p_r = np.divide(agents, agent_total, out=np.zeros_like(agents), where=agent_total > 0)
    group_action = np.divide(agent_total, n_agents, out=np.zeros_like(agent_total), where=n_agents > 0)
    others = r * ~agent_cols  # object and effect are groups of their own
    total = others.sum(axis=1, keepdims=True) + group_action
    if (total <= 0).any():
        raise InputError("a sample has no given channel to blend")
    return ((others + group_action * p_r) / total).astype(np.float32)
