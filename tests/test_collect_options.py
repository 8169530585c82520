"""The scenario-specific collect options (roll --directions, move --demos) and object selection:
bad input is one clear message and exit 2, nothing written."""

import pytest

from conftest import run_cli


@pytest.mark.parametrize("args, message", [
    (["roll", "--directions", "up"], "unknown push direction"),
    (["roll", "--demos"], "demos"),
    (["insert", "--demos"], "demos"),
    (["grasp", "--directions", "left"], "directions"),
    (["move", "--directions", "left"], "directions"),
    (["roll", "--objects", "pyramid"], "pyramid"),
    (["move", "--agents", "kuka"], "kuka"),
])
def test_bad_input(tmp_path, args, message):
    proc = run_cli("collect", *args, "-q", "--out", str(tmp_path / "x.zarr"), check_rc=2)
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("affcli: error:") and proc.stdout == ""
    assert not (tmp_path / "x.zarr").exists()
