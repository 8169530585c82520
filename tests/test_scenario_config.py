"""Scenario configs are validated when loaded (affcli.sim.scenarios.check_config): unknown keys, wrong
types, signs and ranges, and the cross-key geometry each scenario relies on. Pure config checks: no
physics, no collection (one CLI run at the end)."""

import copy
import json
import math

import pytest

from affcli.errors import ConfigError
from affcli.sim.scenarios import SCENARIOS, _DIR, check_config, load_config
from conftest import DELETE, set_path



def shipped(name: str) -> dict:
    return copy.deepcopy(load_config(name))


def edited(name: str, path: tuple, value) -> dict:
    """The shipped config with the value at `path` (keys and list indices) replaced (or deleted)."""
    return set_path(shipped(name), path, value)


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_configs_pass(name):
    cfg = load_config(name)
    check_config(name, cfg)
    # as a dataset manifest stores it (JSON), it still passes, and checking changes nothing
    stored = json.loads(json.dumps(cfg))
    check_config(name, stored)
    assert stored == json.loads(json.dumps(load_config(name)))


@pytest.mark.parametrize("name, overrides", [
    ("roll", dict(overrides={"directions": ["left"]})),
    ("roll", dict(agents=["kuka"], objects=["cylinder"], rollouts_per_object=1)),
    ("move", dict(overrides={"demos": True})),
    ("grasp", dict(agents=["baxter"], objects=["cuboid_30"])),
    ("insert", dict(rollouts_per_object=2, objects=["opening_21", "opening_43"])),
])
def test_collect_overrides_stay_valid(name, overrides):
    """collect adds its command-line overrides before checking; a store's manifest config (after them)
    re-checks clean."""
    from affcli.collect import CollectConfig, scenario_config

    cfg = scenario_config(CollectConfig(scenario=name, **overrides))
    check_config(name, json.loads(json.dumps(cfg)))


