"""The model-quality mechanisms in pieces, without a collection: the validation carve, final-point
observations, the object image drawn from another rollout of the object, and the mixture head
(its loss and its point prediction)."""

import numpy as np
import pytest
import torch

from affcli.data.normalize import Normalizer
from affcli.data.sampler import Sampler, speed_target_index
from affcli.data.tuples import Rollouts, build_tuples
from affcli.model.cnmp import Modes, gaussian_nll, mixture_nll
from affcli.model.config import Channels
from affcli.run_record import RunRecord
from conftest import tiny_record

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


def test_whole_validation_objects_are_every_training_row_of_them():
    ro = _rollouts(["object", "outcome"])
    assert np.array_equal(ro.val_mask(0, [1]), ro.train_mask() & (ro.object == 1))
    assert np.array_equal(ro.val_mask(4, [1]), ro.val_mask(0, [1]))  # the rollout carve is not applied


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


def test_query_share_gives_the_imitation_query_at_equal_weights_and_nothing_else_changes_without_it():
    s = _sampler(_rollouts(["object", "outcome"]))
    b = s.draw(np.random.default_rng(3), 4000, 10, 5, 0.5, query_share=0.3, query_given=("object", "effect"))
    w = b.weights.numpy()  # channels object, effect, ur10
    form = np.isclose(w[:, 0], 0.5) & np.isclose(w[:, 1], 0.5) & (w[:, 2] == 0)
    # the query form: about 0.3 of the samples, plus those random dropping gives it at equal weights
    assert 0.27 < form.mean() < 0.36
    n_eff, t_eff = b.obs_mask["effect"].sum(dim=1).numpy(), b.obs_t["effect"][:, 0, 0].numpy()
    assert ((n_eff[form] == 1) & (t_eff[form] == 1.0)).mean() > 0.95  # the effect given at t = 1 only
    assert float(b.present[form, 2].min()) == 1.0  # and the action still a target
    # off (0), the batch is the one the sampler always drew
    a0 = s.draw(np.random.default_rng(2), 64, 10, 5, 0.5)
    a1 = s.draw(np.random.default_rng(2), 64, 10, 5, 0.5, query_share=0.0, query_given=("object", "effect"))
    assert all(torch.equal(a0.obs_t[k], a1.obs_t[k]) for k in a0.obs_t) and torch.equal(a0.weights, a1.weights)


def test_speed_targets_land_on_the_fast_part_of_each_samples_own_trajectory_at_the_asked_share():
    T = 100
    y = np.zeros((3, T, 2), np.float32)
    y[0, 40:50, 0] = np.linspace(0.1, 1, 10)
    y[0, 50:, 0] = 1  # sample 0 moves only over 39..50 (12 grid points)
    y[1, :, 1] = np.linspace(0, 1, T)  # sample 1 moves at one speed: uniform either way
    rows = {"object": np.zeros((3, 1, 4, 4), np.float32), "effect": y}  # sample 2 never moves: uniform
    idx = speed_target_index(rows, ["object", "effect"], {"effect"}, T, 20000, 0.5, np.random.default_rng(0))
    fast = (idx[0, 1] >= 39) & (idx[0, 1] <= 50)
    assert abs(fast.mean() - (0.5 * 12 / T + 0.5)) < 0.02  # half uniform, half on the stroke
    for b in (1, 2):
        counts = np.bincount(idx[b, 1], minlength=T)
        assert counts.min() > 0.7 * 200 and counts.max() < 1.3 * 200  # 20000 / 100 per point
    assert idx.min() >= 0 and idx.max() < T
    plain = speed_target_index(rows, ["object", "effect"], set(), T, 20000, 0.5, np.random.default_rng(0))
    assert abs(((plain[0, 1] >= 39) & (plain[0, 1] <= 50)).mean() - 12 / T) < 0.01  # a channel left out: uniform
    # a batch with it still has every target's value at its own time
    s = _sampler(_rollouts(["object", "outcome"]))
    b = s.draw(np.random.default_rng(4), 64, 10, 5, 1.0, speed_targets=0.5)
    assert b.tgt_t["effect"].shape == (64, 5, 1) and float(b.tgt_t["effect"].max()) <= 1.0


