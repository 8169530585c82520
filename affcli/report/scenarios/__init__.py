"""Report registry: what a scenario's report holds beyond the common tables, one module per scenario
of `affcli.sim.scenarios.SCENARIOS` (affcli/report/scenarios/NAME.py).

Every name below is optional; a module defines only what its report adds:

- `PAPER_GROUPS`: evaluation group ("all", "outcome=...") -> the paper's table for that case.
- `HAS_TRANSFER_TABLE`: the scenario runs a transfer experiment (`ReportPlan.transfer`, --no-transfer).
- `held_out(ctx) -> str`: how the held-out tuples are chosen when no object is held out.
- `claims(ctx) -> list[Claim]`: the paper's claims decided by the per-configuration tables.
- `baseline_notes(ctx) -> list[str]`: markdown after the baseline comparison (the paper's numbers).
- `sections(ctx) -> list[Section]`: figures and sections after the common figures, with their
  report.json entries and claims.

`ctx` is a `affcli.report.context.ReportContext`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

from affcli.errors import InputError
from affcli.report.context import Claim, ReportContext, Section
from affcli.sim.scenarios import SCENARIOS


@dataclass(frozen=True)
class ReportScenario:
    """A scenario's report module, with the defaults for what it leaves out."""

    name: str
    module: ModuleType

    def _hook(self, name: str):
        return getattr(self.module, name, None)

    @property
    def paper_groups(self) -> dict:
        return getattr(self.module, "PAPER_GROUPS", {})

    @property
    def has_transfer_table(self) -> bool:
        return getattr(self.module, "HAS_TRANSFER_TABLE", False)

    def held_out(self, ctx: ReportContext) -> str:
        f = self._hook("held_out")
        return f(ctx) if f else "per-row split"

    def claims(self, ctx: ReportContext) -> list[Claim]:
        f = self._hook("claims")
        return list(f(ctx)) if f else []

    def baseline_notes(self, ctx: ReportContext) -> list[str]:
        f = self._hook("baseline_notes")
        return list(f(ctx)) if f else []

    def sections(self, ctx: ReportContext) -> list[Section]:
        f = self._hook("sections")
        return list(f(ctx)) if f else []


def get(name: str) -> ReportScenario:
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; choose from {list(SCENARIOS)}")
    return ReportScenario(name, importlib.import_module(f"affcli.report.scenarios.{name}"))
