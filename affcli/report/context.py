"""What the general pipeline hands a scenario module (`ReportContext`) and what it gets back
(`Section`s of the report and `Claim`s)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from affcli.evaluation.tables import EvalTarget, prepare
from affcli.report.plan import ReportPlan

Claim = tuple[str, bool, str]  # (claim, holds, the numbers that decide it)


@dataclass
class Section:
    """Part of the report a scenario adds after the common figures: markdown lines, entries of
    report.json and claims (listed with the others under "The paper's qualitative claims")."""

    lines: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)
    claims: list[Claim] = field(default_factory=list)


@dataclass
class ReportContext:
    plan: ReportPlan  # validated
    dataset: Path
    rollouts: object  # affcli.data.tuples.Rollouts of the dataset
    ours: dict  # our model's tables, mean over seeds: group -> configuration -> channel -> stats
    channels: list[str]
    units: dict
    ours_ckpts: list[Path]  # final checkpoints of our model, one per seed (plan.seeds' order)

    @property
    def manifest(self) -> dict:
        return self.rollouts.manifest

    @property
    def img(self) -> Path:
        """The report's figure folder (exists)."""
        return self.plan.out / "img"

    @cached_property
    def target(self) -> EvalTarget:
        """Our first seed's model on the held-out tuples."""
        return prepare(self.ours_ckpts[0], "test")