def test_the_velocity_loss_pairs_neighbouring_targets_and_scores_the_predicted_change():
    from affcli.model.cnmp import BlendedCNMP, velocity_loss
    from affcli.model.config import ModelConfig

    ro = _rollouts(["object", "outcome"])
    ro.joints["ur10"] = np.cumsum(np.random.default_rng(6).normal(size=(ro.n, T, 2)), axis=1).astype(np.float32)
    s = _sampler(ro)
    plain = s.draw(np.random.default_rng(5), 64, 10, 5, 0.5)
    paired = s.draw(np.random.default_rng(5), 64, 10, 5, 0.5, target_pairs=True)
    assert paired.target_pairs and not plain.target_pairs
    t0, t1, tp = paired.tgt_t["effect"][:, 0::2], paired.tgt_t["effect"][:, 1::2], plain.tgt_t["effect"]
    assert paired.tgt_t["effect"].shape == (64, 6, 1)  # ceil(5 / 2) pairs
    assert torch.allclose(t1 - t0, torch.full_like(t0, 1 / (T - 1)))  # each pair: neighbouring grid points
    assert torch.equal(t0, torch.minimum(tp[:, :3], torch.tensor((T - 2) / (T - 1))))  # the draw's own first targets
    # the rest of the batch, and so the random stream, is the one drawn without pairs
    assert all(torch.equal(plain.obs_t[k], paired.obs_t[k]) for k in plain.obs_t) and torch.equal(plain.weights, paired.weights)
    # relative to the recorded changes: 0 for the truth, 1 for a mean that does not move, samples
    # without the channel left out
    y = torch.randn(4, 6, 2)
    present = torch.tensor([1.0, 1.0, 1.0, 0.0])
    assert float(velocity_loss(y, y, present)) == 0.0
    assert float(velocity_loss(torch.zeros_like(y), y, present)) == pytest.approx(1.0)
    wrong_absent = y.clone()
    wrong_absent[3] = 0
    assert float(velocity_loss(wrong_absent, y, present)) == 0.0
    assert float(velocity_loss(torch.randn(4, 6, 2), torch.zeros(4, 6, 2), present)) == 0.0  # nothing moves
    # in the model's loss: a term per agent, weighted, only with pairs and a weight
    torch.manual_seed(0)
    on = BlendedCNMP(s.channels, ModelConfig(latent=16, hidden=16, conv_channels=(4, 4, 4), velocity_loss=2.0))
    total, per = on.loss(paired)
    assert set(k for k in per if k.startswith("velocity/")) == {"velocity/ur10"} and float(per["velocity/ur10"]) > 0.1
    torch.manual_seed(0)
    off = BlendedCNMP(s.channels, ModelConfig(latent=16, hidden=16, conv_channels=(4, 4, 4)))
    total_off, per_off = off.loss(paired)
    assert not any(k.startswith("velocity/") for k in per_off)
    assert (total - total_off).item() == pytest.approx(2.0 * float(per["velocity/ur10"]), rel=1e-4)


def test_the_velocity_loss_and_width_defaults_are_the_scenarios_and_a_users_value_wins():
    from affcli.model.config import ConfigError, ModelConfig, from_dict

    # the MLPs' width: 256 on move (its strike strokes: docs/model.md), 128 elsewhere and for baselines
    assert ModelConfig().hidden is None
    assert ModelConfig().for_scenario("move").hidden == 256 and ModelConfig().for_scenario("grasp").hidden == 128
    assert ModelConfig().for_scenario("move", blended=False).hidden == 128
    assert ModelConfig(hidden=64).for_scenario("move").hidden == 64
    assert from_dict(ModelConfig, {"hidden": 96}, "cfg").hidden == 96
    with pytest.raises(ConfigError, match="hidden must be an integer"):  # its general default's type
        from_dict(ModelConfig, {"hidden": 96.5}, "cfg")

    assert ModelConfig().velocity_loss is None  # left to the scenario until a run starts
    assert ModelConfig().for_scenario("move").velocity_loss == 1.0  # strikes: the stroke's speed decides
    assert ModelConfig().for_scenario("roll").velocity_loss == 0.0
    assert ModelConfig().for_scenario("move", blended=False).velocity_loss == 0.0  # a baseline has no such loss
    assert ModelConfig(velocity_loss=0.0).for_scenario("move").velocity_loss == 0.0  # set: kept
    assert ModelConfig(velocity_loss=2.0).for_scenario("roll").velocity_loss == 2.0
    # a record from before the scenario defaults trained without the loss, and resumes so
    rec = tiny_record().to_json()
    del rec["model"]["velocity_loss"]
    assert RunRecord.from_json(rec, "old").model.velocity_loss == 0.0


