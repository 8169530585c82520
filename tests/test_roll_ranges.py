"""Scenario `roll` beyond its default objects: sizes drawn at random (fixed seed) over the ranges that
docs/scenarios.md documents, so that the push heights and hand poses are tested where they have to
follow the object's geometry. The physical rule must hold for every object: the three pushes (kuka
push, ur10 push_fingers, ur10 push_palm) agree on whether it rolls, and that is what its shape says
(a sphere rolls in every direction, a lying cylinder only when pushed across its axis, a cuboid,
upright cylinder or cone never), with bounded contact forces and no object pressed into the table."""

import numpy as np
import pytest

from affcli.data.store import DatasetStore
from conftest import run_cli

pytestmark = pytest.mark.heavy  # a real collection: not in the fast tier

SEED = 20261213
K = 1  # rollouts per (action, direction, object): 81 rollouts, each with its own pose noise (K = 2 took
# the suite 50 s and tested no further rule)
# bounds documented in docs/scenarios.md (roll): the largest tick-averaged hand-object normal force
# and the deepest overlap of the object with the table in any rollout
MAX_FORCE = 40.0  # N
MAX_PENETRATION = 0.003  # m
DIRECTIONS = ("left", "right", "straight")
MATERIAL = {"density": 500.0, "friction": 0.8, "rolling_friction": 0.0015, "split": "train"}


def _draw_objects(rng: np.random.Generator) -> list[dict]:
    """Objects over the documented ranges (m), each drawn within a stratum so that both ends of every
    range come up: spheres r 2.5-5 cm; lying cylinders r 2.5-4.5 cm, 6-14 cm long, axis along or across
    the straight push (the long ones overhang the UR10 palm's flat part); a cuboid of sides 4-8 cm;
    upright cylinders r 2.5-4.5 cm, 5-10 cm high (a tall thin one, which could tip, and a squat wide
    one); a cone r 3-5 cm, 6-10 cm high. Sizes are rounded to the millimetre (the names show them)."""
    mm = lambda lo, hi: round(float(rng.uniform(lo, hi)), 3)  # noqa: E731
    objs = []
    for lo, hi in ((0.025, 0.03), (0.045, 0.05)):
        r = mm(lo, hi)
        objs.append({"name": f"sphere_r{r * 1e3:.0f}", "family": "sphere", "shape": "sphere", "radius": r,
                     "rolling": list(DIRECTIONS)})
    for (rlo, rhi), (llo, lhi), yaw in (((0.025, 0.032), (0.11, 0.14), 0.0), ((0.038, 0.045), (0.11, 0.14), 90.0),
                                         ((0.025, 0.045), (0.06, 0.10), float(rng.choice([0.0, 90.0])))):
        r, length = mm(rlo, rhi), mm(llo, lhi)
        objs.append({"name": f"cylinder_lying_r{r * 1e3:.0f}_l{length * 1e3:.0f}_yaw{yaw:.0f}", "family": "cylinder",
                     "shape": "cylinder", "lying": True, "yaw_deg": yaw, "radius": r, "length": length,
                     "rolling": ["left", "right"] if yaw == 0.0 else ["straight"]})
    size = [mm(0.04, 0.08) for _ in range(3)]
    objs.append({"name": "cuboid_" + "x".join(f"{v * 1e3:.0f}" for v in size), "family": "cuboid", "shape": "box",
                 "size": size, "rolling": []})
    for (rlo, rhi), (hlo, hhi) in (((0.025, 0.03), (0.085, 0.10)), ((0.04, 0.045), (0.05, 0.065))):
        r, h = mm(rlo, rhi), mm(hlo, hhi)
        objs.append({"name": f"cylinder_upright_r{r * 1e3:.0f}_h{h * 1e3:.0f}", "family": "cylinder", "shape": "cylinder",
                     "radius": r, "length": h, "rolling": []})
    r, h = mm(0.03, 0.05), mm(0.06, 0.10)
    objs.append({"name": f"cone_r{r * 1e3:.0f}_h{h * 1e3:.0f}", "family": "cone", "shape": "cone", "radius": r,
                 "height": h, "rolling": []})
    return [{**o, **MATERIAL} for o in objs]


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(float(v))


