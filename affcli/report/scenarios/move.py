"""move's report: its per-row held-out split and effect-based imitation (the paper's §IV-D): every
seed's model and the nearest-rollout retrieval baseline imitate the demo store, executed and scored
in simulation (`affcli imitate --all`; each result is cached beside its checkpoint, so a stopped
report resumes)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from affcli.ensemble import is_ensemble, member_paths
from affcli.report.context import ReportContext, Section

TARGET = 0.9  # the success target for pushes and strikes alike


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


def demo_store(ctx: ReportContext) -> Path:
    """The demos beside the robot store (datasets/move.zarr -> datasets/move-demos.zarr, where
    `affcli collect move --demos` writes them), collected with the report's seed when missing."""
    from affcli.collect import CollectConfig, collect
    from affcli.report.runs import say, store_complete

    demos = ctx.dataset.with_name(ctx.dataset.name.removesuffix(".zarr") + "-demos.zarr")
    if not store_complete(demos):
        say(f"collecting {demos}")
        overrides = {"demos": True}
        if ctx.plan.rollouts_per_object is not None:  # a small report: as many demos as rollouts
            overrides["demos_per_object"] = ctx.plan.rollouts_per_object
        collect(CollectConfig("move", demos, ctx.plan.seed, overrides=overrides), progress=False)
    return demos


def imitation_table(ckpt_or_store: Path, demos: Path, cache: Path, retrieval: bool = False) -> list[dict]:
    """`affcli imitate --all` per object kind for a checkpoint (or, retrieval: the nearest training
    rollout of a robot store), cached in `cache` keyed by what it was computed from."""
    from affcli.data.sources import store_hash
    from affcli.imitation import ImitateConfig, imitate
    from affcli.io import atomic_write_text

    key = {"source": str(Path(ckpt_or_store).resolve()), "demos": store_hash(demos)}
    if retrieval:
        key["store"] = store_hash(ckpt_or_store)
    else:
        from affcli import checkpoint

        if is_ensemble(ckpt_or_store):  # its members' checkpoints and steps
            key["members"] = [[str(p), checkpoint.load_record(p).step] for p in member_paths(Path(ckpt_or_store))]
        else:
            key["step"] = checkpoint.load_record(ckpt_or_store).step
    if cache.exists():
        cached = json.loads(cache.read_text())
        if cached.get("key") == key:
            return cached["table"]
    ic = ImitateConfig(checkpoint=None if retrieval else ckpt_or_store, demo=demos, all=True,
                       nearest_rollout=ckpt_or_store if retrieval else None)
    table = imitate(ic).table
    atomic_write_text(cache, json.dumps({"key": key, "table": table}))
    return table


def imitation_section(ctx: ReportContext) -> Section:
    demos = demo_store(ctx)
    ours = [imitation_table(c, demos, c.parent / "imitation-demos.json") for c in ctx.ours_ckpts]
    nearest = imitation_table(ctx.dataset, demos, ctx.plan.runs / "imitation-nearest.json", retrieval=True)
    ensemble = None
    if len(ctx.ours_ckpts) > 1:  # the seeds as one model (affcli ensemble): no further training
        from affcli.make_ensemble import make_ensemble

        folder = ctx.plan.runs / "ensemble-of-seeds"
        seeds = [Path(c).resolve() for c in ctx.ours_ckpts]
        if not is_ensemble(folder) or member_paths(folder) != seeds:  # made once, again when the seeds change
            make_ensemble(seeds, folder, overwrite=True)
        ensemble = imitation_table(folder, demos, ctx.plan.runs / "imitation-ensemble.json")
    return imitation_markdown(ours, nearest, demos, ensemble)


def imitation_markdown(ours: list[list[dict]], nearest: list[dict], demos: Path, ensemble: list[dict] | None = None) -> Section:
    """The section from `affcli imitate --all` tables (imitation.summarize rows): one per seed of
    ours, the ensemble of the seeds' (when there are several), and the nearest-rollout baseline's."""
    seeds = [{r["object"]: r for r in t} for t in ours]  # per seed: object kind -> its row
    near = {r["object"]: r["success_rate"] for r in nearest}
    lines = ["### Effect-based imitation (the paper's §IV-D)", "",
             f"`affcli imitate --all` on `{demos}` ({ours[0][-1]['n']} experimenter demos): the model is given the object's "
             "depth image and the final displacement (t = 1) and generates the xArm 7's action, which is executed in "
             "simulation from the demo's start state. Success: the object ends within 3 cm of the demonstrated position "
             "(refused ambiguous actions count as failures). Retrieval: the recorded action of the training rollout of the "
             "same object with the nearest final displacement (`--nearest-rollout`), executed the same way.", "",
             "| objects | ours (mean ± std over seeds) | per seed | refused (per seed) | the seeds as one ensemble (refused) | nearest training rollout |",
             "|---|---|---|---|---|---|"]
    ens = {r["object"]: r for r in ensemble} if ensemble else {}
    summary = {}
    for row in ours[0]:
        name = row["object"]
        vals = np.array([s[name]["success_rate"] for s in seeds])
        refused = [s[name]["refused"] for s in seeds]
        summary[name] = {"ours": vals.tolist(), "refused": refused, "nearest": near[name],
                         **({"ensemble": ens[name]["success_rate"]} if name in ens else {})}
        together = f"{100 * ens[name]['success_rate']:.0f} % ({ens[name]['refused']})" if name in ens else "–"
        lines.append(f"| {name} | {100 * vals.mean():.1f} ± {100 * vals.std():.1f} % | "
                     f"{', '.join(f'{100 * v:.0f} %' for v in vals)} | {', '.join(map(str, refused))} | {together} | "
                     f"{100 * near[name]:.0f} % |")
    lines.append("")
    if ens:
        lines += ["The ensemble: `affcli ensemble` of the seeds' runs (docs/model.md, \"Ensembles\"): the mean of their "
                  "generated actions, one model for the cost of training every seed.", ""]
    claims = []
    classes = [n for n in ("all non-rollable", "all rollable") if n in summary]
    if classes and "all" in summary:
        ok = all(np.mean(summary[n]["ours"]) >= TARGET for n in classes)
        beats = np.mean(summary["all"]["ours"]) > summary["all"]["nearest"]
        numbers = "; ".join(f"{n}: {100 * np.mean(summary[n]['ours']):.0f} % (nearest {100 * summary[n]['nearest']:.0f} %)"
                            for n in classes + ["all"])
        claims.append(("imitation: ≥ 90 % success for pushes and for strikes, above the nearest training rollout",
                       bool(ok and beats), numbers))
    return Section(lines, {"imitation": summary}, claims)


def sections(ctx: ReportContext) -> list[Section]:
    return [imitation_section(ctx)]
