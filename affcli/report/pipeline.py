"""The general report pipeline, the same for every scenario: check the plan, collect if missing,
train our model's seeds and the baselines, evaluate them (cached), write the per-configuration tables,
the baseline comparison, the claims and the figures into report.md and report.json. What a scenario
adds comes from its module in affcli.report.scenarios."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import numpy as np
import torch

from affcli import checkpoint
from affcli.evaluation.evaluator import EVAL_OBS
from affcli.evaluation.tables import generation_errors, table_markdown
from affcli.io import atomic_write_text
from affcli.model.kinds import BLENDED, CONCAT, KNN
from affcli.report import scenarios
from affcli.report.calibration import calibration_section
from affcli.report.execution import execution_section
from affcli.report.context import ReportContext
from affcli.report.markdown import baseline_md, claims_md, paper_table_md
from affcli.report.plan import CONCAT as CONCAT_BASELINES
from affcli.report.plan import ReportPlan, command_line
from affcli.ray_cluster import session
from affcli.report.runs import RunJob, aggregate, cached_eval, ensure_dataset, ensure_runs, say


def train_runs(plan: ReportPlan) -> tuple[list[Path], dict[str, Path]]:
    """Final checkpoints of our model (one per seed) and of each baseline (seed 0)."""
    jobs = [RunJob(f"blended-s{k}", seed=k) for k in plan.seeds]
    for name in plan.baselines:
        if name == KNN:
            jobs.append(RunJob(KNN, kind=KNN))
        else:
            b = next(c for c in CONCAT_BASELINES if c.name == name)
            jobs.append(RunJob(name, kind=CONCAT, baseline=b, steps=plan.baseline_steps))
    ckpts = ensure_runs(plan, jobs)
    ours = ckpts[:len(plan.seeds)]
    return ours, dict(zip(plan.baselines, ckpts[len(plan.seeds):]))


def compare_baselines(plan: ReportPlan, ours_ckpts: list[Path], base_ckpts: dict[str, Path], channels: list[str], T: int) -> dict:
    """Generation errors on all held-out tuples: observation count -> model -> channel -> {mean[, std]}
    (ours over seeds), with EVAL_OBS observations and with whole trajectories (T)."""
    comparisons = {}
    for obs in ((EVAL_OBS, T) if base_ckpts else ()):
        per_seed = [generation_errors(cached_eval(plan, c, obs)["groups"]["all"]) for c in ours_ckpts]
        gen = {BLENDED: {c: {"mean": float(np.mean([p[c] for p in per_seed])),
                             **({"std": float(np.std([p[c] for p in per_seed]))} if len(per_seed) > 1 else {})}
                         for c in channels if all(c in p for p in per_seed)}}
        for n, c in base_ckpts.items():
            gen[n] = {ch: {"mean": v} for ch, v in generation_errors(cached_eval(plan, c, obs)["groups"]["all"]).items()}
        comparisons[obs] = gen
    return comparisons


def header_md(ctx: ReportContext, scenario: scenarios.ReportScenario, meta: dict) -> list[str]:
    plan, ro = ctx.plan, ctx.rollouts
    objects = ro.manifest["objects"]
    return [f"# {plan.scenario}: affcli against the paper", "",
            f"Regenerate with `{command_line(plan)}` (resumable; runs in `{plan.runs}`). Machine: {platform.machine()}, {os.cpu_count()} cores, "
            f"torch {torch.__version__}.", "",
            f"Dataset `{ctx.dataset}`: {ro.n} rollouts; training objects "
            + ", ".join(o["name"] for o in objects if o.get("split", "train") == "train") + "; held out: "
            + (", ".join(o["name"] for o in objects if o.get("split", "train") != "train") or scenario.held_out(ctx))
            + f". Evaluation: {meta['n_tuples']} held-out tuples, {plan.draws} draws per run (other rollouts of each "
            f"tuple, other observation times), {EVAL_OBS} observation points per given trajectory for every model (the "
            "baseline comparison also with whole trajectories). Errors are RMS over the time grid: image in normalised depth (the paper: pixels "
            "of its own normalisation, so only the pattern compares), effect in "
            f"{ctx.units.get('effect')}, joints in rad.", ""]


def tables_md(ctx: ReportContext, scenario: scenarios.ReportScenario, comparisons: dict, T: int, over: str) -> list[str]:
    """Our per-configuration tables (next to the paper's) and the baseline comparison."""
    md = [f"## Our model, per input configuration ({over})", ""]
    for g, table in ctx.ours.items():
        title = "all held-out tuples" if g == "all" else g.replace("outcome=", "held-out tuples with outcome ")
        md += [f"### {title}", "", table_markdown(table, ctx.channels, ctx.units), ""]
        if g in scenario.paper_groups:
            md += ["The paper's table for this case:", "", paper_table_md(scenario.paper_groups[g], ctx.channels), ""]
    if comparisons:  # generation error (configurations that do not give the channel), group "all"
        md += ["## Against the baselines", "",
               "Generation error: per channel, the mean RMS over the input configurations that do not give that "
               f"channel (held-out tuples; ours: {over}; baselines: seed 0). Every model "
               "gets the same observations of the given trajectories; each run's full tables are in `runs/`.", ""]
        for obs, gen in comparisons.items():
            md += [f"### {obs} observation points per given trajectory" if obs < T else "### Whole given trajectories", ""]
            md += baseline_md(gen, ctx.channels, ctx.units, scenario.baseline_notes(ctx) if obs == EVAL_OBS else []) + [""]
    return md


def build_report(plan: ReportPlan) -> Path:
    plan.validate()
    plan.check_inputs()
    from affcli.analysis.predictions import plot_predictions
    from affcli.data.tuples import load_rollouts

    scenario = scenarios.get(plan.scenario)
    with session(plan.engine, plan.address):  # --engine ray: one cluster for the collection and the training runs
        dataset = ensure_dataset(plan)
        ours_ckpts, base_ckpts = train_runs(plan)
    say("evaluating")
    ours_res = [cached_eval(plan, c) for c in ours_ckpts]
    meta = ours_res[0]
    T = checkpoint.load_record(ours_ckpts[0]).channels.T
    comparisons = compare_baselines(plan, ours_ckpts, base_ckpts, meta["channels"], T)
    out = plan.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "img").mkdir(exist_ok=True)
    ctx = ReportContext(plan, dataset, load_rollouts(dataset), aggregate(ours_res), meta["channels"], meta["units"], ours_ckpts)
    over = (f"mean ± std over {len(plan.seeds)} seeds: {', '.join(map(str, plan.seeds))}" if len(plan.seeds) > 1
            else f"one seed: {plan.seeds[0]}")
    md = header_md(ctx, scenario, meta) + tables_md(ctx, scenario, comparisons, T, over)
    found = scenario.claims(ctx)
    figures = ["## Figures", ""]
    for given in (["object"], ctx.channels):
        name = "+".join(given)
        p = plot_predictions(ctx.target, list(given), out / "img" / f"predictions-{name}.png")
        figures += [f"Held-out tuples, given `{name}` (seed 0): predicted mean ± 2 std (dashed, band) vs truth (solid).", "",
                    f"![predictions {name}](img/{p.name})", ""]
    extra: dict = {}
    executed = [execution_section(ctx)] if plan.execution else []
    for section in [calibration_section(ctx), *executed, *scenario.sections(ctx)]:
        figures += section.lines
        extra.update(section.data)
        found += section.claims
    md += claims_md(found) + figures
    atomic_write_text(out / "report.md", "\n".join(md))
    data = {"scenario": plan.scenario, "seeds": list(plan.seeds), "ours": ctx.ours, "generation_by_obs": comparisons,
            "claims": [list(c) for c in found], **extra}
    atomic_write_text(out / "report.json", json.dumps(data, indent=1, default=float))
    return out / "report.md"