def _config(objs: list[dict]) -> str:
    """The shipped roll.toml with its [[objects]] replaced: a full config, as `collect --config` takes."""
    from affcli.sim.scenarios import _DIR

    text = (_DIR / "roll.toml").read_text()
    head = text[: text.index("\n[[objects]]") + 1]
    return head + "".join("[[objects]]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in o.items()) for o in objs)


@pytest.fixture(scope="module")
def ranges_roll(tmp_path_factory):
    objs = _draw_objects(np.random.default_rng(SEED))
    tmp = tmp_path_factory.mktemp("roll_ranges")
    cfg = tmp / "roll_ranges.toml"
    cfg.write_text(_config(objs))
    out = tmp / "roll_ranges.zarr"
    run_cli("collect", "roll", "--config", str(cfg), "-k", str(K), "-j", "2", "--out", str(out), "-q",
            check_rc=0, timeout=600)
    return objs, out


def test_drawn_objects_cover_the_ranges_not_the_defaults():
    from affcli.sim.scenarios import load_config

    objs = _draw_objects(np.random.default_rng(SEED))
    defaults = {o["name"] for o in load_config("roll")["objects"]}
    assert len(objs) == 9 and not defaults & {o["name"] for o in objs}
    lying = [o for o in objs if o.get("lying")]
    assert {o["yaw_deg"] for o in lying} == {0.0, 90.0}
    assert max(o["length"] for o in lying) > 0.10  # longer than the palm's flat central part


def test_actions_agree_with_the_geometry(ranges_roll):
    objs, out = ranges_roll
    s = DatasetStore.open(out)
    s.validate()
    m = s.manifest
    assert s.committed == len(objs) * len(DIRECTIONS) * 3 * K  # kuka push + ur10 fingers + ur10 palm
    name = np.array([m["objects"][c]["name"] for c in s.read("object")])
    action = np.array([m["actions"][c] for c in s.read("action")])
    direction = np.array([m["directions"][int(c)] for c in s.read("direction")[:, 0]])
    rolled = np.array([m["outcomes"][c] == "rolled" for c in s.read("outcome")])
    after = s.read("roll_distance")[:, 0]
    wrong = []
    for o in objs:
        for d in DIRECTIONS:
            sel = (name == o["name"]) & (direction == d)
            assert sel.sum() == 3 * K
            expect = d in o["rolling"]
            if not np.all(rolled[sel] == expect):
                wrong.append(f"{o['name']} pushed {d}: expected {'rolled' if expect else 'not rolled'}, got "
                             + ", ".join(f"{a} {'rolled' if r else 'not'}" for a, r in zip(action[sel], rolled[sel])))
    assert not wrong, "\n".join(wrong)
    # clear margins around the 3 cm threshold: a rolling object runs on, the others stop with the hand
    assert after[rolled].min() > 0.05 and after[~rolled].max() < 0.01
    final = s.read("effect")[:, -1, :]
    assert np.abs(final[:, 2]).max() < 0.01 and np.linalg.norm(final[:, :2], axis=1).max() < 0.45  # on the table


def test_forces_bounded_and_nothing_pressed_into_the_table(ranges_roll):
    _, out = ranges_roll
    s = DatasetStore.open(out)
    force = s.read("max_contact_force")[:, 0]
    penetration = s.read("table_penetration")[:, 0]
    assert force.max() < MAX_FORCE, f"largest hand-object force {force.max():.1f} N"
    assert penetration.max() < MAX_PENETRATION, f"deepest table penetration {penetration.max() * 1e3:.2f} mm"
