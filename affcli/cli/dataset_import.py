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
    skip_bad: bool = typer.Option(False, "--skip-bad", help="Leave bad episodes out (each named on stderr and in the "
                                  "manifest) instead of refusing the whole folder."),
) -> None:
    """Import real recordings as a dataset store (the schema of a collected one); every episode is checked
    first, and any problem leaves nothing written (or, with --skip-bad, that episode out)."""
    from affcli.recordings import import_recordings as run_import

    store, skipped = run_import(folder, scenario_file, out, overwrite=overwrite, skip_bad=skip_bad)
    for bad in skipped:
        typer.echo(f"affcli: skipped episode {bad['episode']}: {bad['problem']}", err=True)
    typer.echo(f"{store.path}: {store.committed} episodes imported (scenario {store.manifest['scenario']})")
