"""move away from the defaults: objects of random sizes across the documented ranges (docs/scenarios.md,
move) and targets across the documented sector, its edges included, each collected with a full
scenario TOML through the CLI. Every target inside the documented reach is reached within 3 cm; every
[targets] range beyond it is refused (exit 2, one `affcli: error:` line, nothing written), at config
check time for the documented limits and before the first rollout where only the calibration knows
(an object that rolls too little). No rollout touches an object harder than FORCE_BOUND or presses it
into the table deeper than PENETRATION_BOUND (LYING_PENETRATION_BOUND for a struck lying cylinder)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from conftest import REPO, run_cli

pytestmark = pytest.mark.heavy  # real collections: not in the fast tier

# the documented reach (affcli/sim/scenarios/move.py REACH, HEADING_LIMIT_DEG)
REACH = {"push": (0.05, 0.30), "strike": (0.10, 0.30)}
HEADING = (-30.0, 30.0)
# the documented object ranges (m) and densities (kg/m^3)
CUBE_SIDE = (0.04, 0.06)
UPRIGHT = {"radius": (0.025, 0.035), "length": (0.05, 0.09)}
SPHERE_RADIUS = (0.025, 0.04)
LYING = {"radius": (0.025, 0.035), "length": (0.07, 0.11)}
DENSITY = (300.0, 1000.0)
TOLERANCE = 0.03  # m: `reached`, the scenario's reach_tolerance
# N, tick-averaged: the largest measured is ~6 N (a dense lying cylinder carried by a strike, and the
# moment the fingers meet an object); a hand that jammed an object into the table or shoved a box
# sideways would show tens of N
FORCE_BOUND = 15.0
# m, the deepest an object is pressed into the table: 3 mm, except for a struck lying cylinder. That
# one is carried sliding (the fingers' friction, 1.2 x 0.8, holds its back, so it cannot roll while
# carried), and PyBullet resolves the fingers' static friction against the table's by sinking it:
# up to 3.9 mm measured, the same for 300 and 1000 kg/m^3 (so a solver artefact, not a load), gone
# again 20 steps after release. Pushed objects sink < 1.3 mm, a sphere 0.01 mm.
PENETRATION_BOUND = 0.003
LYING_PENETRATION_BOUND = 0.005


def base_text(distance, heading, headings: int = 5) -> str:
    """The shipped move.toml up to its objects, with the [targets] sector replaced (and, to save time,
    fewer calibration headings where the sector is wide: coarser than shipped, so a harder test of
    the calibration's interpolation)."""
    text = (REPO / "affcli/sim/scenarios/move.toml").read_text()
    text = text[: text.index("[[objects]]")]
    for key, value in (("distance", distance), ("heading_deg", heading), ("calibration_headings", headings)):
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {json.dumps(value)}  ", text)
        assert n == 1, key
    return text


def toml_objects(objects: list[dict]) -> str:
    return "".join("\n[[objects]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in o.items()) for o in objects)


def _u(rng, lo_hi) -> float:
    return round(float(rng.uniform(*lo_hi)), 4)


def object_set(rng: np.random.Generator | None, tag: str = "") -> list[dict]:
    """One object of each documented kind, named ..._TAG: of random size and density (rng), or, with
    rng None, the two extremes of every size range (..._min and ..._max, density 500)."""
    out = []
    for pick in [None] if rng is not None else [0, 1]:
        def size(lo_hi):
            return _u(rng, lo_hi) if pick is None else lo_hi[pick]

        def material(rolling_friction: float) -> dict:
            density = _u(rng, DENSITY) if pick is None else 500.0
            return {"density": density, "friction": 0.8, "rolling_friction": rolling_friction, "split": "train"}

        side = size(CUBE_SIDE)
        suffix = tag if pick is None else ("min", "max")[pick]
        out += [
            {"name": f"cube_{suffix}", "shape": "box", "size": [side] * 3, "action": "push", **material(0.0015)},
            {"name": f"cylinder_upright_{suffix}", "shape": "cylinder", "radius": size(UPRIGHT["radius"]),
             "length": size(UPRIGHT["length"]), "action": "push", **material(0.0015)},
            {"name": f"sphere_{suffix}", "shape": "sphere", "radius": size(SPHERE_RADIUS), "action": "strike",
             **material(0.0015)},
            {"name": f"cylinder_lying_{suffix}", "shape": "cylinder", "lying": True, "face_target": True, "yaw_deg": 90.0,
             "yaw_noise": 0.02, "radius": size(LYING["radius"]), "length": size(LYING["length"]), "action": "strike",
             **material(0.003)},
        ]
    return out


def collect(tmp_path, name: str, text: str, k: int, seed: int = 0, workers: int = 2):
    """Collect through the CLI. One worker where the calibration dominates: every worker calibrates
    every rollable object before its first rollout, so a second one only doubles that work."""
    from affcli.data.store import DatasetStore

    cfg, out = tmp_path / f"{name}.toml", tmp_path / f"{name}.zarr"
    cfg.write_text(text)
    run_cli("collect", "move", "--config", str(cfg), "-k", str(k), "--out", str(out), "-q", "-j", str(workers),
            "--seed", str(seed), check_rc=0, timeout=600)
    return DatasetStore.open(out)


def check_store(store, distance, heading) -> list[str]:
    """Assert every rollout's target lies in the sector and is reached, and the contact bounds; returns
    one line per rollout for a failure message."""
    m = store.manifest
    names = [o["name"] for o in m["objects"]]
    lying = [bool(o["params"].get("lying", False)) for o in m["objects"]]
    obj = store.read("object")
    err = store.read("final_error")[:, 0]
    force = store.read("max_contact_force")[:, 0]
    pen = store.read("table_penetration")[:, 0]
    offset = store.read("target")[:, :2] - store.read("object_pose")[:, :2]
    dist, head = np.linalg.norm(offset, axis=1), np.degrees(np.arctan2(offset[:, 1], offset[:, 0]))
    lines = [f"{names[o]:>22} d={d:.3f} h={h:+6.1f} err={e * 100:.2f}cm F={f:.1f}N pen={p * 1000:.2f}mm"
             for o, d, h, e, f, p in zip(obj, dist, head, err, force, pen)]
    report = "\n".join(lines)
    # the target is where the sector says (object_pose is the placed, the target the settled position:
    # they differ by the settling, < 1 mm)
    assert np.all(dist > distance[0] - 2e-3) and np.all(dist < distance[1] + 2e-3), report
    assert np.all(head > heading[0] - 1.0) and np.all(head < heading[1] + 1.0), report
    print(report)  # with -s: the per-rollout numbers docs/scenarios.md quotes
    assert err.max() < TOLERANCE, report
    assert np.all(store.read("outcome") == m["outcomes"].index("reached")), report
    assert force.max() < FORCE_BOUND, report
    bound = np.where([lying[o] for o in obj], LYING_PENETRATION_BOUND, PENETRATION_BOUND)
    assert np.all(pen < bound), report
    return lines


def test_random_targets_and_objects_are_reached(tmp_path):
    """Two random objects of every kind (sizes and densities drawn across the documented ranges),
    three random targets each over the whole sector: pushes from 5 cm, strikes from 10 cm, to 30 cm."""
    rng = np.random.default_rng(20240611)
    objects = object_set(rng, "a") + object_set(rng, "b")
    pushes = [o for o in objects if o["action"] == "push"]
    strikes = [o for o in objects if o["action"] == "strike"]
    push = collect(tmp_path, "push", base_text(list(REACH["push"]), list(HEADING)) + toml_objects(pushes), 3, seed=1)
    check_store(push, REACH["push"], HEADING)
    strike = collect(tmp_path, "strike", base_text(list(REACH["strike"]), list(HEADING), headings=3) + toml_objects(strikes),
                     3, seed=2, workers=1)
    check_store(strike, REACH["strike"], HEADING)


@pytest.mark.parametrize("heading", [HEADING[0], HEADING[1]])
def test_the_sectors_corners_are_reached(tmp_path, heading):
    """The smallest and largest object of every kind at the sector's corners: the nearest target of
    its action and the farthest (30 cm for both), at the outermost heading (one target each, exactly
    there)."""
    extremes = object_set(None)
    corners = [(REACH["push"][0], ("push",)), (REACH["strike"][0], ("strike",)), (REACH["push"][1], ("push", "strike"))]
    assert REACH["push"][1] == REACH["strike"][1]
    for distance, actions in corners:
        objects = [o for o in extremes if o["action"] in actions]
        text = base_text([distance, distance], [heading, heading]) + toml_objects(objects)
        store = collect(tmp_path, f"{'_'.join(actions)}_{distance}", text, 1, workers=1 if "strike" in actions else 2)
        check_store(store, (distance, distance), (heading, heading))


def _refused(tmp_path, text: str, needle: str) -> str:
    cfg, out = tmp_path / "bad.toml", tmp_path / "bad.zarr"
    cfg.write_text(text)
    proc = run_cli("collect", "move", "--config", str(cfg), "-k", "1", "--out", str(out), "-q", "-j", "2", timeout=600)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("affcli: error: "), proc.stderr
    assert needle in lines[0], lines[0]
    assert proc.stdout == ""
    return lines[0]


@pytest.mark.parametrize("distance, heading, kinds, needle", [
    ([0.10, 0.31], [-30.0, 30.0], ("push", "strike"), "reaches beyond the documented reach of a push ([0.05, 0.3] m"),
    ([0.10, 0.31], [-30.0, 30.0], ("strike",), "reaches beyond the documented reach of a strike ([0.1, 0.3] m"),
    ([0.04, 0.20], [-30.0, 30.0], ("push",), "reaches beyond the documented reach of a push"),
    ([0.09, 0.20], [-30.0, 30.0], ("strike",), "reaches beyond the documented reach of a strike"),
    ([0.10, 0.30], [-31.0, 30.0], ("push", "strike"), "heading_deg [-31.0, 30.0] reaches beyond the documented sector"),
    ([0.10, 0.30], [0.0, 45.0], ("strike",), "heading_deg [0.0, 45.0] reaches beyond the documented sector"),
])
def test_targets_beyond_the_documented_reach_are_refused(tmp_path, distance, heading, kinds, needle):
    """Refused when the config is checked: no store, no simulation. (The smallest objects: the largest
    lying cylinder at 31 cm would also reach off the table, which is checked first.)"""
    objects = [o for o in object_set(None) if o["action"] in kinds and o["name"].endswith("_min")]
    line = _refused(tmp_path, base_text(distance, heading) + toml_objects(objects), needle)
    assert line.startswith("affcli: error: move config: [targets] ")
    assert not (tmp_path / "bad.zarr").exists()


def test_a_box_that_would_slip_on_the_fingers_is_refused(tmp_path):
    """At ±30° and 0.1 rad of yaw noise a box is pushed 35.7° off its face normal: it rides on the
    fingers only with friction tan(35.7°) / (0.9 x 1.2) >= 0.67."""
    cube = {**object_set(None)[0], "friction": 0.6}
    _refused(tmp_path, base_text([0.10, 0.30], list(HEADING)) + toml_objects([cube]), "is too low for the [targets] heading_deg")
    assert not (tmp_path / "bad.zarr").exists()


def test_an_object_its_strike_cannot_send_far_enough_is_refused_before_any_rollout(tmp_path):
    """A lying cylinder with ten times the rolling friction rolls only 21 cm from the hardest
    calibration stroke: refused after the calibration (only it knows), before the store is touched
    (collect runs the scenario's preflight first)."""
    lying = {**object_set(None)[3], "rolling_friction": 0.03}
    line = _refused(tmp_path, base_text([0.10, 0.30], [0.0, 0.0]) + toml_objects([lying]),
                    "is beyond what 'cylinder_lying_min' can be sent")
    assert "narrow [targets] distance or widen [motion] calibration_strokes" in line
    assert not (tmp_path / "bad.zarr").exists()
