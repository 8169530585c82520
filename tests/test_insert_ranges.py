"""insert away from the default plates: random openings, plate widths and depths across the
documented ranges (docs/scenarios.md), checked against the physical rule and the force bound.

The rule: the rod goes in iff the opening clears the rod's side (3.0 cm) with margin for the aim
and yaw noise; openings within the margin band are not asserted. The held force after the guard
stops the rod on a plate stays below the guard's limit; the one control tick of the impact is
bounded separately (docs/scenarios.md reports it)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO, run_cli

pytestmark = pytest.mark.heavy  # a real collection: not in the fast tier

OPENINGS = (0.012, 0.06)  # m, the documented range of the opening
BAND = (0.029, 0.0325)  # m: within it the rule is not asserted (rod 3.0 cm, aim ±1 mm, yaw ±0.02 rad)
WIDTHS = (0.12, 0.2)  # m, plate side
DEPTHS = (0.025, 0.06)  # m, plate height (the rod's descent starts at 8 cm)
IMPACT_BOUND = 200.0  # N, the one control tick of the rod meeting a plate


def test_rod_goes_in_iff_the_opening_clears_it(tmp_path):
    from affcli.data.store import DatasetStore

    rng = np.random.default_rng(7)
    plates = []
    while len(plates) < 10:
        opening = float(rng.uniform(*OPENINGS))
        if BAND[0] <= opening <= BAND[1]:
            continue
        plates.append({"name": f"plate_{len(plates)}", "shape": "plate", "opening": round(opening, 4),
                       "width": round(float(rng.uniform(*WIDTHS)), 4), "depth": round(float(rng.uniform(*DEPTHS)), 4),
                       "split": "train", "insertable": opening > BAND[1]})
    base = (REPO / "affcli/sim/scenarios/insert.toml").read_text()
    cfg = tmp_path / "insert-random.toml"
    cfg.write_text(base[: base.index("[[objects]]")]
                   + "".join("\n[[objects]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in o.items()) for o in plates))
    out = tmp_path / "insert.zarr"
    run_cli("collect", "insert", "--config", str(cfg), "-k", "2", "--out", str(out), "-q", "--seed", "3", check_rc=0)
    store = DatasetStore.open(out)
    inserted = store.manifest["outcomes"].index("inserted")
    obj, outcome = store.read("object"), store.read("outcome")
    for row in range(store.n_rows):
        plate = plates[int(obj[row])]
        assert (int(outcome[row]) == inserted) == plate["insertable"], plate
    assert store.read("max_contact_force")[:, 0].max() < IMPACT_BOUND
    # the force the rod is held with after the guarded stop (the end of the effect) stays below the limit
    limit = store.manifest["config"]["motion"]["force_limit"]
    held = np.linalg.norm(store.read("effect")[:, -1], axis=1)
    assert held.max() < limit, held.max()