BAD = [
    # -- insert ------------------------------------------------------------------------------------
    ("insert", ("rollout_per_object",), 3, "unknown key 'rollout_per_object' at the top level"),
    ("insert", ("rod", "sid"), 0.03, "unknown key 'sid' in [rod] (known: side, length"),
    ("insert", ("objects", 0, "colour"), [1, 0, 0, 1], "unknown key 'colour' in [[objects]] 'opening_18'"),
    ("insert", ("objects", 0, "density"), 500.0, "unknown key 'density' in [[objects]] 'opening_18'"),
    ("insert", ("rod", "side"), -0.02, "insert config: [rod] side must be > 0, got -0.02"),
    ("insert", ("rod", "side"), "0.03", "[rod] side must be a number, got '0.03'"),
    ("insert", ("rod", "mass"), True, "[rod] mass must be a number, got true"),
    ("insert", ("rod", "length"), math.nan, "[rod] length must be a finite number"),
    ("insert", ("rod",), DELETE, "lacks [rod]"),
    ("insert", ("motion", "force_limit"), 0.0, "[motion] force_limit must be > 0"),
    ("insert", ("motion", "start_height"), -0.08, "[motion] start_height must be > 0"),
    ("insert", ("motion", "end_height"), 0.12, "end_height (0.12) must be below start_height"),  # a descent upwards
    ("insert", ("motion", "inserted_depth"), 0.05, "must exceed [motion] inserted_depth"),
    ("insert", ("motion", "hold"), -0.1, "[motion] hold must be >= 0"),
    ("insert", ("noise", "aim"), -0.001, "[noise] aim must be >= 0"),
    ("insert", ("camera", "near"), 1.5, "near (1.5) and far (1.0) must satisfy 0 < near < far"),
    ("insert", ("camera", "far"), 0.05, "near (0.05) and far (0.05)"),
    ("insert", ("camera", "fov_deg"), 180.0, "[camera] fov_deg must be < 180"),
    ("insert", ("objects", 0, "depth"), 0.3, "depth (0.3) must be below [motion] start_height"),  # taller than the rod's start
    ("insert", ("objects", 0, "depth"), 0.48, "not beyond the camera's near plane"),  # taller than the camera sees
    ("insert", ("objects", 0, "width"), 1.5, "off the table"),
    ("insert", ("objects", 0, "opening"), 0.2, "opening (0.2) must be smaller than width (0.16)"),
    ("insert", ("objects", 0, "shape"), "box", "[[objects]] 'opening_18' shape must be one of plate, got 'box'"),
    ("insert", ("objects", 0, "insertable"), "no", "[[objects]] 'opening_18' insertable must be true or false"),
    ("insert", ("agents",), ["kuka"], "agents[0] must be one of ur10, got 'kuka'"),
    ("insert", ("rollouts_per_object",), 2.5, "rollouts_per_object must be an integer, got 2.5"),
    ("insert", ("T",), 5, "T must be >= 10, got 5"),
    ("insert", ("T",), 100.0, "T must be an integer, got 100.0"),
    ("insert", ("image_size",), [64, 64.0], "image_size[1] must be an integer"),
    ("insert", ("image_size",), [64], "image_size must have exactly 2 entries"),
    ("insert", ("scenario",), "grasp", "scenario must be one of insert"),
    # -- grasp -------------------------------------------------------------------------------------
    ("grasp", ("motion", "lifted_threshold"), 0.3, "lifted_threshold (0.3) must be below lift_height"),
    ("grasp", ("motion", "clearance"), -0.12, "[motion] clearance must be > 0"),
    ("grasp", ("motion", "approach"), 0, "[motion] approach must be > 0, got 0"),
    ("grasp", ("agent_params", "ur5"), {"tcp_height": 0.03}, "unknown table [agent_params.ur5]"),
    ("grasp", ("agent_params", "ur10", "tcp_heigt"), 0.03, "unknown key 'tcp_heigt' in [agent_params.ur10]"),
    ("grasp", ("agent_params", "baxter"), DELETE, "lacks [agent_params.baxter] tcp_height"),
    ("grasp", ("agent_params", "ur10", "tcp_height"), 0.1, "tcp_height (0.1) must be below the top of [[objects]] 'cuboid_30'"),
    ("grasp", ("agent_params", "ur10", "tcp_height"), False, "[agent_params.ur10] tcp_height must be a number, got false"),
    ("grasp", ("objects", 0, "size"), [0.03, 0.03], "[[objects]] 'cuboid_30' size must have exactly 3 entries"),
    ("grasp", ("objects", 0, "size"), [0.03, -0.03, 0.08], "[[objects]] 'cuboid_30' size[1] must be > 0"),
    ("grasp", ("objects", 0, "size"), [0.03, 0.03, 0.7], "not beyond the camera's near plane"),  # taller than the camera's eye
    ("grasp", ("objects", 0, "radius"), 0.03, "[[objects]] 'cuboid_30' has 'radius', which a box does not have"),
    ("grasp", ("objects", 0, "shape"), "sphere", "[[objects]] 'cuboid_30' shape must be one of box, cylinder, cross, got 'sphere'"),
    ("grasp", ("motion", "guard_force"), 0.0, "[motion] guard_force must be > 0"),
    ("grasp", ("objects", 10, "lying"), True, "unknown key 'lying' in [[objects]] 'cylinder_35'"),  # upright cylinders only
    ("grasp", ("objects", 12, "thickness"), 0.05, "thickness (0.05) must be smaller than its footprint"),
    ("roll", ("objects", 0, "radius"), 0.03, "has 'radius', which a box does not have"),
    ("grasp", ("objects", 0, "graspable"), ["ur11"], "graspable[0] is an unknown agent 'ur11'"),
    ("grasp", ("objects", 1, "name"), "cuboid_30", "names must be unique; 'cuboid_30' appears more than once"),
    ("grasp", ("objects", 0, "split"), "val", "is an unknown split 'val'"),
    ("grasp", ("objects",), [], "objects must have at least 1 entry"),
    ("grasp", ("camera", "target"), [0.0, 0.0, 0.6], "eye and target must differ"),
    ("grasp", ("camera", "up"), [0.0, 0.0, 1.0], "not along the view axis"),
    ("grasp", ("camera", "eye"), [0.0, 0.0, -0.6], "must be above the table top"),  # under the table looking up
    ("grasp", ("camera", "target"), [2.0, 0.0, 0.0], "does not see the objects' place"),
    ("grasp", ("camera", "far"), 0.3, "sees the table at the objects' place at depth 0.6 m, outside near..far"),
    ("grasp", ("noise", "yaw"), -0.15, "[noise] yaw must be >= 0"),
    ("grasp", ("noise", "xy"), "0.01", "[noise] xy must be a number"),
    # -- roll --------------------------------------------------------------------------------------
    ("roll", ("directions",), ["up"], "unknown push direction 'up'"),
    ("roll", ("directions",), [], "directions must have at least 1 entry"),
    ("roll", ("directions",), ["left", "left"], "directions must not repeat an entry"),
    ("roll", ("motion", "wait"), DELETE, "lacks [motion] wait"),
    ("roll", ("motion", "push"), -0.5, "[motion] push must be > 0"),
    ("roll", ("motion", "approach_height"), -0.16, "[motion] approach_height must be > 0"),
    ("roll", ("motion", "approach_height"), 0.03, "[actions.push] lowest push height ([motion] clearance - lowest = 0.038) "
                                                  "must be below [motion] approach_height"),  # descends upwards
    ("roll", ("motion", "approach_height"), 0.065, "[[objects]] 'cuboid' is too tall for [actions.push_palm]: its push height (0.065)"),
    ("roll", ("motion", "clearance"), -0.01, "[motion] clearance must be >= 0"),
    ("roll", ("motion", "clearance"), DELETE, "lacks [motion] clearance"),
    ("roll", ("actions", "push", "height"), 0.045, "unknown key 'height' in [actions.push]"),  # the old fixed push height
    ("roll", ("actions", "push", "contact"), DELETE, "lacks [actions.push] contact"),
    ("roll", ("actions", "push", "contact"), "0", "[actions.push] contact must be a number"),
    ("roll", ("actions", "push", "tilt_deg"), 60.0, "[actions.push] tilt_deg must be <= 45"),
    ("roll", ("actions", "push_palm", "max_right"), -0.01, "[actions.push_palm] max_right must be >= 0"),
    ("roll", ("actions", "kick"), {"agent": "kuka"}, "unknown table [actions.kick]"),
    ("roll", ("actions", "push", "pose"), "side", "[actions.push] pose is an unknown hand pose 'side'"),
    ("roll", ("actions", "push", "closure"), 1.5, "[actions.push] closure must be <= 1"),
    ("roll", ("actions", "push", "agnt"), "kuka", "unknown key 'agnt' in [actions.push]"),
    ("roll", ("actions", "push_palm", "ready"), [0.0, 0.0], "ready must have one angle per arm joint of ur10"),
    ("roll", ("actions", "push_palm", "ready", 0), "x", "[actions.push_palm] ready[0] must be a number"),
    ("roll", ("actions",), {}, "[actions] must have at least 1"),
    ("roll", ("objects", 0, "lying"), True, "lying = true applies to cylinders only"),
    ("roll", ("objects", 2, "lying"), "yes", "[[objects]] 'cylinder_lying_along' lying must be true or false"),
    ("roll", ("objects", 2, "yaw_deg"), "0", "yaw_deg must be a number"),
    ("roll", ("objects", 0, "density"), 0.0, "[[objects]] 'cuboid' density must be > 0"),
    ("roll", ("objects", 0, "friction"), -0.1, "[[objects]] 'cuboid' friction must be >= 0"),
    ("roll", ("objects", 0, "rolling"), ["up"], "rolling[0] is an unknown push direction 'up'"),
    ("roll", ("objects", 0, "shape"), "plate", "shape must be one of box, cylinder, sphere, cone, got 'plate'"),
    ("roll", ("objects", 6, "height"), DELETE, "'cone' lacks 'height'"),
    ("roll", ("place", "xy"), [0.9, 0.0], "off the table"),
    ("roll", ("place", "xy"), [0.0, 0.0, 0.0], "[place] xy must have exactly 2 entries"),
    # -- move --------------------------------------------------------------------------------------
    ("move", ("demos",), "yes", "demos must be true or false, got 'yes'"),
    ("move", ("demos",), 1, "demos must be true or false, got 1"),
    ("move", ("targets", "distance"), [0.25, 0.10], "[targets] distance must be in increasing order"),
    ("move", ("targets", "distance"), [0.0, 0.1], "[targets] distance[0] must be > 0"),
    ("move", ("targets", "distance"), [0.1, 0.5], "at its farthest target ([targets] distance) would reach x"),
    ("move", ("targets", "holdout_every"), -1, "[targets] holdout_every must be >= 0"),
    ("move", ("targets", "heading_deg"), [-30.0, 200.0], "[targets] heading_deg[1] must be <= 180"),
    ("move", ("motion", "calibration_headings"), DELETE, "lacks [motion] calibration_headings"),
    ("move", ("motion", "calibration_headings"), 0, "calibration_headings must be >= 1"),
    ("move", ("motion", "calibration_headings"), 2.0, "calibration_headings must be an integer"),
    ("move", ("motion", "calibration_strokes"), [0.19], "calibration_strokes must have at least 2 entries"),
    ("move", ("motion", "calibration_strokes"), [0.3, 0.2], "calibration_strokes must be strictly increasing"),
    ("move", ("motion", "push_speed"), -0.12, "[motion] push_speed must be > 0"),
    ("move", ("motion", "strike_gap"), 0.1, "strike_gap (0.1) must be shorter than the shortest stroke (0.0205 m"),
    ("move", ("motion", "strike_accel"), 0.0, "[motion] strike_accel must be > 0"),
    ("move", ("motion", "stroke"), 0.08, "unknown key 'stroke' in [motion]"),
    ("move", ("targets", "distance"), [0.1, 0.31], "[targets] distance [0.1, 0.31] reaches beyond the documented reach of a push"),
    ("move", ("targets", "heading_deg"), [-45.0, 45.0], "[targets] heading_deg [-45.0, 45.0] reaches beyond the documented sector"),
    ("move", ("objects", 0, "friction"), 0.6, "[[objects]] 'cube' friction (0.6) is too low for the [targets] heading_deg"),
    ("move", ("hand", "height"), 0.2, "[hand] height (0.2) must be below [motion] approach_height"),  # descends upwards
    ("move", ("hand", "heigth"), 0.03, "unknown key 'heigth' in [hand]"),
    ("move", ("experimenter", "kp"), -400.0, "[experimenter] kp must be > 0"),
    ("move", ("experimenter", "kd"), True, "[experimenter] kd must be a number, got true"),
    ("move", ("experimenter", "calibration_speeds"), [0.1, "0.2"], "calibration_speeds[1] must be a number"),
    ("move", ("objects", 0, "action"), "throw", "is an unknown object action 'throw'"),
    ("move", ("objects", 0, "action"), DELETE, "[[objects]] 'cube' action"),
    ("move", ("objects", 3, "face_target"), "yes", "face_target must be true or false"),
    ("move", ("objects", 3, "yaw_noise"), -0.02, "yaw_noise must be >= 0"),
    ("move", ("agents",), ["xarm7", "ur10"], "agents must have exactly 1 entry"),
    ("move", ("camera", "near"), 0.0, "[camera] near must be > 0"),
]


