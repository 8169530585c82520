"""The simulator side of `affcli execute`: for each query, the scenario's own `execute` rebuilds the
source rollout's start state from its seed, plays the generated action (brought within the agent's
joint limits, and reported when it had to be), guarded like the scripted motion, and measures it
with the scenario's own rule (inserted, lifted, rolled, reached). One world for all queries."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from affcli.execution.queries import Query
from affcli.imitation.generate import Clip, clip_to_limits
from affcli.sim.scenarios.common import resample


@dataclass
class Executed:
    """One query, generated and executed."""

    row: int
    object: str
    source_agent: str
    source_outcome: str
    expected: str
    expected_share: float
    action: str  # the target agent's action whose time base the playback takes (the nearest recorded one)
    mean_std: float | None  # the generated action's mean predicted std, normalised (None: a model without one)
    ambiguous: bool
    clip: Clip
    outcome: str  # what the executed action did, by the scenario's own measurement
    effect_rms: float  # RMS of the executed effect against the requested one, physical units
    final_error: float  # norm of the final effect sample's difference (m or N)
    picked: int | None = None  # --pick: the row of the recorded action the executed one was picked by
    feasible: bool | None = None  # the model's prediction beforehand that the action causes the requested effect
    duration: float | None = None  # s it was played over: a timed model's prediction (None: the scenario's own)

    @property
    def success(self) -> bool:
        return self.outcome == self.expected

    @property
    def requested(self) -> bool:
        """The executed action caused the requested outcome (the source rollout's)."""
        return self.outcome == self.source_outcome


def nearest_action(ro, agent: str, q: np.ndarray, scale: np.ndarray) -> str:
    """The action (name) of `agent`'s training rollout nearest to the trajectory q (T, dof), RMS in
    units of `scale` (the normaliser's std): which of its scripted actions the generated one is (roll's
    UR10 has two, of different durations)."""
    rows = np.flatnonzero((ro.agent == ro.agents.index(agent)) & ro.train_mask())
    codes = np.unique(ro.action[rows])
    if len(codes) == 1:
        return ro.manifest["actions"][int(codes[0])]
    d = (((ro.joints[agent][rows] - q[None]) / scale) ** 2).mean(axis=(1, 2))
    return ro.manifest["actions"][int(ro.action[rows[int(np.argmin(d))]])]


def limits(manifest: dict, agent: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(lower, upper, names) of the agent's joints + closure, from the store's agent table."""
    a = manifest["agents"][agent]
    return np.array(a["lower"], float), np.array(a["upper"], float), list(a["joints"])


def execute_queries(ro, queries: list[Query], actions: list[np.ndarray], agent: str, stds: list[float | None],
                    ambiguous: list[bool], scale: np.ndarray, picked: list[int | None], feasible: list[bool | None],
                    progress=None, durations: list[float | None] | None = None) -> list[Executed]:
    """Execute each generated action (T, dof) of `agent` from its query's start state, over its
    `durations` entry (s: a timed model's prediction) or, where None, the scenario's own."""
    durations = durations or [None] * len(actions)
    from affcli.sim import scenarios
    from affcli.sim.control import AgentFactory
    from affcli.sim.world import World

    manifest = ro.manifest
    cfg, mod = manifest["config"], scenarios.module(manifest["scenario"])
    lower, upper, names = limits(manifest, agent)
    objects, outcomes, T = [o["name"] for o in manifest["objects"]], manifest["outcomes"], ro.effect.shape[1]
    world = World()
    agents = AgentFactory(world)
    out: list[Executed] = []
    try:
        for k, (q, action) in enumerate(zip(queries, actions)):
            played, clip = clip_to_limits(np.asarray(action, float), lower, upper, names)
            name = nearest_action(ro, agent, played, scale)
            extras = {key: v[q.row] for key, v in ro.extras.items()}
            item = {"agent": agent, "action": name, "object": q.object, "rep": 0,
                    **(mod.item_extras(extras) if hasattr(mod, "item_extras") else {})}
            world.reset()
            rollout = mod.execute(world, cfg, item, np.random.default_rng(q.seed), agents.load, played, durations[k])
            agents.release()
            effect = resample(rollout.effect, T)
            out.append(Executed(q.row, objects[q.object], q.source_agent, q.source_outcome, q.expected, q.expected_share, name,
                                stds[k], ambiguous[k], clip, outcomes[rollout.outcome],
                                float(np.sqrt(np.mean((effect - q.effect) ** 2))), float(np.linalg.norm(effect[-1] - q.effect[-1])),
                                picked[k], feasible[k], durations[k]))
            if progress is not None:
                progress(k + 1, len(queries))
    finally:
        world.close()
    return out
