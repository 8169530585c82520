"""The common tables of a report in markdown: the paper's per-configuration table, the baseline
comparison and the claims."""

from __future__ import annotations

from affcli.evaluation.tables import fmt
from affcli.model.kinds import BLENDED
from affcli.report.context import Claim


def paper_table_md(table: dict, channels: list[str]) -> str:
    configs = list(table)
    lines = ["| output \\ given (paper) | " + " | ".join(configs) + " |", "|" + "---|" * (len(configs) + 1)]
    for ch in channels:
        if any(ch in table[c] for c in configs):
            lines.append(f"| {ch} | " + " | ".join(fmt(table[c][ch]) if ch in table[c] else "–" for c in configs) + " |")
    return "\n".join(lines)


def baseline_md(gen: dict[str, dict[str, dict]], channels: list[str], units: dict, notes: list[str] = ()) -> list[str]:
    """The generation errors of every model, then `notes` (e.g. the paper's own table), then how the
    best baseline compares with ours per channel."""
    models = list(gen)
    lines = ["| model | " + " | ".join(f"{c} ({units.get(c, '')})" for c in channels) + " |", "|" + "---|" * (len(channels) + 1)]
    for m in models:
        lines.append(f"| {m} | " + " | ".join(fmt(gen[m][c]["mean"], gen[m][c].get("std")) if c in gen[m] else "–" for c in channels) + " |")
    lines += list(notes)
    ours = gen.get(BLENDED, {})
    others = [m for m in models if m != BLENDED]
    if ours and others:
        lines.append("")
        for c in channels:
            if c in ours and all(c in gen[m] for m in others):
                best = min(others, key=lambda m: gen[m][c]["mean"])
                ratio = gen[best][c]["mean"] / ours[c]["mean"]
                lines.append(f"- {c}: best baseline `{best}` {fmt(gen[best][c]['mean'])} vs ours {fmt(ours[c]['mean'])}: "
                             f"the baseline's error is ×{ratio:.2f} ours ({'ours lower' if ratio > 1 else 'ours HIGHER'})")
    return lines


def claims_md(found: list[Claim]) -> list[str]:
    if not found:
        return []
    return ["## The paper's qualitative claims", ""] + [f"- {'✓' if ok else '✗'} {text}: {numbers}" for text, ok, numbers in found] + [""]
