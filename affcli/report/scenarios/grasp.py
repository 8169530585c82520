"""grasp's report: the paper's Tables II-a/b and its graspability claims."""

from __future__ import annotations

from affcli import paper
from affcli.evaluation.tables import fmt
from affcli.report.context import Claim, ReportContext

PAPER_GROUPS = paper.BY_GROUP["grasp"]


def _cell(table: dict, cfg: str, ch: str) -> float:
    return table.get(cfg, {}).get(ch, {}).get("mean", float("nan"))


def claims(ctx: ReportContext) -> list[Claim]:
    all_t, nl = ctx.ours["all"], ctx.ours.get("outcome=not_lifted", {})
    b, ob = _cell(all_t, "baxter", "effect"), _cell(all_t, "object+baxter", "effect")
    out = [("baxter's action alone cannot decide graspability: effect error ≥ 3× that of object+baxter",
            b >= 3 * ob, f"baxter {fmt(b)} m vs object+baxter {fmt(ob)} m (×{b / ob:.1f})")]
    o, ob2 = _cell(nl, "object", "effect"), _cell(nl, "object+baxter", "effect")
    out.append(("a large object's image alone cannot decide graspability (non-grasped tuples): effect error ≥ 3× that of object+baxter",
                o >= 3 * ob2, f"object {fmt(o)} m vs object+baxter {fmt(ob2)} m (×{o / ob2:.1f})"))
    ou, u = _cell(all_t, "object+ur10", "effect"), _cell(all_t, "ur10", "effect")
    out.append(("object+agent inputs decide it: object+ur10 and object+baxter effect errors below 1 cm",
                max(ou, ob) < 0.01, f"object+ur10 {fmt(ou)} m, object+baxter {fmt(ob)} m (ur10 alone {fmt(u)} m)"))
    return out
