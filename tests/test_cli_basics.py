import subprocess
import sys

from affcli import __version__

from conftest import run_cli


def test_version():
    proc = run_cli("--version", check_rc=0)
    assert proc.stdout.strip() == f"affcli {__version__}"


def test_help_imports_no_heavy_modules():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from affcli.cli.app import app\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0 and 'collect' in r.output, r.output\n"
        "heavy = [m for m in ('torch', 'pybullet', 'zarr', 'open3d', 'numpy', 'matplotlib') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "", f"--help imported {proc.stdout.strip()}"


def test_unknown_scenario_is_exit_2():
    proc = run_cli("collect", "nosuch", check_rc=2)
    assert "unknown scenario 'nosuch'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_help_texts_have_no_bracket_that_rich_would_eat():
    """Typer renders help with rich, which reads `[word]` / `[word: ...]` as markup and drops it
    (an option's default, `affcli[ray]`): literal brackets must be escaped as `\\[`."""
    import re

    import click
    import typer

    from affcli.cli.app import app

    markup = re.compile(r"(?<!\\)\[[A-Za-z/#@][^\]\n]*\]")

    def walk(cmd: click.Command, path: str):
        yield path, cmd.help or ""
        for p in cmd.params:
            yield f"{path} {p.name}", getattr(p, "help", None) or ""
        for name, sub in getattr(cmd, "commands", {}).items():
            yield from walk(sub, f"{path} {name}")

    eaten = [(where, m.group()) for where, text in walk(typer.main.get_command(app), "affcli")
             for m in markup.finditer(text)]
    assert not eaten, eaten
