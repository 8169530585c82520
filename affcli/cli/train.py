"""`affcli train DATASET`: fit the blended CNMP and write checkpoints."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

HELP = ("Train the blended multi-channel CNMP (or a baseline: --model baseline-concat | knn) on a dataset's "
        "training split (checkpoints, metrics, latents).")


def train(
    dataset: Path = typer.Argument(..., help="Dataset store made by `affcli collect` (e.g. datasets/insert.zarr)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run folder (default checkpoints/DATASET_NAME)."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Total optimiser steps (a resumed run continues up to it)."),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", min=1, help="Affordance tuples per step."),
    lr: Optional[float] = typer.Option(None, "--lr", help="Adam learning rate, the peak of its schedule (default: the scenario's, 1e-3; move 2e-3)."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, max=2**32 - 1, help="Seed of initialisation and sampling: same seed, same model."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML with \\[model] and \\[train] tables (flags override it)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its last checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress line."),
    model: str = typer.Option("blended-cnmp", "--model", help="blended-cnmp (ours), baseline-concat (Zambelli-style concatenation) or knn (nearest training rollout)."),
    loss: str = typer.Option("nll", "--loss", help="baseline-concat: nll or mse."),
    time: bool = typer.Option(True, "--time/--no-time", help="baseline-concat: append the step's time features to its input."),
    threads: Optional[int] = typer.Option(None, "--threads", min=0, help="torch CPU threads (0 = one per free core, re-measured every 5 s; the default). Also on --resume."),
    objects: Optional[list[str]] = typer.Option(None, "--objects", help="Train on these objects only (names or families, e.g. roll's cylinder); repeatable."),
    val_objects: Optional[list[str]] = typer.Option(None, "--val-objects", help="Keep these training objects (names or families) out of training as the validation rows, for the checkpoint and std map chosen on unseen objects; repeatable (train.val_objects)."),
    ddp: int = typer.Option(1, "--ddp", min=1, help="Data-parallel training in N processes on this machine (gloo on CPU, nccl on GPUs), as `torchrun --nproc-per-node N -m affcli train …` does; --batch-size is the batch of all N together; a resumed run needs the same N."),
) -> None:
    from affcli import distributed
    from affcli.errors import InputError

    ranks = distributed.requested_size()  # > 1: this process is a rank (torchrun, or started by --ddp)
    if ddp > 1 and ranks == 1:  # the user's command: start the ranks, each of which runs this command line
        if sys.argv[1:2] != ["train"]:
            raise InputError("--ddp runs the command line again in each process: give it to the `affcli train` command")
        raise SystemExit(distributed.launch(ddp, [sys.executable, "-m", "affcli", *sys.argv[1:]]))  # the ranks have printed all there is to say
    if ddp > 1 and ranks != ddp:
        raise InputError(f"--ddp {ddp} but WORLD_SIZE is {ranks} (torchrun starts the processes: leave out --ddp)")
    from affcli.cli.console import echo_checkpoint
    from affcli.model.baseline import BaselineConfig
    from affcli.model.config import load_config_file
    from affcli.model.kinds import check_kind
    from affcli.selection import train_and_select as run_train
    from affcli.train import TrainRun

    mcfg, tcfg = load_config_file(config)
    for name, value in (("steps", steps), ("batch_size", batch_size), ("lr", lr), ("seed", seed)):
        if value is not None:
            setattr(tcfg, name, value)
    if val_objects:
        tcfg.val_objects = tuple(o.strip() for item in val_objects for o in item.split(",") if o.strip())
    if resume and any(v is not None for v in (batch_size, lr, seed, config, val_objects)):
        typer.echo("affcli: --resume continues with the run's own configuration; only --steps is taken from the command line", err=True)
    check_kind(model)
    names = [o for item in objects or [] for o in item.split(",") if o.strip()] or None
    run = TrainRun(dataset, out, mcfg, tcfg, resume, overwrite, model, BaselineConfig(loss, time).validate(), names,
                   threads)
    path = run_train(run, progress=not quiet,
                     steps_override=steps if resume else None)
    if path is not None:  # rank 0 (or the one process) says where the run is
        echo_checkpoint(path)
