"""In `roll` the UR10 has two equivalent pushes (closed fingers, palm): without UR10 input its
action is ambiguous, and the model must say so with a high predicted std and the ambiguous flag."""

import numpy as np

from conftest import run_cli
import pytest

pytestmark = pytest.mark.heavy  # real collections / training runs: not in the fast tier

CONFIG = """
[model]
latent = 64
hidden = 128
conv_channels = [8, 16, 16]
[train]
steps = 500
batch_size = 32
lr = 0.002
eval_every = 250
checkpoint_every = 500
latents_every = 0
"""


@pytest.fixture(scope="module")
def roll_small(tmp_path_factory):
    """A small roll collection (sphere and cuboid, 2 rollouts each) and a function that trains the
    small model on it with `modes` alternatives once, returning its run folder."""
    root = tmp_path_factory.mktemp("roll")
    data = root / "roll.zarr"
    run_cli("collect", "roll", "-k", "2", "--objects", "sphere", "--objects", "cuboid", "--out", str(data), "-q", check_rc=0)
    runs: dict = {}

    def run(modes: int):
        if modes not in runs:
            (root / f"cfg{modes}.toml").write_text(CONFIG.replace("[train]", f"modes = {modes}\n[train]"))
            run_cli("train", str(data), "--out", str(root / f"run{modes}"), "--config", str(root / f"cfg{modes}.toml"),
                    "-q", check_rc=0)
            runs[modes] = root / f"run{modes}"
        return runs[modes]

    return data, run


def test_ur10_without_its_input_is_ambiguous(roll_small):
    from affcli import query
    from affcli.data.tuples import load_rollouts

    data, run = roll_small
    ro = load_rollouts(data)
    p = query.load(run(1))
    kuka, ur10 = ro.agents.index("kuka"), ro.agents.index("ur10")
    direction = ro.extras["direction"][:, 0]
    without, given = [], []
    for i in np.flatnonzero(ro.agent == ur10):
        same = np.flatnonzero((ro.agent == kuka) & (ro.object == ro.object[i]) & (direction == direction[i]))
        base = {"object": ro.depth[i], "effect": ro.effect[i], "kuka": ro.joints["kuka"][same[0]]}
        without.append(p.predict(base, want=["ur10"])["ur10"])
        given.append(p.predict({**base, "ur10": ro.joints["ur10"][i]}, want=["ur10"])["ur10"])
    # std in normalised units (per joint, divided by its spread in the data): every joint counts alike
    std_without = np.mean([r.mean_std_norm for r in without])
    std_given = np.mean([r.mean_std_norm for r in given])
    assert std_without >= 3 * std_given, (std_without, std_given)
    assert np.mean([r.ambiguous for r in without]) >= 0.9
    assert np.mean([r.ambiguous for r in given]) <= 0.1


def test_two_modes_give_the_two_ur10_pushes_where_one_gaussian_blurs_them(roll_small):
    """modes = 2 (cnmp.Modes): without UR10 input its action has two answers (palm push, finger
    push). The mixture must give both as sharp alternatives, each near one of the recorded pushes,
    where the one-Gaussian model gives their blurred mean with a wide std; and the ambiguity flag
    must still fire (the point prediction's std counts the other alternative's distance)."""
    from affcli import query
    from affcli.data.tuples import load_rollouts

    data, run = roll_small
    preds = {modes: query.load(run(modes)) for modes in (1, 2)}
    ro = load_rollouts(data)
    ur10 = ro.agents.index("ur10")
    action = ro.action  # which of the UR10's two pushes a rollout is
    rows = np.flatnonzero(ro.agent == ur10)
    near_one, near_mix, sep, w_min, flagged = [], [], [], [], []
    for i in rows:
        # the recorded UR10 pushes of this tuple (same object and direction), one per push kind
        same = rows[(ro.object[rows] == ro.object[i]) & (ro.extras["direction"][rows, 0] == ro.extras["direction"][i, 0])]
        kinds = [ro.joints["ur10"][same[action[same] == a]].mean(axis=0) for a in np.unique(action[same])]
        if len(kinds) < 2:
            continue
        given = {"object": ro.depth[i], "effect": ro.effect[i]}
        one = preds[1].predict(given, want=["ur10"])["ur10"]
        mix = preds[2].predict(given, want=["ur10"])["ur10"]
        rms = lambda a, b: float(np.sqrt(np.mean((a - b) ** 2)))  # noqa: E731
        near_one.append(min(rms(one.mean, k) for k in kinds))
        near_mix.append(np.mean([min(rms(m, k) for m in mix.mode_means) for k in kinds]))  # each push found
        sep.append(rms(*mix.mode_means))
        w_min.append(mix.mode_weights.min())
        flagged.append(mix.ambiguous)
    assert len(sep) >= 4
    # both pushes are found by one alternative each, much closer than the one Gaussian's mean gets to either
    assert np.mean(near_mix) < 0.5 * np.mean(near_one), (np.mean(near_mix), np.mean(near_one))
    assert np.mean(sep) > 3 * np.mean(near_mix), (np.mean(sep), np.mean(near_mix))
    assert np.mean(w_min) > 0.15, w_min  # neither alternative is starved: the gate keeps both open
    assert np.mean(flagged) >= 0.9
