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
steps = 800
batch_size = 32
lr = 0.002
eval_every = 400
checkpoint_every = 800
latents_every = 0
"""


def test_ur10_without_its_input_is_ambiguous(tmp_path):
    from affcli import query
    from affcli.data.tuples import load_rollouts

    data = tmp_path / "roll.zarr"
    run_cli("collect", "roll", "-k", "2", "--objects", "sphere", "--objects", "cuboid", "--out", str(data), "-q", check_rc=0)
    (tmp_path / "cfg.toml").write_text(CONFIG)
    run_cli("train", str(data), "--out", str(tmp_path / "run"), "--config", str(tmp_path / "cfg.toml"), "-q", check_rc=0)
    ro = load_rollouts(data)
    p = query.load(tmp_path / "run")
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
