"""`affcli execute`: generate an agent's action for held-out rollouts and execute it in simulation."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

HELP = ("Generate an agent's action from another agent's action or from an effect for the held-out rollouts "
        "of a store, execute each in PyBullet from its rollout's start state, and score the outcome "
        "(execution.md/json).")


def execute(
    checkpoint: Path = typer.Argument(..., help="Checkpoint or run folder: ours, a concatenation baseline or knn."),
    agent: str = typer.Option(..., "--agent", "-a", help="The agent whose action is generated and executed."),
    source: str = typer.Option("effect", "--from", help="What it is generated from: effect, object+effect, or another agent (the object image + that agent's action)."),
    dataset: Optional[Path] = typer.Option(None, "--dataset", help="Store whose held-out rollouts are the queries (default: the run's)."),
    index: Optional[int] = typer.Option(None, "--index", "-i", help="One source rollout: its row in the store."),
    limit: Optional[int] = typer.Option(None, "--limit", help="At most this many source rollouts, spread evenly over the held-out ones."),
    obs: int = typer.Option(5, "--obs", help="Observation points of each given trajectory (random times), as in `affcli eval`."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for execution.md and execution.json."),
    as_json: bool = typer.Option(False, "--json", help="Print execution.json on stdout."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed of the observation times (physics is deterministic)."),
    pick: bool = typer.Option(False, "--pick", help="Replace an action flagged ambiguous by one valid alternative: the recorded action whose predicted effect on this object is nearest the requested one, adapted by the model."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    import json

    from affcli.execution import ExecuteConfig, markdown
    from affcli.execution import execute as run

    ec = ExecuteConfig(checkpoint, agent, source, dataset, index, limit, obs, out, seed, pick)
    outcome = run(ec) if quiet or index is not None else _with_progress(run, ec)
    if as_json:
        print(json.dumps(outcome.to_json(), indent=1))
        return
    from affcli.cli.console import print_markdown

    print_markdown(markdown(outcome))
    if outcome.written:
        print("wrote " + ", ".join(outcome.written))


def _with_progress(run, ec):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("execute"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=Console(stderr=True)) as bar:
        task = bar.add_task("", total=None)
        return run(ec, progress=lambda done, total: bar.update(task, completed=done, total=total))
