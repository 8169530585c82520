"""`affcli report SCENARIO`: the paper's evaluation, end to end, in one markdown report.

Collects the dataset if it is missing, trains our model with several seeds and each baseline,
evaluates every run with `affcli eval`'s protocol on the held-out tuples, and writes, next to the
paper's published numbers: the per-input-configuration tables (mean ± std over seeds), the baseline
comparison (the paper's Table IV), the qualitative claims with the numbers that decide them, and the
figures (predictions; insert: latent PCA; roll: curvature of generated images, the transfer table
and the ambiguity of the UR10 channel).

Every step is resumable: a finished run is not trained again (an interrupted one resumes), an
evaluation is cached next to its run (keyed by checkpoint step and draws), so re-running the same
command after a kill continues where it stopped and an unchanged report is rebuilt in seconds.

Layout: `plan` (ReportPlan, command_line), `runs` (collect, train, cached evaluations), `markdown`
(the common tables), `pipeline` (build_report, the same for every scenario) and `scenarios` (the
registry of what each scenario's report adds: its claims, sections and figures).
"""

from __future__ import annotations

from affcli.report.pipeline import build_report
from affcli.report.plan import BASELINES, CONCAT, SCENARIOS, ReportPlan, command_line
from affcli.report.runs import aggregate, cached_eval, ensure_dataset, ensure_run

__all__ = ["BASELINES", "CONCAT", "SCENARIOS", "ReportPlan", "aggregate", "build_report", "cached_eval", "command_line",
           "ensure_dataset", "ensure_run"]
