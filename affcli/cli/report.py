"""`affcli report SCENARIO`: collect if needed, train our model (several seeds) and the baselines,
evaluate them and write the report next to the paper's numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = ("Reproduce the paper's tables and figures for a scenario: trains our model with several seeds and "
        "the baselines, evaluates them, writes docs/results/SCENARIO/report.md (resumable).")


def report(
    scenario: str = typer.Argument(..., help="insert, grasp, roll or move."),
    seeds: str = typer.Option("3", "--seeds", help="Training seeds of our model: a count N (seeds 0..N-1) or a list, e.g. 0,2."),
    baselines: str = typer.Option("all", "--baselines", help="Comma-separated baselines to train and compare (concat-nll-notime, concat-mse-notime, concat-nll-time, concat-mse-time, knn), all, or none."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Report folder (default docs/results/SCENARIO)."),
    runs: Optional[Path] = typer.Option(None, "--runs", help="Folder of the report's training runs (default checkpoints/report/SCENARIO)."),
    dataset: Optional[Path] = typer.Option(None, "--dataset", help="Dataset store (default datasets/SCENARIO.zarr; collected when missing)."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML with \\[model] and \\[train] tables for every run."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Training steps of every run (default: the config's)."),
    transfer_steps: int = typer.Option(1500, "--transfer-steps", min=1, help="roll: steps of each transfer run."),
    init_steps: Optional[int] = typer.Option(None, "--init-steps", min=1, help="roll: steps of the transfer table's initial runs (default: --steps)."),
    baseline_steps: Optional[int] = typer.Option(None, "--baseline-steps", min=1, help="Steps of the concatenation baselines (default: --steps)."),
    no_transfer: bool = typer.Option(False, "--no-transfer", help="roll: skip the transfer table (Table III)."),
    no_execution: bool = typer.Option(False, "--no-execution", help="Skip the section that executes generated actions in PyBullet."),
    draws: int = typer.Option(5, "--draws", min=1, help="Evaluation draws per run."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed of the collection when the dataset is missing (training seeds are 0..seeds-1)."),
    rollouts_per_object: Optional[int] = typer.Option(None, "--rollouts-per-object", min=1, help="Collection size when the dataset is missing (small runs)."),
    threads: int = typer.Option(0, "--threads", min=0, help="torch threads per run (0 = one per free core, re-measured every 5 s; with --engine ray: 1)."),
    engine: str = typer.Option("local", "--engine", help="local: one run after another here; ray: the collection and the seeds and baselines at once, as Ray tasks of one CPU each (pip install 'affcli\\[ray]')."),
    address: Optional[str] = typer.Option(None, "--address", help="--engine ray: auto (an existing cluster) or HOST:PORT (default: RAY_ADDRESS, the cluster started here by `ray start`, else a local one for this run)."),
) -> None:
    from affcli.errors import ConfigError
    from affcli.report import BASELINES, ReportPlan, build_report

    try:
        seed_list = tuple(int(x) for x in seeds.split(",")) if "," in seeds else int(seeds)
    except ValueError:
        raise ConfigError(f"--seeds expects a count or a comma-separated list of seeds, got {seeds!r}") from None

    chosen = BASELINES if baselines == "all" else () if baselines == "none" else tuple(b.strip() for b in baselines.split(",") if b.strip())
    plan = ReportPlan(scenario, seeds=seed_list, baselines=chosen, out=out, runs=runs, dataset=dataset, config=config,
                      steps=steps, transfer_steps=transfer_steps, init_steps=init_steps, baseline_steps=baseline_steps,
                      transfer=not no_transfer, execution=not no_execution, draws=draws, seed=seed, rollouts_per_object=rollouts_per_object, threads=threads,
                      engine=engine, address=address)
    path = build_report(plan)
    print(f"report {path}")
