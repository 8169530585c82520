"""`affcli eval CHECKPOINT`: RMS errors per input configuration on held-out tuples, with figures."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = ("Errors of every generated channel for every input configuration on held-out tuples "
        "(table.md/json/csv, mean ± std over draws), the calibration of the predicted std "
        "(calibration.md/json/png) and prediction figures.")


def eval_(
    checkpoint: Path = typer.Argument(..., help="Checkpoint or run folder (any model kind: blended-cnmp or a baseline)."),
    dataset: Optional[Path] = typer.Option(None, "--dataset", help="Evaluate on this dataset instead of the run's own."),
    split: str = typer.Option("test", "--split", help="Tuples to evaluate on: test (held-out), train, or all (with --dataset)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default reports/RUN_NAME)."),
    draws: int = typer.Option(5, "--draws", min=1, help="Evaluation draws (rollouts and observation times) to average over."),
    plot_given: Optional[list[str]] = typer.Option(None, "--plot-given", help="Input configuration to plot, e.g. object or effect+ur10; repeatable (default: object, and all channels)."),
    obs: int = typer.Option(5, "--obs", min=1, help="Observation points per given trajectory channel, the same for every model kind (≥ T: whole trajectories)."),
    as_json: bool = typer.Option(False, "--json", help="Print table.json on stdout instead of the tables."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**32 - 1, help="Seed of the evaluation draws (default: the run's own seed); same seed, same table."),
) -> None:
    import json

    from affcli import checkpoint as ck
    from affcli.analysis.eval_outputs import run_eval
    from affcli.ensemble import is_ensemble
    from affcli.evaluation.tables import result_markdown

    run = checkpoint if is_ensemble(checkpoint) else ck.resolve(checkpoint).parent
    out = out or Path("reports") / run.name
    plots = [p.split("+") for p in plot_given] if plot_given else None
    res, files = run_eval(checkpoint, out, split, dataset, draws, plots, seed, obs)
    if as_json:
        print(json.dumps(res.to_json(), indent=1))
    else:
        from affcli.cli.console import print_markdown

        print_markdown(result_markdown(res))
        if res.calibration is not None:
            from affcli.analysis.calibration_report import calibration_markdown

            print_markdown(calibration_markdown(res.calibration, res.meta))
        print("wrote " + ", ".join(str(f) for f in files))
