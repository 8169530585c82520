"""`affcli collect SCENARIO`: PyBullet rollouts of one of the paper's experiments into a Zarr store."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = "Collect PyBullet rollouts of a scenario (insert, grasp, roll, move) into a Zarr dataset; resumes an unfinished one."


def collect(
    scenario: str = typer.Argument(..., help="Scenario name: insert, grasp, roll, move."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output store (default datasets/SCENARIO.zarr)."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Run seed: the same seed gives the same dataset."),
    workers: Optional[int] = typer.Option(None, "--workers", "-j", min=1, help="Worker processes (default: number of cores)."),
    rollouts_per_object: Optional[int] = typer.Option(None, "--rollouts-per-object", "-k", min=1, help="Override the scenario's rollouts per (agent, object)."),
    config: Optional[Path] = typer.Option(None, "--config", help="Your own scenario TOML (same keys as the shipped one)."),
    objects: Optional[list[str]] = typer.Option(None, "--objects", help="Collect only these objects (repeatable; a name or a family, e.g. roll's 'cylinder')."),
    agents: Optional[list[str]] = typer.Option(None, "--agents", help="Collect only these agents (repeatable)."),
    directions: Optional[list[str]] = typer.Option(None, "--directions", help="roll: collect only these push directions (repeatable): left, right, straight."),
    demos: bool = typer.Option(False, "--demos", help="move: record experimenter pushes (no robot) as imitation demonstrations."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing store."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    engine: str = typer.Option("local", "--engine", help="local: worker processes here; ray: Ray tasks on a cluster (pip install 'affcli\\[ray]')."),
    address: Optional[str] = typer.Option(None, "--address", help="--engine ray: auto (an existing cluster) or HOST:PORT (default: RAY_ADDRESS, the cluster started here by `ray start`, else a local one started for this run)."),
) -> None:
    from affcli.collect import CollectConfig, collect as run_collect
    from affcli.cli.console import stdout_console
    from affcli.data.inspect import dataset_info, outcome_table

    overrides: dict = {}
    if directions:
        overrides["directions"] = list(directions)
    if demos:
        overrides["demos"] = True
        if rollouts_per_object is not None:  # -k counts what is collected: here the demos
            overrides["demos_per_object"] = rollouts_per_object
    cc = CollectConfig(
        scenario=scenario, out=out, seed=seed, workers=workers, rollouts_per_object=rollouts_per_object,
        config_path=config, overwrite=overwrite, objects=objects or None, agents=agents or None,
        overrides=overrides, engine=engine, address=address,
    )
    store = run_collect(cc, progress=not quiet)
    info = dataset_info(store)
    typer.echo(f"{store.path}: {info['rollouts']} rollouts of scenario {info['scenario']} ({info['status']})")
    stdout_console().print(outcome_table(info))