@pytest.mark.parametrize("name, path, value, message", BAD, ids=[f"{b[0]}-{'.'.join(map(str, b[1]))}-{b[2]!r}"[:60] for b in BAD])
def test_bad_config_refused(name, path, value, message):
    cfg = edited(name, path, value)
    with pytest.raises(ConfigError) as err:
        check_config(name, cfg)
    text = str(err.value)
    assert message in text
    assert text.startswith(f"{name} config: ") and "\n" not in text


def test_user_file_checked_at_load(tmp_path):
    text = (_DIR / "insert.toml").read_text()
    assert "side = 0.030 " in text
    user = tmp_path / "mine.toml"
    user.write_text(text.replace("side = 0.030 ", "side = -0.02 "))
    with pytest.raises(ConfigError, match=r"^insert config: \[rod\] side must be > 0, got -0.02 \(in .*mine.toml\)$"):
        load_config("insert", user)
    user.write_text(text.replace("[motion]\n", "[motion]\nforce_limt = 3.0\n"))
    with pytest.raises(ConfigError, match="unknown key 'force_limt' in \\[motion\\]"):
        load_config("insert", user)


def test_cli_refuses_bad_config(tmp_path):
    from conftest import run_cli

    text = (_DIR / "insert.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("far = 1.0", "far = 0.01"))
    out = tmp_path / "x.zarr"
    proc = run_cli("collect", "insert", "--config", str(bad), "--out", str(out), "-q")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("affcli: error: insert config: [camera]"), proc.stderr
    assert "near (0.05) and far (0.01)" in lines[0]
    assert proc.stdout == "" and not out.exists()
