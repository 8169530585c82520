"""`affcli transfer CHECKPOINT --demo NEW.zarr`: continued training on a new demonstration + replay."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = "Continue training a checkpoint on a new demonstration, mixed with replay of its old data."


def transfer(
    checkpoint: Path = typer.Argument(..., help="Parent checkpoint or run folder (e.g. checkpoints/roll)."),
    demo: Path = typer.Option(..., "--demo", help="Dataset with the new demonstration (e.g. `affcli collect roll --objects cone --agents kuka`)."),
    replay: Optional[Path] = typer.Option(None, "--replay", help="Old dataset to replay (default: the parent's training dataset)."),
    replay_ratio: float = typer.Option(0.5, "--replay-ratio", help="Share of each batch taken from the replay data, in [0, 1)."),
    steps: int = typer.Option(1500, "--steps", min=1, help="Steps of continued training."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="New run folder (default checkpoints/PARENT-DEMO, or checkpoints/DEMO when DEMO starts with PARENT-)."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**32 - 1, help="Sampling seed (default: the parent's)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted transfer run in --out."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder."),
    new_agent: Optional[str] = typer.Option(None, "--new-agent", help="Add this agent of the demo, which the checkpoint has no channel for: its encoder and decoder are trained on the demo (a new robot without retraining everything)."),
    shared: str = typer.Option("finetune", "--shared", help="With --new-agent: finetune (all weights train, with --replay-ratio of the parent's data) or frozen (every other weight stays the parent's; no replay)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress line."),
) -> None:
    from affcli.cli.console import echo_checkpoint
    from affcli.transfer import TransferRun, transfer as run_transfer

    if shared != "finetune" and new_agent is None:
        from affcli.errors import ConfigError

        raise ConfigError("--shared chooses how a --new-agent run trains the shared space: give --new-agent NAME")
    path = run_transfer(TransferRun(checkpoint, demo, replay, replay_ratio, steps, out, seed, resume, overwrite, new_agent, shared),
                        progress=not quiet)
    echo_checkpoint(path)
