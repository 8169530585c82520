"""Root of the CLI: wires the subcommand modules together and turns library errors into exit codes."""

from __future__ import annotations

import sys

import typer

from affcli import __version__
from affcli.cli import collect as collect_cmd
from affcli.cli import dataset as dataset_cmd
from affcli.cli import eval as eval_cmd
from affcli.cli import imitate as imitate_cmd
from affcli.cli import query as query_cmd
from affcli.cli import report as report_cmd
from affcli.cli import train as train_cmd
from affcli.cli import transfer as transfer_cmd

app = typer.Typer(
    name="affcli",
    help="Learn robot affordances across embodiments: collect → train → query → transfer.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"affcli {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """affcli: cross-embodied affordance learning."""


app.command("collect", help=collect_cmd.HELP)(collect_cmd.collect)
app.command("train", help=train_cmd.HELP)(train_cmd.train)
app.command("query", help=query_cmd.HELP)(query_cmd.query)
app.command("transfer", help=transfer_cmd.HELP)(transfer_cmd.transfer)
app.command("imitate", help=imitate_cmd.HELP)(imitate_cmd.imitate)
app.command("eval", help=eval_cmd.HELP)(eval_cmd.eval_)
app.command("report", help=report_cmd.HELP)(report_cmd.report)
app.add_typer(dataset_cmd.app, name="dataset", help="Inspect, validate and plot a dataset store.")


def main() -> None:
    """Console-script entry point: one clear line on stderr and exit 2 for bad input."""
    from affcli.errors import AffcliError

    try:
        app(standalone_mode=False)
    except AffcliError as err:
        print(f"affcli: error: {err}", file=sys.stderr)
        sys.exit(err.exit_code)
    except KeyboardInterrupt:
        print("affcli: interrupted; re-run the same command to resume (for train and transfer, add --resume)", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as ex:
        sys.exit(ex.exit_code)
    except typer.Abort:
        print("affcli: aborted", file=sys.stderr)
        sys.exit(1)
    except Exception as err:  # click usage errors
        import click

        if isinstance(err, click.ClickException):
            err.show()
            sys.exit(2 if isinstance(err, click.UsageError) else err.exit_code)
        raise