def test_the_image_of_object_comes_from_the_same_object_but_not_the_anchor():
    ro = _rollouts(["rollout"])
    s = _sampler(ro)
    own = s.draw(np.random.default_rng(3), 500, 10, 5, 1.0)
    other = s.draw(np.random.default_rng(3), 500, 10, 5, 1.0, image_of_object=True)
    rows_own, rows_other = _image_rows(ro, own.image), _image_rows(ro, other.image)  # the effect row is the anchor's
    assert np.array_equal(ro.object[rows_own], ro.object[rows_other])  # the same object (same anchors)
    assert (rows_own != rows_other).mean() > 0.9  # but almost never the anchor's own image
    assert ro.train_mask()[rows_other].all()  # and only from the set's own rows
    # image_target = "anchor": the image loss's target is the anchor's own image, the shown image and
    # the random stream stay the same
    scored = s.draw(np.random.default_rng(3), 500, 10, 5, 1.0, image_of_object=True, image_target="anchor")
    assert torch.equal(scored.image, other.image) and torch.equal(scored.obs_y["effect"], other.obs_y["effect"])
    assert np.array_equal(_image_rows(ro, scored.target_image), rows_own) and other.image_target is None
    assert torch.equal(other.target_image, other.image)
    # image_target = "action": the image of a given action's rollout (here the anchor: a tuple is one
    # rollout), the shown image where no action is given
    shown, anchor, act = (s.draw(np.random.default_rng(3), 500, 10, 5, 0.5, image_of_object=True, image_target=m)
                          for m in ("shown", "anchor", "action"))
    given = (act.weights[:, s.names.index("ur10")] > 0).numpy()
    rows_target = _image_rows(ro, act.target_image)
    assert given.any() and (~given).any() and torch.equal(act.image, shown.image)
    assert np.array_equal(rows_target[given], _image_rows(ro, anchor.target_image)[given])
    assert np.array_equal(rows_target[~given], _image_rows(ro, shown.image)[~given])
    from affcli.model.cnmp import BlendedCNMP
    from affcli.model.config import ModelConfig

    torch.manual_seed(0)
    model = BlendedCNMP(s.channels, ModelConfig(latent=16, hidden=16, conv_channels=(4, 4, 4)))
    _, per_shown = model.loss(other)
    _, per_anchor = model.loss(scored)
    assert float(per_shown["object"]) != pytest.approx(float(per_anchor["object"]))  # the image term scores the target
    assert float(per_shown["effect"]) == pytest.approx(float(per_anchor["effect"]))  # and only it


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



def test_the_learning_rate_warms_up_then_decays_to_its_floor_and_constant_stays_put():
    from affcli.errors import ConfigError
    from affcli.model.config import TrainConfig, lr_at

    cos = TrainConfig(steps=1000, lr=3e-3, warmup_steps=100, lr_decay="cosine", lr_final=0.05).validate()
    lrs = np.array([lr_at(cos, k) for k in range(cos.steps)])
    assert lrs[0] == pytest.approx(3e-5) and lrs[99] == pytest.approx(3e-3)  # linear warm-up to lr
    assert np.all(np.diff(lrs[:100]) > 0) and np.all(np.diff(lrs[100:]) <= 0)
    assert lrs[-1] == pytest.approx(3e-3 * 0.05, rel=1e-3)  # the half cosine ends at lr * lr_final
    assert lr_at(cos, 5000) == pytest.approx(3e-3 * 0.05)  # past the end (a run extended by --steps)
    const = TrainConfig().for_scenario("grasp").validate()  # the other scenarios' default: constant
    assert {lr_at(const, k) for k in (0, 1, 3999)} == {1e-3}  # exactly the configured value: old runs unchanged
    # move's default: 2e-3 after 200 warm-up steps, down to 0.05x at its last step; a user's lr
    # keeps the schedule, the baselines keep their constant 1e-3
    move = TrainConfig().for_scenario("move").validate()
    assert (lr_at(move, 199), lr_at(move, move.steps - 1)) == (pytest.approx(2e-3), pytest.approx(1e-4, rel=1e-3))
    assert TrainConfig(lr=1e-3).for_scenario("move").lr_decay == "cosine"
    assert {lr_at(TrainConfig().for_scenario("move", blended=False), k) for k in (0, 3999)} == {1e-3}
    rec = tiny_record().to_json()  # a record from before these defaults trained at a constant rate
    for key in ("warmup_steps", "lr_decay", "lr_final"):
        del rec["train"][key]
    old = RunRecord.from_json(rec, "old").train
    assert (old.warmup_steps, old.lr_decay) == (0, "constant")
    for bad in ({"lr_decay": "step"}, {"warmup_steps": -1}, {"lr_final": 1.5}):
        with pytest.raises(ConfigError, match="lr_decay"):
            TrainConfig(**bad).validate()


