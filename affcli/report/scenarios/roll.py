"""roll's report: curvature of generated images (the paper's Fig. 9), the ambiguity of the UR10
channel, and the transfer table (Table III, `roll_transfer`)."""

from __future__ import annotations

from affcli.evaluation.tables import fmt, prepare
from affcli.report.context import ReportContext, Section

HAS_TRANSFER_TABLE = True


def curvature_section(ctx: ReportContext) -> Section:
    from affcli.analysis.generated_curvature import curvature_by_outcome, plot_curvature

    fov = ctx.manifest["config"]["camera"]["fov_deg"]
    curv, examples = curvature_by_outcome(prepare(ctx.ours_ckpts[0], "train"), fov)
    plot_curvature(curv, examples, ctx.img / "curvature.png")
    lines = ["### Curvature of generated depth images (the paper's Fig. 9)", "",
             "Surface variation of the object's point cloud (open3d, 12 neighbours), averaged over the object; "
             "generated images come from every input configuration without the object (training tuples, seed 0).", "",
             "| images | " + " | ".join(curv["true"]) + " |", "|---|" + "---|" * len(curv["true"])]
    for kind in ("true", "generated"):
        lines.append(f"| {kind} | " + " | ".join(fmt(v["mean"], v["std"]) + f" (n={v['n']})" for v in curv[kind].values()) + " |")
    lines += ["", "![curvature](img/curvature.png)", ""]
    claims = []
    gr = curv["generated"]
    if "rolled" in gr and "not_rolled" in gr:
        claims.append(("rollable inputs give more curved generated objects", gr["rolled"]["mean"] > gr["not_rolled"]["mean"],
                       f"rolled {fmt(gr['rolled']['mean'])} vs not rolled {fmt(gr['not_rolled']['mean'])}"))
    return Section(lines, {"curvature": curv}, claims)


def ambiguity_section(ctx: ReportContext) -> Section:
    from affcli.analysis.ambiguity import ambiguity

    amb, area = ambiguity(ctx.target)
    lines = ["### Ambiguity: the UR10 channel with and without UR10 input", "",
             "Two UR10 pushes (fingers, palm) cause the same effect, so without the UR10's own action its channel "
             "has two answers; the predicted std shows it (held-out tuples, seed 0).", "",
             "| given | UR10 mean std (rad) | normalised | flagged ambiguous | n |", "|---|---|---|---|---|"]
    lines += [f"| {r['given']} | {fmt(r['std_rad'])} | {fmt(r['std_normalised'])} | {r['flagged']:.0%} | {r['n']} |" for r in amb]
    lines += ["", f"The mean std as a detector of the ambiguous queries (without the UR10's input) against the others: "
              f"AUROC {area:.3f} (1: it separates them perfectly; 0.5: chance)."]
    return Section(lines + [""], {"ambiguity": amb, "ambiguity_auroc": area})


def transfer_section(ctx: ReportContext) -> Section:
    from affcli.report.scenarios.roll_transfer import transfer_experiment, transfer_md

    rows = transfer_experiment(ctx.plan, ctx.ours_ckpts[0], ctx.rollouts)
    agree = sum(r[q]["pass"] == r["paper"][i] for r in rows for i, q in enumerate(("robot_to_robot", "direction")))
    claim = ("the transfer table's pattern matches the paper's", agree == 2 * len(rows), f"{agree} of {2 * len(rows)} cells agree")
    return Section(transfer_md(rows), {"transfer": rows}, [claim])


def sections(ctx: ReportContext) -> list[Section]:
    out = [curvature_section(ctx), ambiguity_section(ctx)]
    if ctx.plan.transfer:
        out.append(transfer_section(ctx))
    return out
