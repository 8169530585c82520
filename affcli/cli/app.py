"""Root of the CLI: wires the subcommand modules together and turns library errors into exit codes."""

from __future__ import annotations

import sys

import typer

from affcli import __version__
from affcli.cli import collect as collect_cmd
from affcli.cli import dataset as dataset_cmd
from affcli.cli import ensemble as ensemble_cmd
from affcli.cli import eval as eval_cmd
from affcli.cli import execute as execute_cmd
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
app.command("execute", help=execute_cmd.HELP)(execute_cmd.execute)
app.command("eval", help=eval_cmd.HELP)(eval_cmd.eval_)
app.command("ensemble", help=ensemble_cmd.HELP)(ensemble_cmd.ensemble)
app.command("report", help=report_cmd.HELP)(report_cmd.report)
app.add_typer(dataset_cmd.app, name="dataset", help="Inspect, validate, plot, merge, filter, split, migrate and import dataset stores.")


def _click_exceptions():
    """The exception classes of the click that typer runs on: recent typer ships its own copy
    (`typer._click`, as 0.29 does), older ones use the `click` package; isinstance checks need the right one."""
    try:
        from typer._click import exceptions as ex
    except ImportError:  # typer with the external click
        from click import exceptions as ex
    return ex


def _one_line(text: str) -> str:
    return "; ".join(part.strip() for part in str(text).strip().splitlines() if part.strip())


def error(message: str) -> None:
    """The one stderr line every failure the user can act on gets."""
    print(f"affcli: error: {_one_line(message)}", file=sys.stderr)


def interrupted() -> int:
    print("affcli: interrupted; re-run the same command to resume (for train and transfer, add --resume)", file=sys.stderr)
    return 130


def run(argv: list[str] | None = None) -> int:
    """Run the CLI on argv (default sys.argv[1:]) and return its exit code: 0 success, 2 bad input
    (one `affcli: error:` line on stderr), 130 interrupted. A traceback means a bug in affcli."""
    from affcli.errors import AffcliError

    ex = _click_exceptions()
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        rv = app(args=args, prog_name="affcli", standalone_mode=False)
    except AffcliError as err:
        error(str(err))
        return err.exit_code
    except KeyboardInterrupt:
        return interrupted()
    except ex.NoArgsIsHelpError as err:  # bare `affcli` or `affcli dataset`: the help, then the error line
        print(err.format_message())
        error("no command given; choose one of the commands above")
        return 2
    except ex.UsageError as err:
        cmd = err.ctx.command_path if err.ctx is not None else "affcli"
        error(f"{err.format_message()} (see '{cmd} --help')")
        return 2
    except ex.ClickException as err:
        error(err.format_message())
        return 2
    except (typer.Abort, getattr(ex, "Abort", typer.Abort)):  # an EOF on standard input becomes Abort
        error("unexpected end of input")
        return 2
    except (typer.Exit, getattr(ex, "Exit", typer.Exit)) as err:
        rv = err.exit_code
    except MemoryError:
        error("out of memory: the inputs or sizes given are too large for this machine")
        return 2
    except OSError as err:  # the environment refused a read or write (no space, no permission, not a folder)
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        error(f"{where}{err.strerror or err}")
        return 2
    if rv == 130:  # typer turns KeyboardInterrupt into Exit(130), which standalone_mode=False returns
        return interrupted()
    return rv if isinstance(rv, int) else 0


def main() -> None:
    """Console-script entry point."""
    sys.exit(run())
