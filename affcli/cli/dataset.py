"""`affcli dataset info|validate|show|export`: look into a dataset store.

Only typer and the standard library at module level: `affcli --help` must not import zarr,
numpy or matplotlib, so each command imports what it needs when it runs. Library errors
(StoreError, InputError) propagate to the root `main()`, which prints them and exits 2.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

app = typer.Typer(no_args_is_help=True)

DatasetArg = typer.Argument(..., help="Dataset store, e.g. datasets/grasp.zarr.", show_default=False)


@app.command()
def info(
    dataset: Path = DatasetArg,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
) -> None:
    """Summarise a dataset: scenario, status, agents, objects and outcome counts."""
    from affcli.data.inspect import dataset_info
    from affcli.data.store import DatasetStore

    summary = dataset_info(DatasetStore.open(dataset))
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        _print_info(summary)


@app.command()
def validate(dataset: Path = DatasetArg) -> None:
    """Check a dataset thoroughly (manifest, arrays, chunks, values, stats); exit 2 if anything is wrong."""
    from affcli.data.store import DatasetStore

    from affcli.errors import ConfigError, StoreError
    from affcli.sim.scenarios import available, check_config

    store = DatasetStore.open(dataset, check=False)  # validate lists every problem, not open's first few
    store.validate()
    manifest = store.manifest
    try:  # the scenario config it was collected with must pass today's checks (signs, ranges, keys)
        if manifest["scenario"] in available():  # a store written by other tools has no affcli scenario
            check_config(manifest["scenario"], manifest["config"])
    except ConfigError as err:
        raise StoreError(f"{dataset} was collected with an invalid scenario config: {err}") from None
    typer.echo(f"{dataset}: ok ({store.committed} rollouts, scenario {store.manifest['scenario']})")


@app.command()
def show(
    dataset: Path = DatasetArg,
    rollout: int = typer.Option(0, "--rollout", "-r", help="Index of the rollout to plot."),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="PNG to write, or a folder for it [default: <dataset name>-rollout<I>.png]."
    ),
) -> None:
    """Plot one rollout (depth image, effect and joint trajectories) to a PNG."""
    from affcli.data.inspect import show_rollout
    from affcli.data.store import DatasetStore

    from affcli.errors import InputError
    from affcli.io import output_file

    default = Path(f"{dataset.stem}-rollout{rollout}.png")
    target = default if out is None else out / default if out.is_dir() else out  # a folder: the default name in it
    if target.suffix.lower() != ".png":
        raise InputError(f"--out {out} must name a .png file or an existing folder")
    output_file(target)
    store = DatasetStore.open(dataset)
    written = show_rollout(store, rollout, target)
    typer.echo(str(written))  # the result: where the figure is


@app.command()
def export(
    dataset: Path = DatasetArg,
    rollout: int = typer.Option(0, "--rollout", "-r", help="Index of the rollout to export."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the files."),
) -> None:
    """Write one rollout as query inputs: object.png/.npy, effect.npy, effect_final.npz, AGENT.npy."""
    from affcli.data.inspect import export_rollout
    from affcli.data.store import DatasetStore

    for path in export_rollout(DatasetStore.open(dataset), rollout, out):
        typer.echo(str(path))


def _print_info(summary: dict[str, Any]) -> None:
    """Human-readable tables on stdout."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(f"[bold]{summary['path']}[/bold]")
    console.print(f"scenario  {summary['scenario']}")
    console.print(f"status    {summary['status']}")
    console.print(f"rollouts  {summary['rollouts']} of {summary['n_rows']} planned")
    console.print(f"agents    {', '.join(summary['agents'])}")
    if summary.get("effect"):
        effect = summary["effect"]
        console.print(f"effect    {effect.get('name')} ({effect.get('dim')}-d, {effect.get('units')})")

    objects = Table(title="objects")
    for column in ("name", "params", "split"):
        objects.add_column(column)
    for obj in summary["objects"]:
        params = ", ".join(f"{k}={v}" for k, v in obj["params"].items())
        objects.add_row(obj["name"], params, str(obj["split"]))
    console.print(objects)

    from affcli.data.inspect import outcome_table

    console.print(outcome_table(summary))
