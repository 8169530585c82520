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


@pytest.mark.parametrize("scenario, line, message", [
    ("roll", "wait = 2.0", "lacks [motion] wait"),
    ("move", "calibration_headings = 5", "lacks [motion] calibration_headings"),
])
def test_user_config_missing_key(tmp_path, scenario, line, message):
    from affcli.sim.scenarios import _DIR

    text = (_DIR / f"{scenario}.toml").read_text()
    assert any(row.startswith(line) for row in text.splitlines())
    user = tmp_path / "mine.toml"
    user.write_text("\n".join(row for row in text.splitlines() if not row.startswith(line)))
    proc = run_cli("collect", scenario, "--config", str(user), "-q", "--out", str(tmp_path / "x.zarr"), check_rc=2)
    assert message in proc.stderr and "Traceback" not in proc.stderr
