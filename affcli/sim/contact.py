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

    def substep(self) -> None:
        cps = self.p.getContactPoints(self.agent_body, self.body, physicsClientId=self.cid)
        self._acc.append(float(sum(c[9] for c in cps)))
        self._recent.append(self._acc[-1])
        under = self.p.getContactPoints(self.body, self.table, physicsClientId=self.cid)
        if under:
            self.penetration = max(self.penetration, -min(c[8] for c in under))

    def force_now(self) -> float:
        """The hand-object force now, filtered like the tick average (mean of the last 4 physics
        steps, one control tick at 240 / 60 Hz): what a guarded move compares with its limit."""
        return float(np.mean(self._recent)) if self._recent else 0.0

    def tick(self) -> None:
        if self._acc:
            self.max_force = max(self.max_force, float(np.mean(self._acc)))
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
