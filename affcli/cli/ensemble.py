"""`affcli ensemble RUN RUN [RUN...] --out DIR`: runs of one model on one dataset made one checkpoint."""

from __future__ import annotations

from pathlib import Path

import typer

HELP = ("Make several runs of one model on one dataset (e.g. --seed 0, 1, 2) one checkpoint: query, imitate, "
        "execute and eval then mix their predictions (its std calibrated on the validation rows).")


def ensemble(
    runs: list[Path] = typer.Argument(..., help="Run or checkpoint folders: at least two, trained on the same dataset and rows."),
    out: Path = typer.Option(..., "--out", "-o", help="Ensemble folder (holds ensemble.json; the members' weights stay where they are)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an ensemble already in --out."),
) -> None:
    from affcli.make_ensemble import make_ensemble

    path = make_ensemble(runs, out, overwrite)
    print(f"wrote {path / 'ensemble.json'} ({len(runs)} members)")
