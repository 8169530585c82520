"""The rich console for results (stdout); progress and logs go to stderr."""

from __future__ import annotations


def stdout_console():
    from rich.console import Console

    return Console()


def print_markdown(text: str) -> None:
    """Markdown on stdout: rendered in a terminal; as plain markdown text when stdout is a pipe or a
    file (a CI log, `| cat`), where rich would squeeze a wide table into cells of `0.…`."""
    import sys

    if sys.stdout.isatty():
        from rich.markdown import Markdown

        stdout_console().print(Markdown(text))
    else:
        print(text)


def echo_checkpoint(path) -> None:
    """The result of train/transfer on stdout: the checkpoint and its last held-out errors."""
    import json
    from pathlib import Path

    from rich.table import Table

    path = Path(path)
    print(f"checkpoint {path}")
    from affcli import checkpoint

    best = path.parent / checkpoint.BEST
    if (best / "meta.json").exists():  # what query, eval, imitate and transfer use for the run folder
        rec = checkpoint.load_record(best)
        print(f"best {best} (step {rec.step}, validation error {rec.val_score:.4g}): used for the run folder")
    log = path.parent / "metrics.jsonl"
    lines = log.read_text().splitlines() if log.exists() else []
    if not lines:
        return
    last = json.loads(lines[-1])
    table = Table(title=f"RMS reconstruction, every channel given (step {last['step']})")
    # every channel any set has (a transfer --new-agent run's replay set lacks the new agent)
    channels = list(dict.fromkeys(c for errs in last["rms"].values() for c in errs))
    table.add_column("split")
    for c in channels:
        table.add_column(c, justify="right")
    for split, errs in last["rms"].items():
        table.add_row(split, *(f"{errs[c]:.4g}" if c in errs else "-" for c in channels))
    stdout_console().print(table)
