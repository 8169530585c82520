"""move's report: its per-row held-out split and a pointer to the imitation results (the paper's §IV-D)."""

from __future__ import annotations

from affcli.report.context import ReportContext, Section


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def holdout_every(ctx: ReportContext) -> int:
    """The dataset's `[targets] holdout_every` (collected into its manifest), else the shipped config's."""
    targets = ctx.manifest.get("config", {}).get("targets", {})
    if "holdout_every" not in targets:
        from affcli.sim.scenarios import load_config

        targets = load_config(ctx.plan.scenario)["targets"]
    return int(targets["holdout_every"])


def held_out(ctx: ReportContext) -> str:
    every = holdout_every(ctx)
    if not every:
        return "per-row split (move: no target held out)"
    return f"per-row split (move: every {_ordinal(every) + ' ' if every > 1 else ''}target)"


def sections(ctx: ReportContext) -> list[Section]:
    return [Section(["Effect-based imitation (the paper's §IV-D), executed and scored in simulation with `affcli imitate`, "
                     "is reported in [../move.md](../move.md).", ""])]
