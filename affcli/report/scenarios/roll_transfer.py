"""roll's transfer table (the paper's Table III): the initial runs, the single-robot demonstration
stores and the transfer runs (each made when missing), scored by affcli.analysis.transfer_table."""

from __future__ import annotations

from pathlib import Path

from affcli import paper
from affcli.report.plan import ReportPlan
from affcli.report.runs import ensure_run, say, store_complete


def transfer_experiment(plan: ReportPlan, main_run: Path, ro) -> list[dict]:
    """The six settings of Table III on the rollouts `ro` of plan.dataset; runs and demo stores are
    made when missing."""
    from affcli.analysis.transfer_table import DEMO_AGENT, DEMO_DIRECTION, Setting, evaluate_setting
    from affcli.collect import CollectConfig, collect
    from affcli.data.tuples import select_objects

    trained = {o["name"] for o in ro.manifest["objects"] if o.get("split", "train") == "train"}
    rows = []
    for (initial, demo, result), label in zip(paper.TRANSFER, paper.TRANSFER_LABELS):
        setting = Setting(initial, demo, label, result)
        chosen = {ro.manifest["objects"][i]["name"] for i in select_objects(ro.manifest["objects"], list(initial))}
        if chosen == trained:
            before = main_run  # the main run trains on exactly these objects
        else:
            before = ensure_run(plan, "init-" + "-".join(initial), objects=list(initial), steps=plan.init_steps)
        demo_store = plan.dataset.parent / f"{plan.dataset.name.removesuffix('.zarr')}-demo-{demo}-{DEMO_AGENT}-{DEMO_DIRECTION}.zarr"
        if not store_complete(demo_store):
            say(f"collecting {demo_store}")
            collect(CollectConfig(plan.scenario, demo_store, plan.seed, objects=[demo], agents=[DEMO_AGENT],
                                  rollouts_per_object=plan.rollouts_per_object, overrides={"directions": [DEMO_DIRECTION]}), progress=False)
        after = _transfer_run(plan, before, demo_store, plan.runs / f"{before.parent.name}-then-{demo}")
        rows.append(evaluate_setting(before, after, ro, setting))
    return rows


def _transfer_run(plan: ReportPlan, before: Path, demo_store: Path, out: Path) -> Path:
    """The transfer from `before` on `demo_store` for plan.transfer_steps: found when finished, else
    resumed; made again when `out` holds one from another parent checkpoint or for other steps (an
    earlier report's, whose initial run has since trained on, or with other --transfer-steps)."""
    from affcli import checkpoint
    from affcli.errors import InputError
    from affcli.transfer import TransferRun, parent_ref, transfer

    try:
        old = checkpoint.load(out, newest=True)
    except InputError:
        old = None
    parent = parent_ref(checkpoint.resolve(before), checkpoint.load_record(before).step)
    same = old is not None and old.record.parent == parent and old.record.train.steps == plan.transfer_steps
    if same and old.step >= plan.transfer_steps:
        return checkpoint.resolve(out)
    stale = old is not None and not same
    say(f"transfer {out}" + (" (again: the run there came from another checkpoint or ran other steps)" if stale else ""))
    return transfer(TransferRun(before, demo_store, steps=plan.transfer_steps, out=out, resume=same, overwrite=stale), progress=False)


def transfer_md(rows: list[dict]) -> list[str]:
    from affcli.analysis.transfer_table import ACCURACY, DEMO_AGENT, DEMO_DIRECTION

    mark = lambda ok: "✓" if ok else "✗"  # noqa: E731
    head = "| | " + " | ".join(r["setting"] for r in rows) + " |"
    lines = ["### Transfer and generalisation (the paper's Table III)", "",
             f"Initial training on the named objects (all robots and directions), then `affcli transfer` with the new "
             f"object pushed by {DEMO_AGENT} to the {DEMO_DIRECTION} only. (a) robot-to-robot: the other robot's pushes of "
             f"the new object to the {DEMO_DIRECTION} + its image → effect; (b) direction: pushes in the other directions. "
             f"✓ when ≥ {ACCURACY:.0%} of the generated effects have the right class (rolled or not). In our object set "
             "\"all objects except cone\" and \"cuboid, cylinder, sphere\" are the same objects, so those two columns "
             "are one run.", "",
             head, "|" + "---|" * (len(rows) + 1),
             "| new demonstration | " + " | ".join(r["demo"] for r in rows) + " |"]
    for q, label in (("robot_to_robot", "robot to robot"), ("direction", "direction generalisation")):
        i = 0 if q == "robot_to_robot" else 1
        lines.append(f"| {label}: ours | " + " | ".join(
            f"{mark(r[q]['pass'])} {r[q]['after']['accuracy']:.0%} (before {r[q]['before']['accuracy']:.0%})" for r in rows) + " |")
        lines.append(f"| {label}: paper | " + " | ".join(mark(r["paper"][i]) for r in rows) + " |")
        lines.append(f"| {label}: effect RMS after (before), cm | " + " | ".join(
            f"{100 * r[q]['after']['effect_rms_m']:.1f} ({100 * r[q]['before']['effect_rms_m']:.1f})" for r in rows) + " |")
    lines.append("")
    return lines
