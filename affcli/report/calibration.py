"""The calibration section every report has: the coverage of our model's std on the held-out tuples,
raw and recalibrated, per channel and seed (affcli/evaluation/calibration.py), and seed 0's
reliability figure."""

from __future__ import annotations

import numpy as np

from affcli.analysis.calibration_report import calibration, plot_calibration
from affcli.evaluation.calibration import meets_target
from affcli.evaluation.tables import prepare
from affcli.report.context import ReportContext, Section


def calibration_section(ctx: ReportContext) -> Section:
    per_seed = [calibration(ctx.target if k == 0 else prepare(c, "test"), ctx.plan.draws)
                for k, c in enumerate(ctx.ours_ckpts)]
    if per_seed[0] is None:
        return Section()
    plot_calibration(per_seed[0], ctx.img / "calibration.png")
    lines = ["## Calibration of the std", "",
             f"Held-out tuples, every generated channel pooled over the input configurations that do not give it, "
             f"{ctx.plan.draws} draws; mean over {len(per_seed)} seed(s) (min–max over seeds in brackets). Claimed: "
             "68.3 % within ± 1 std, 95.4 % within ± 2 std; target 68 ± 5 % and 95 ± 3 %. Recalibrated: through the std "
             f"maps fitted on the run's validation rows; here {per_seed[0]['source']}. Protocol: docs/evaluation.md.", "",
             "| channel | std | ± 1 std | ± 2 std | MACE | CRPS | sharpness | target (all seeds) |", "|---|---|---|---|---|---|---|---|"]
    data: dict = {}
    for c in per_seed[0]["channels"]:
        for kind in ("raw", "recalibrated"):
            st = [s["channels"][c][kind] for s in per_seed]
            cell = {k: [x[k] for x in st] for k in ("coverage_1sd", "coverage_2sd", "mace", "crps", "sharpness")}
            data.setdefault(c, {})[kind] = {k: float(np.mean(v)) for k, v in cell.items()}

            def pct(k):
                v = cell[k]
                return f"{100 * np.mean(v):.1f} %" + (f" ({100 * min(v):.0f}–{100 * max(v):.0f})" if len(v) > 1 else "")

            ok = all(meets_target(x) for x in st)
            lines.append(f"| {c} ({ctx.units.get(c, '')}) | {kind} | {pct('coverage_1sd')} | {pct('coverage_2sd')} | "
                         f"{np.mean(cell['mace']):.3f} | {np.mean(cell['crps']):.3g} | {np.mean(cell['sharpness']):.3g} | "
                         f"{'✓' if ok else '✗'} |")
    lines += ["", "Reliability (seed 0): observed against claimed coverage of the central intervals, raw (dashed) and "
              "recalibrated (solid); the diagonal is perfect calibration.", "", "![calibration](img/calibration.png)", ""]
    return Section(lines, {"calibration": data})
