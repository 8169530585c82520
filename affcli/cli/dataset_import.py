"""`affcli dataset import DIR --scenario-file S.toml --out DS`: real recordings into a dataset store
(affcli/recordings.py, docs/datasets-import.md).

Only typer and the standard library at module level (`affcli --help` stays light); errors propagate
to the root `main()`, which prints them and exits 2.
"""

from __future__ import annotations

from pathlib import Path

import typer


def import_recordings(
    folder: Path = typer.Argument(..., help="Folder of recorded episodes: one subfolder each with meta.json, depth.png, "
                                  "effect.csv and AGENT.csv (docs/datasets-import.md).", show_default=False),
    scenario_file: Path = typer.Option(..., "--scenario-file", "-s", help="The lab scenario TOML: agents and their joint "
                                       "columns, objects with splits, actions, outcomes, effect columns, T, image_size, "
                                       "the \\[depth] method.", show_default=False),
    out: Path = typer.Option(..., "--out", "-o", help="The new dataset store, e.g. datasets/lab.zarr.", show_default=False),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing affcli store at --out."),
) -> None:
    """Import real recordings as a dataset store (the schema of a collected one); every episode is checked
    first, and any problem leaves nothing written."""
    from affcli.recordings import import_recordings as run_import

    store = run_import(folder, scenario_file, out, overwrite=overwrite)
    typer.echo(f"{store.path}: {store.committed} episodes imported (scenario {store.manifest['scenario']})")
