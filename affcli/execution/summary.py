"""The outcome of one `affcli execute` command: the table per object and expected outcome, and its
markdown and JSON forms."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from affcli.execution.simulate import Executed
from affcli.io import atomic_write_text, output_dir


@dataclass
class Outcome:
    checkpoint: str
    model: str  # the model's label (blended-cnmp, knn, ...)
    scenario: str
    dataset: str
    agent: str  # the generated and executed agent
    given: str  # what it was generated from
    effect_units: str
    results: list[Executed]
    wall_s: float = 0.0
    written: list[str] = field(default_factory=list)

    def table(self) -> list[dict]:
        """Per (object, expected outcome): how many executions had the expected outcome, and the
        executed effect's error; the last row is every query."""
        groups: dict[tuple, list[Executed]] = {}
        for r in self.results:
            groups.setdefault((r.object, r.expected), []).append(r)
        rows = [_row(obj, exp, rs) for (obj, exp), rs in sorted(groups.items())]
        return rows + [_row("all", "", self.results)]

    def to_json(self) -> dict:
        return {"checkpoint": self.checkpoint, "model": self.model, "scenario": self.scenario, "dataset": self.dataset,
                "agent": self.agent, "given": self.given, "effect_units": self.effect_units, "table": self.table(),
                "results": [{**asdict(r), "success": r.success} for r in self.results], "wall_s": self.wall_s}


def _row(obj: str, expected: str, rs: list[Executed]) -> dict:
    ok = sum(r.success for r in rs)
    judged = [r for r in rs if r.feasible is not None]
    return {"object": obj, "expected": expected, "n": len(rs), "success": ok, "success_rate": ok / len(rs),
            # the prediction beforehand that the requested outcome is caused, against what happened
            "feasible": sum(bool(r.feasible) for r in judged), "feasibility_right": sum(r.feasible == r.requested for r in judged),
            "judged": len(judged),
            "outcomes": {o: sum(r.outcome == o for r in rs) for o in sorted({r.outcome for r in rs})},
            "effect_rms_median": float(np.median([r.effect_rms for r in rs])),
            "ambiguous": sum(r.ambiguous for r in rs), "clipped": sum(r.clip.samples > 0 for r in rs)}


def markdown(o: Outcome) -> str:
    lines = [f"# Executed: {o.agent}'s action generated from {o.given} ({o.scenario})", "",
             f"Model `{o.checkpoint}` ({o.model}); queries: the held-out rollouts of `{o.dataset}`. Each generated action "
             "was executed in PyBullet from its source rollout's start state; success = the executed outcome is the "
             f"requested one (the source rollout's) where {o.agent}'s own recordings of that object show it, else the one they "
             "show (what it can do there). Effect error: RMS of the executed effect against the "
             f"source rollout's ({o.effect_units}). Predicted feasible: beforehand, the model's effect of the generated action "
             "on the object is within its feasibility threshold of the requested one; right: that prediction agrees with "
             "whether the executed action caused the requested (the source's) outcome." + _timing(o), "",
             "| object | expected | n | success | outcomes | effect RMS (median) | predicted feasible | feasibility right | flagged ambiguous | clipped |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for t in o.table():
        outs = ", ".join(f"{k} {v}" for k, v in t["outcomes"].items())
        name = "**all**" if t["object"] == "all" else t["object"]
        lines.append(f"| {name} | {t['expected'] or '–'} | {t['n']} | {t['success']}/{t['n']} ({100 * t['success_rate']:.0f} %) | "
                     f"{outs} | {t['effect_rms_median']:.3g} | {_of(t['feasible'], t['judged'])} | {_of(t['feasibility_right'], t['judged'])} | "
                     f"{t['ambiguous']} | {t['clipped']} |")
    return "\n".join(lines) + "\n"


def _timing(o: Outcome) -> str:
    """What the actions were played over: the timed model's predicted durations, or the scenario's own."""
    played = [r.duration for r in o.results if r.duration is not None]
    if not played:
        return " Each action was played over the scenario's own duration (the script's; move's read off the action)."
    return (f" Each action was played over the model's predicted duration (median {np.median(played):.2f} s, "
            f"{min(played):.2f}–{max(played):.2f} s).")


def _of(k: int, n: int) -> str:
    return f"{k}/{n}" if n else "–"


def write_outputs(out: Path, o: Outcome) -> list[str]:
    output_dir(out)
    atomic_write_text(out / "execution.md", markdown(o))
    atomic_write_text(out / "execution.json", json.dumps(o.to_json(), indent=1))
    return [str(out / "execution.md"), str(out / "execution.json")]
