"""`affcli dataset info|validate|show|export|merge|filter|split|migrate`: look into a dataset store,
and make new stores from existing ones (docs/datasets.md).

Only typer and the standard library at module level: `affcli --help` must not import zarr,
numpy or matplotlib, so each command imports what it needs when it runs. Library errors
(StoreError, InputError) propagate to the root `main()`, which prints them and exits 2.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from affcli.cli.dataset_import import import_recordings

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
    rollout: int | None = typer.Option(None, "--rollout", "-r", help="Index of the rollout to plot \\[default: 0]."),
    rollouts: str | None = typer.Option(
        None, "--rollouts", help="Many rollouts at once, e.g. 0:40 or 0:10,20:30: a contact sheet and an effect overlay."
    ),
    per_outcome: int | None = typer.Option(
        None, "--per-outcome", min=1, help="Many rollouts at once: the first N rollouts of each outcome."
    ),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="PNG to write, or a folder for it \\[default: <dataset name>-rollout<I>.png, "
        "or <dataset name>-rollouts.png and ...-rollouts-effects.png for many]."
    ),
) -> None:
    """Plot one rollout (depth image, effect and joint trajectories), or many (a contact sheet of depth
    images and the effect trajectories overlaid by outcome), to PNG."""
    from affcli.data.inspect import show_rollout, show_rollouts
    from affcli.data.store import DatasetStore

    from affcli.errors import InputError
    from affcli.io import output_file

    many = rollouts is not None or per_outcome is not None
    if sum(x is not None for x in (rollout, rollouts, per_outcome)) > 1:
        raise InputError("give one of --rollout, --rollouts and --per-outcome")
    default = Path(f"{dataset.stem}-rollouts.png" if many else f"{dataset.stem}-rollout{rollout or 0}.png")
    target = default if out is None else out / default if out.is_dir() else out  # a folder: the default name in it
    if target.suffix.lower() != ".png":
        raise InputError(f"--out {out} must name a .png file or an existing folder")
    output_file(target)
    store = DatasetStore.open(dataset)
    written = show_rollouts(store, rollouts, per_outcome, target) if many else [show_rollout(store, rollout or 0, target)]
    for path in written:
        typer.echo(str(path))  # the result: where the figures are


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


OutOption = typer.Option(..., "--out", "-o", help="The new store (refused if it exists, unless --overwrite).", show_default=False)
OverwriteOption = typer.Option(False, "--overwrite", help="Replace an existing store at --out (only an affcli store).")


@app.command()
def merge(
    datasets: list[Path] = typer.Argument(..., help="Two or more stores of one scenario.", show_default=False),
    out: Path = OutOption,
    dedupe: bool = typer.Option(False, "--dedupe", help="Keep the first copy of rollouts that occur in several stores."),
    overwrite: bool = OverwriteOption,
) -> None:
    """Merge stores of the same scenario and schema into a new store (object and agent tables united)."""
    from affcli.data.merge import merge_stores

    store, dropped = merge_stores(datasets, out, dedupe=dedupe, overwrite=overwrite)
    typer.echo(f"{store.path}: {store.committed} rollouts from {len(datasets)} stores"
               + (f" ({dropped} duplicates dropped)" if dropped else ""))


@app.command("filter")
def filter_(
    dataset: Path = DatasetArg,
    out: Path = OutOption,
    objects: list[str] | None = typer.Option(None, "--objects", help="Keep these objects (repeatable; a name or a family)."),
    agents: list[str] | None = typer.Option(None, "--agents", help="Keep these agents (repeatable)."),
    outcomes: list[str] | None = typer.Option(None, "--outcome", help="Keep rollouts with this outcome (repeatable)."),
    rollouts: str | None = typer.Option(None, "--rollouts", help="Keep these rollout indices, e.g. 0:40,45."),
    overwrite: bool = OverwriteOption,
) -> None:
    """Write the rollouts that match every criterion given to a new store."""
    from affcli.data.subset import RowFilter, filter_store

    keep = RowFilter(objects or None, agents or None, outcomes or None, rollouts)
    store = filter_store(dataset, out, keep, overwrite=overwrite)
    typer.echo(f"{store.path}: {store.committed} rollouts")


@app.command()
def split(
    dataset: Path = DatasetArg,
    out: Path = OutOption,
    by: str = typer.Option(..., "--by", help="object: whole objects are test; row: whole affordance tuples are test."),
    test: list[str] | None = typer.Option(None, "--test", help="--by object: these objects are test (repeatable; a name or a family)."),
    test_fraction: float | None = typer.Option(None, "--test-fraction", help="A random fraction of the objects (--by object) or tuples (--by row) is test."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed of the random choice (--test-fraction)."),
    split_tuples: bool = typer.Option(False, "--split-tuples", help="--by row: choose single rollouts, so a tuple may be on both sides."),
    overwrite: bool = OverwriteOption,
) -> None:
    """Write a copy of a store with its train/test split re-assigned (by object or by row)."""
    from affcli.data.split import split_store
    from affcli.data.tuples import load_rollouts

    store = split_store(dataset, out, by, test or None, test_fraction, seed, split_tuples, overwrite=overwrite)
    train = int(load_rollouts(store.path).train_mask().sum())
    typer.echo(f"{store.path}: {store.committed} rollouts, {train} train, {store.committed - train} test")


@app.command()
def migrate(
    dataset: Path = DatasetArg,
    out: Path | None = typer.Option(None, "--out", "-o", help="Write the migrated store here instead of in place."),
    overwrite: bool = OverwriteOption,
) -> None:
    """Bring a store written by an older affcli to the current manifest schema (in place, or to --out)."""
    from affcli.data.migrate import migrate_store
    from affcli.data.schema import SCHEMA_VERSION

    store, version = migrate_store(dataset, out, overwrite=overwrite)
    if version == SCHEMA_VERSION and out is None:
        typer.echo(f"{store.path}: already at schema version {SCHEMA_VERSION}; nothing to do")
    else:
        typer.echo(f"{store.path}: schema version {version} -> {SCHEMA_VERSION}")


app.command("import")(import_recordings)  # `affcli dataset import DIR`: its own module, affcli/cli/dataset_import.py


def _print_info(summary: dict[str, Any]) -> None:
    """Human-readable tables on stdout."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(f"[bold]{summary['path']}[/bold]")
    console.print(f"scenario  {summary['scenario']}")
    console.print(f"status    {summary['status']}")
    console.print(f"rollouts  {summary['rollouts']} of {summary['n_rows']} planned")
    console.print(f"schema    version {summary['schema_version']}")
    console.print(f"agents    {', '.join(summary['agents'])}")
    if summary.get("effect"):
        effect = summary["effect"]
        console.print(f"effect    {effect.get('name')} ({effect.get('dim')}-d, {effect.get('units')})")

    derivation = summary.get("derivation")
    if derivation:
        sources = "; ".join(f"{src['path']} rows {src['rows']}" for src in derivation["sources"])
        console.print(f"derived   {derivation['operation']} of {sources}")

    objects = Table(title="objects")
    for column in ("name", "params", "split"):
        objects.add_column(column)
    for obj in summary["objects"]:
        params = ", ".join(f"{k}={v}" for k, v in obj["params"].items())
        objects.add_row(obj["name"], params, str(obj["split"]))
    console.print(objects)

    from affcli.data.inspect import outcome_table

    console.print(outcome_table(summary))
