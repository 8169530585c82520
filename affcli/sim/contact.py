"""How hard an agent touches an object: the largest hand-object contact force of a rollout and how
deep the object was pressed into the table, measured from PyBullet's contact points (the force an
F/T sensor or a tactile skin would report, not a label). Every scenario records both per rollout
(extras `max_contact_force`, `table_penetration`), so that a motion that presses an object into the
table or squeezes it beyond the guard's force shows in the data and in docs/scenarios.md.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

# the extras every scenario adds to its EXTRAS (name -> per-row shape)
CONTACT_EXTRAS = {"max_contact_force": (1,), "table_penetration": (1,)}


def mean(values) -> float:
    """np.mean of a short sequence, to the bit (numpy's sum, then one division), at a fraction of
    np.mean's call overhead (this runs at every physics step)."""
    return float(np.add.reduce(np.asarray(values, dtype=float))) / len(values)


@dataclass
class ContactMonitor:
    """Attach with `watch(agent, body)`. The force is the total normal force between the agent's links
    and the object, averaged over each control tick (as a force sensor's filter would: a single
    240 Hz step of an impact is an impulse, not a force the motion holds), and its maximum kept.
    The penetration is the deepest overlap (m, >= 0) of the object with the table at any physics step."""

    p: object
    cid: int
    agent_body: int
    body: int
    table: int
    _acc: list[float] = field(default_factory=list)
    _recent: deque = field(default_factory=lambda: deque(maxlen=4))  # the last physics steps' forces
    max_force: float = 0.0  # N
    penetration: float = 0.0  # m
    touching: bool = False  # whether the hand touched the object at the last physics step

    def substep(self) -> None:
        # one query for all the object's contacts, split by partner: the same points in the same order
        # (PyBullet walks the same contact manifolds) as one query for the hand and one for the table
        force, deepest, self.touching = 0, None, False
        for c in self.p.getContactPoints(self.body, physicsClientId=self.cid):
            if c[2] == self.agent_body:
                force += c[9]
                self.touching = True
            elif c[2] == self.table and (deepest is None or c[8] < deepest):
                deepest = c[8]
        self._acc.append(float(force))
        self._recent.append(self._acc[-1])
        if deepest is not None:
            self.penetration = max(self.penetration, -deepest)

    def force_now(self) -> float:
        """The hand-object force now, filtered like the tick average (mean of the last 4 physics
        steps, one control tick at 240 / 60 Hz): what a guarded move compares with its limit."""
        return mean(self._recent) if self._recent else 0.0

    def tick(self) -> None:
        if self._acc:
            self.max_force = max(self.max_force, mean(self._acc))
            self._acc.clear()

    def extras(self) -> dict[str, np.ndarray]:
        return {"max_contact_force": np.array([self.max_force], np.float32),
                "table_penetration": np.array([self.penetration], np.float32)}


def watch(agent, body: int) -> ContactMonitor:
    """A ContactMonitor of `agent` against `body`, hooked into the agent's physics steps and ticks."""
    mon = ContactMonitor(agent.p, agent.world.cid, agent.body, body, agent.world.table)
    agent.substep_hooks.append(mon.substep)
    agent.tick_hooks.append(mon.tick)
    return mon
