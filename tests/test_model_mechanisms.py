"""The model-quality mechanisms in pieces, without a collection: the validation carve, final-point
observations, the object image drawn from another rollout of the object, and the mixture head
(its loss and its point prediction)."""

import numpy as np
import pytest
import torch

from affcli.data.normalize import Normalizer
from affcli.data.sampler import Sampler
from affcli.data.tuples import Rollouts, build_tuples
from affcli.model.cnmp import Modes, gaussian_nll, mixture_nll
from affcli.model.config import Channels

T, H = 10, 8


def _rollouts(tuple_by: list[str], n_per_object: int = 20, agents=("ur10",)) -> Rollouts:
    """Two objects, one agent, n rollouts each; rollout i of an object has outcome i % 2 and a
    per-row split that holds out every 5th rollout (like move's holdout_every)."""
    n = 2 * n_per_object
    obj = np.repeat([0, 1], n_per_object)
    manifest = {"objects": [{"name": "a"}, {"name": "b"}], "tuple_by": tuple_by, "outcomes": ["x", "y"]}
    idx = np.arange(n)
    depth = np.stack([np.full((H, H), 0.1 * i, np.float32) for i in idx])  # each row its own image
    return Rollouts("mem", manifest, list(agents), np.zeros(n, np.int64), np.zeros(n, np.int64), obj,
                    idx % 2, np.random.default_rng(0).normal(size=(n, T, 3)).astype(np.float32), depth,
                    {"ur10": np.zeros((n, T, 2), np.float32)},
                    {"split": ((idx % n_per_object) % 5 == 4).astype(np.float32)[:, None]})


def _norm(ro: Rollouts) -> Normalizer:
    return Normalizer.fit(ro, np.arange(ro.n))


def _image_rows(ro: Rollouts, images) -> np.ndarray:
    """The store row each batch image (B, 1, H, W) shows: rows are told apart by their value (0.1 x row)."""
    return np.rint(_norm(ro).denorm("object", images[:, 0, :1, :1].numpy().reshape(-1, 1)) / 0.1)[:, 0].astype(int)


def test_val_rows_come_from_training_rows_of_every_group():
    ro = _rollouts(["object", "outcome"])
    train = ro.train_mask()
    val = ro.val_mask(4)
    assert not (val & ~train).any()  # never a held-out row
    for o in (0, 1):
        for out in (0, 1):  # every (object, outcome) tuple gives some, and keeps most of its rows
            group = train & (ro.object == o) & (ro.outcome == out)
            assert 0 < (val & group).sum() < group.sum()
    assert not ro.val_mask(0).any()
    assert not ro.val_mask(100).any()  # groups smaller than `every` give none: no tuple loses an agent


def test_single_rollout_tuples_give_every_kth_rollout_of_each_object():
    ro = _rollouts(["rollout"])
    val = ro.val_mask(4)
    for o in (0, 1):
        rows = np.flatnonzero(ro.train_mask() & (ro.object == o))
        assert np.array_equal(np.flatnonzero(val & (ro.object == o)), rows[3::4])


def _sampler(ro: Rollouts) -> Sampler:
    channels = Channels((H, H), 3, (("ur10", 2),), T)
    return Sampler([(build_tuples(ro, np.flatnonzero(ro.train_mask())), 1.0)], channels, _norm(ro))


def test_final_point_observations_are_drawn_at_the_asked_share():
    s = _sampler(_rollouts(["object", "outcome"]))
    b = s.draw(np.random.default_rng(1), 4000, max_obs=10, n_targets=5, keep_prob=1.0, final_obs_prob=0.25)
    only_final = (b.obs_mask["effect"].sum(dim=1) == 1) & (b.obs_t["effect"][:, 0, 0] == 1.0)
    assert abs(float(only_final.float().mean()) - 0.25) < 0.03
    # without it, the batch is the one the sampler always drew (a resumed old run draws the same stream)
    a0 = s.draw(np.random.default_rng(2), 64, 10, 5, 0.5)
    a1 = s.draw(np.random.default_rng(2), 64, 10, 5, 0.5, final_obs_prob=0.0)
    assert all(torch.equal(a0.obs_t[k], a1.obs_t[k]) for k in a0.obs_t) and torch.equal(a0.weights, a1.weights)


def test_the_image_of_object_comes_from_the_same_object_but_not_the_anchor():
    ro = _rollouts(["rollout"])
    s = _sampler(ro)
    own = s.draw(np.random.default_rng(3), 500, 10, 5, 1.0)
    other = s.draw(np.random.default_rng(3), 500, 10, 5, 1.0, image_of_object=True)
    rows_own, rows_other = _image_rows(ro, own.image), _image_rows(ro, other.image)  # the effect row is the anchor's
    assert np.array_equal(ro.object[rows_own], ro.object[rows_other])  # the same object (same anchors)
    assert (rows_own != rows_other).mean() > 0.9  # but almost never the anchor's own image
    assert ro.train_mask()[rows_other].all()  # and only from the set's own rows


def test_one_mode_is_the_gaussian_and_two_modes_pick_the_explaining_one():
    torch.manual_seed(0)
    y = torch.randn(6, 5, 3)
    mean, std = torch.randn(6, 1, 5, 3), torch.rand(6, 1, 5, 3) + 0.1
    one = Modes(mean, std, torch.zeros(6, 1))
    assert torch.allclose(mixture_nll(y, one, 0.5), gaussian_nll(y, mean[:, 0], std[:, 0], 0.5))
    # two alternatives, the second one exact: it takes the whole responsibility, and the gate is
    # pulled towards it
    two = Modes(torch.stack([y + 3.0, y], dim=1), torch.full((6, 2, 5, 3), 0.2), torch.zeros(6, 2, requires_grad=True))
    mixture_nll(y, two).sum().backward()
    assert (two.logit.grad[:, 1] < 0).all() and (two.logit.grad[:, 0] > 0).all()


def test_the_point_prediction_is_the_top_mode_with_the_mixtures_spread_about_it():
    mean = torch.tensor([[[0.0], [2.0]]])  # (B=1, K=2, n=1)
    std = torch.tensor([[[0.1], [0.1]]])
    m, s = Modes(mean, std, torch.log(torch.tensor([[0.25, 0.75]]))).point()
    assert float(m) == 2.0
    assert float(s) == pytest.approx(np.sqrt(0.25 * (0.01 + 4.0) + 0.75 * 0.01), rel=1e-5)