# -- real durations (stores with a `duration` array: Channels.timed) --------------------------------
def _timed(ro: Rollouts) -> Rollouts:
    """ro with a real duration per rollout: 2 + row / 10 s (the effect is unrelated: only the rows matter)."""
    ro.extras["duration"] = (2.0 + np.arange(ro.n) / 10.0).astype(np.float32)
    return ro


def test_a_timed_batch_carries_each_channels_own_rollout_duration_and_nan_for_a_store_without():
    from affcli.data.normalize import duration_key

    ro = _timed(_rollouts(["object", "outcome"]))
    norm = _norm(ro)
    timed = Channels((H, H), 3, (("ur10", 2),), T, timed=True)
    rows = np.flatnonzero(ro.train_mask())
    s = Sampler([(build_tuples(ro, rows), 1.0)], timed, norm)
    b = s.fixed(0, ["object"], np.random.default_rng(0), 3)
    seconds = {c: norm.seconds(c, b.duration[c].numpy()) for c in ("effect", "ur10")}
    for c in seconds:  # every sample's duration is that of a training rollout of its tuple
        assert (np.abs(seconds[c][:, None] - ro.duration[rows][None]).min(axis=1) < 1e-4).all()
    # normalised log-seconds, fitted on the rows the normaliser is given (_norm: all of them)
    assert norm.mean[duration_key("effect")][0] == pytest.approx(np.log(ro.duration).mean(), rel=1e-5)
    # mixed in (a demo or replay store written before durations): NaN, so no loss on it
    old = _rollouts(["object", "outcome"])
    b = Sampler([(build_tuples(old, np.flatnonzero(old.train_mask())), 1.0)], timed, norm).fixed(0, ["object"], np.random.default_rng(0), 3)
    assert all(torch.isnan(v).all() for v in b.duration.values())
    # a fixed-length model reads no durations at all
    assert _sampler(ro).fixed(0, ["object"], np.random.default_rng(0), 3).duration is None


def test_duration_heads_exist_only_for_a_timed_store_and_their_loss_skips_unknown_durations():
    from affcli.model.cnmp import BlendedCNMP
    from affcli.model.config import ModelConfig

    cfg = ModelConfig(latent=16, hidden=16, conv_channels=(4, 4, 4))
    fixed = Channels((H, H), 3, (("ur10", 2),), T)
    torch.manual_seed(0)
    plain = BlendedCNMP(fixed, cfg)
    torch.manual_seed(0)
    timed = BlendedCNMP(Channels((H, H), 3, (("ur10", 2),), T, timed=True), cfg)
    extra = set(timed.state_dict()) - set(plain.state_dict())
    assert extra and all(k.startswith("durations.") for k in extra)
    # built last: every other parameter is initialised as in a fixed-length model
    assert all(torch.equal(v, timed.state_dict()[k]) for k, v in plain.state_dict().items())
    ro = _timed(_rollouts(["object", "outcome"]))
    rows = np.flatnonzero(ro.train_mask())
    s = Sampler([(build_tuples(ro, rows), 1.0)], timed.channels, _norm(ro))
    batch = s.draw(np.random.default_rng(0), 16, 3, 4, 1.0)
    _, per = timed.loss(batch)
    assert {"duration/effect", "duration/ur10"} <= set(per)
    batch.duration = {c: torch.full_like(v, float("nan")) for c, v in batch.duration.items()}
    loss, per = timed.loss(batch)
    assert torch.isfinite(loss) and float(per["duration/effect"]) == 0.0  # nothing to learn from


