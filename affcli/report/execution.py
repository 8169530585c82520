"""The execution section every report has: each agent's action generated from every other agent's
action, from the object + the effect and from the effect alone, for the held-out rollouts, executed in
PyBullet (`affcli execute`), for our first seed and for nearest-neighbour retrieval; with `--pick`
where our answers were flagged ambiguous. Each result is cached beside its run (keyed by the
checkpoint's step and the store), so a stopped report resumes without executing it again."""

from __future__ import annotations

import json
from pathlib import Path

from affcli import checkpoint
from affcli.report.context import ReportContext, Section
from affcli.report.runs import finished


def executed(ckpt: Path, agent: str, source: str, pick: bool = False) -> dict:
    """execution.json's table and counts of one `affcli execute` run, cached beside the run."""
    from affcli.data.sources import store_hash
    from affcli.execution import ExecuteConfig, execute
    from affcli.io import atomic_write_text

    rec = checkpoint.load_record(ckpt)
    key = {"checkpoint": Path(ckpt).name, "step": rec.step, "store": store_hash(rec.dataset.path)}
    cache = Path(ckpt).parent / f"execution-{agent}-from-{source}{'-pick' if pick else ''}.json"
    if cache.exists():
        cached = json.loads(cache.read_text())
        if cached.get("key") == key:
            return cached["result"]
    o = execute(ExecuteConfig(Path(ckpt), agent, source, pick=pick))
    res = {"table": o.table(), "requested": sum(r.requested for r in o.results), "n": len(o.results),
           "ambiguous": sum(r.ambiguous for r in o.results)}
    atomic_write_text(cache, json.dumps({"key": key, "result": res}))
    return res


def combinations(agents: list[str]) -> list[tuple[str, str]]:
    """(generated agent, source) pairs: from every other agent, from the object + effect, the effect."""
    return [(a, s) for a in agents for s in [*(b for b in agents if b != a), "object+effect", "effect"]]


def execution_section(ctx: ReportContext) -> Section:
    agents = list(ctx.rollouts.agents)
    models = {"ours (seed 0)": ctx.ours_ckpts[0]}
    knn = finished(ctx.plan.runs / "knn")
    if knn is not None:
        models["knn"] = knn
    lines = ["## Executed in simulation", "",
             "Each agent's action generated for the held-out rollouts and executed in PyBullet from the rollout's start "
             "state (`affcli execute`; docs/execution.md). Success: the executed outcome is the requested one (the source "
             "rollout's) where the agent's own recordings of that object show it, else the one they show. "
             "Feasibility: the model's prediction beforehand (from the object) that the action causes the requested "
             "outcome, against whether it did. `--pick`: our answers flagged ambiguous replaced by one picked alternative.", "",
             "| generated | from | model | success | requested outcome caused | effect RMS (median) | feasibility right | flagged ambiguous |",
             "|---|---|---|---|---|---|---|---|"]
    data: dict = {}
    for agent, source in combinations(agents):
        runs = [(name, ck, False) for name, ck in models.items()]
        ours = executed(models["ours (seed 0)"], agent, source)
        if ours["ambiguous"]:
            runs.append(("ours --pick", models["ours (seed 0)"], True))
        for name, ck, pick in runs:
            res = ours if (name, pick) == ("ours (seed 0)", False) else executed(ck, agent, source, pick)
            t = res["table"][-1]
            data.setdefault(f"{agent}<-{source}", {})[name] = res
            feas = f"{t['feasibility_right']}/{t['judged']}" if t["judged"] else "–"
            lines.append(f"| {agent} | {source} | {name} | {t['success']}/{t['n']} ({100 * t['success_rate']:.0f} %) | "
                         f"{res['requested']}/{res['n']} | {t['effect_rms_median']:.3g} | {feas} | {res['ambiguous']} |")
    return Section(lines + ["", f"Per object and expected outcome: `report.json`, key `execution`; effect RMS in "
                            f"{ctx.units.get('effect')}.", ""], {"execution": data})
