"""The roll transfer experiment (the paper's Table III): train on some objects, continue training
(`affcli transfer`) with a new object pushed by one robot in one direction, then ask

(a) robot-to-robot transfer: given the *other* robot's push of the new object in the demonstrated
    direction and the object's image, is the generated effect right (rolled or not)?
(b) action-direction generalisation: given the pushes of the new object in the directions the
    demonstration did not show (either robot), is the generated effect right?

The query rollouts are the simulator's real rollouts of the new object (roll.zarr holds every object
with every robot and direction). A generated effect is "rolled" when its final displacement exceeds
the midpoint between the median final displacements of rolled and not-rolled rollouts; a cell is ✓
when at least ACCURACY of its queries get the class right.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affcli.data.tuples import Rollouts, load_rollouts
from affcli.data.tuples import select_objects

ACCURACY = 0.9  # share of queries whose generated effect has the right class for a ✓
DEMO_AGENT, DEMO_DIRECTION = "kuka", "left"  # the new single-robot demonstration
QUERY_OBS = 10  # observation points of the given action (the training maximum)


@dataclass(frozen=True)
class Setting:
    initial: tuple[str, ...]  # objects (names or families) of the initial training
    demo: str  # the new object (name or family)
    label: str  # the paper's column header
    paper: tuple[bool, bool]  # the paper's (robot-to-robot, direction) result


def final_displacement_threshold(ro: Rollouts) -> float:
    """Midpoint between the median final displacement (m) of rolled and not-rolled rollouts."""
    final = np.linalg.norm(ro.effect[:, -1, :2], axis=-1)
    rolled = ro.outcome == ro.manifest["outcomes"].index("rolled")
    return float((np.median(final[rolled]) + np.median(final[~rolled])) / 2)


def query_rows(ro: Rollouts, demo: str) -> dict[str, np.ndarray]:
    """Rows of the new object for the two questions."""
    obj = np.isin(ro.object, select_objects(ro.manifest["objects"], [demo]))
    direction = np.asarray(ro.extras["direction"]).reshape(ro.n).round().astype(int)
    shown = direction == ro.manifest["directions"].index(DEMO_DIRECTION)
    agent = np.array(ro.agents)[ro.agent]
    return {"robot_to_robot": np.flatnonzero(obj & shown & (agent != DEMO_AGENT)),
            "direction": np.flatnonzero(obj & ~shown)}


def score(ckpt: Path, ro: Rollouts, rows: np.ndarray, threshold: float) -> dict:
    """Class accuracy and effect RMS (m) of effects generated from object image + the row's action."""
    from affcli.query import load

    p = load(ckpt)
    rolled = ro.manifest["outcomes"].index("rolled")
    T = ro.effect.shape[1]
    idx = np.linspace(0, T - 1, QUERY_OBS).round().astype(int)
    t = idx / (T - 1)
    givens = []
    for r in rows:
        agent = ro.agents[ro.agent[r]]
        givens.append({"object": ro.depth[r], agent: (t, ro.joints[agent][r][idx])})
    preds = p.predict_many(givens, want=["effect"], T=T)
    effect = np.stack([q["effect"].mean for q in preds])  # (n, T, d)
    predicted = np.linalg.norm(effect[:, -1, :2], axis=-1) > threshold
    truth = ro.outcome[rows] == rolled
    return {"n": int(len(rows)), "accuracy": float(np.mean(predicted == truth)),
            "effect_rms_m": float(np.sqrt(np.mean((effect - ro.effect[rows]) ** 2))),
            "rolled_share_true": float(truth.mean()), "rolled_share_predicted": float(predicted.mean())}


def evaluate_setting(before: Path, after: Path, dataset: Path, setting: Setting) -> dict:
    ro = load_rollouts(dataset)
    threshold = final_displacement_threshold(ro)
    out = {"setting": setting.label, "initial": list(setting.initial), "demo": setting.demo,
           "paper": list(setting.paper), "threshold_m": threshold, "before": before.as_posix(), "after": after.as_posix()}
    for question, rows in query_rows(ro, setting.demo).items():
        out[question] = {"before": score(before, ro, rows, threshold), "after": score(after, ro, rows, threshold)}
        out[question]["pass"] = bool(out[question]["after"]["accuracy"] >= ACCURACY)
    return out
