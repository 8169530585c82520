"""The settings of one `affcli execute` command, and the one place their combinations are checked."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from affcli.errors import InputError

EFFECT_SOURCES = ("effect", "object+effect")  # besides an agent name: object + that agent's action


@dataclass
class ExecuteConfig:
    checkpoint: Path  # run or checkpoint folder, any model kind (ours, a concatenation baseline, knn)
    agent: str  # B: the agent whose action is generated and executed
    source: str = "effect"  # "effect", "object+effect", or an agent A: the object + A's action
    dataset: Path | None = None  # the store whose held-out rollouts are the queries (default: the run's)
    index: int | None = None  # one source rollout (its row in the store); None: every held-out one
    limit: int | None = None  # at most this many source rollouts (evenly spread over them)
    obs: int = 5  # observation points of each given trajectory (random times, seeded), as `affcli eval`
    out: Path | None = None  # folder for execution.md / execution.json
    seed: int = 0  # seed of the observation times
    pick: bool = False  # an action flagged ambiguous is replaced by one picked alternative (affcli/pick.py)

    @property
    def given(self) -> list[str]:
        """The channels the model is given: the object image and/or a trajectory."""
        if self.source == "effect":
            return ["effect"]
        if self.source == "object+effect":
            return ["object", "effect"]
        return ["object", self.source]


def validate(ec: ExecuteConfig) -> None:
    """Checks on the arguments alone (an InputError of one line); the ones that need the checkpoint
    or the store (agents, scenario, the index's range) are made where those are loaded."""
    checks = [
        (ec.source == ec.agent, f"--from {ec.source}: the source agent is the agent to generate; give another agent or effect"),
        (ec.obs < 1, f"--obs must be ≥ 1, got {ec.obs}"),
        (ec.limit is not None and ec.limit < 1, f"--limit must be ≥ 1, got {ec.limit}"),
        (ec.index is not None and ec.limit is not None, "give --index I or --limit N, not both"),
        (ec.index is not None and ec.index < 0, f"--index must be ≥ 0, got {ec.index}"),
        (ec.dataset is not None and not Path(ec.dataset).exists(), f"dataset {ec.dataset} does not exist"),
    ]
    for wrong, message in checks:
        if wrong:
            raise InputError(message)