def test_a_duration_head_learns_a_duration_that_the_effect_tells():
    """Durations that follow the effect's amplitude: given the effect alone, the head's
    prediction has less than half the error of the mean duration (the mechanism, without a collection)."""
    from affcli.model.cnmp import BlendedCNMP
    from affcli.model.config import ModelConfig

    ro = _rollouts(["rollout"])
    # each rollout's effect is a ramp of its own amplitude a, and it lasts longer the larger a: the
    # latent must hold a to reconstruct the effect, and the head (a read-out) maps it to seconds
    a = np.random.default_rng(1).uniform(0.5, 2.0, ro.n)
    ro.effect[:] = (a[:, None, None] * np.linspace(0, 1, T)[None, :, None]).astype(np.float32)
    ro.extras["duration"] = np.exp(0.6 * a + 0.8).astype(np.float32)  # 3-7 s
    rows = np.flatnonzero(ro.train_mask())
    norm = _norm(ro)
    channels = Channels((H, H), 3, (("ur10", 2),), T, timed=True)
    torch.manual_seed(0)
    model = BlendedCNMP(channels, ModelConfig(latent=32, hidden=64, conv_channels=(4, 4, 4)))
    s = Sampler([(build_tuples(ro, rows), 1.0)], channels, norm)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        loss, _ = model.loss(s.draw(rng, 32, T, 5, 1.0))
        opt.zero_grad()
        loss.backward()
        opt.step()
    b = s.fixed(0, ["effect"], np.random.default_rng(1), T)
    with torch.no_grad():
        latent = model.encode(b.image, b.obs_t, b.obs_y, b.obs_mask, b.weights)
        mean, _ = model.decode_durations(latent, ["effect"])["effect"]
    pred, true = norm.seconds("effect", mean.numpy()), norm.seconds("effect", b.duration["effect"].numpy())
    err = np.sqrt(np.mean((pred - true) ** 2))
    assert err < 0.5 * true.std()  # the mean duration's error is true.std() (measured: 0.20 x)


def test_blend_weight_checks_blend_the_models_own_latents():
    """scripts/blend_weight_checks.py: a blend of the channels' own latents with the batch's weights
    is the model's encoding; confidence weights are convex over the given channels and favour the
    channel whose own prediction is surer; rms_errors scores only the channels predicted."""
    import sys

    from affcli.evaluation.evaluator import rms_errors
    from affcli.model.cnmp import BlendedCNMP
    from affcli.model.config import ModelConfig
    from conftest import REPO

    sys.path.insert(0, str(REPO / "scripts"))
    from blend_weight_checks import channel_latents, confidence_weights, own_sigmas

    ro = _rollouts(["object", "outcome"])
    s = _sampler(ro)
    torch.manual_seed(0)
    model = BlendedCNMP(s.channels, ModelConfig(latent=16, hidden=32, conv_channels=(4, 4, 4)))
    given = ["object", "ur10"]
    b = s.fixed(0, given, np.random.default_rng(0), 3)
    cols = [model.names.index(c) for c in given]
    with torch.no_grad():
        z = channel_latents(model, b, cols)
        blended = sum(b.weights[:, c:c + 1] * z[c] for c in cols)
        assert torch.allclose(blended, model.encode(b.image, b.obs_t, b.obs_y, b.obs_mask, b.weights), atol=1e-6)
        sigma = torch.stack([model.decode(z[c], b.tgt_t, ["effect"])["effect"][1].flatten(1).mean(1) for c in cols], 1)
        assert torch.equal(own_sigmas(model, b, z, "effect"), sigma)
        w = confidence_weights(sigma, cols, len(model.names), 2.0)
        pred = model.decode(blended, b.tgt_t, ["effect"])
    assert torch.allclose(w.sum(1), torch.ones(len(w))) and (w[:, model.names.index("effect")] == 0).all()
    surer = sigma.argmin(1)
    assert (w[:, cols].argmax(1) == surer).all()
    assert set(rms_errors(pred, b, s.channels, _norm(ro))) == {"effect"}


def test_the_checkpoint_selection_default_is_the_scenarios_and_a_users_value_wins():
    from affcli.errors import ConfigError
    from affcli.model.config import TrainConfig

    assert TrainConfig().for_scenario("move").select == "executed"  # move: by executing (affcli/selection.py)
    assert TrainConfig().for_scenario("insert").select == "error"
    # move's images once per object and 16 image targets per batch, and the weights' moving average
    move, grasp = TrainConfig().for_scenario("move"), TrainConfig().for_scenario("grasp")
    assert (move.ema, move.image_targets, move.share_images, move.query_share) == (0.995, 16, True, 0.5)
    assert (grasp.ema, grasp.image_targets, grasp.share_images, grasp.query_share) == (0.0, 0, False, 0.0)
    baseline = TrainConfig().for_scenario("move", blended=False)  # the baselines keep their recipe
    assert (baseline.ema, baseline.image_targets, baseline.share_images, baseline.query_share) == (0.0, 0, False, 0.0)
    assert TrainConfig(ema=0.0, image_targets=0).for_scenario("move").ema == 0.0  # set: kept
    assert TrainConfig().for_scenario("move", blended=False).select == "error"  # baselines: their recipe
    assert TrainConfig(select="error").for_scenario("move").select == "error"
    with pytest.raises(ConfigError, match="train.select"):
        TrainConfig(select="lowest").validate()
