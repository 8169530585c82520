"""The training speed-ups are exact where they claim to be and unbiased where they sample: each
distinct image encoded once gives the latents of encoding every sample; shared images come from
the sample's own object; the image loss on a subset of the batch is the mean over that subset; and
the thread count is the one asked for, or one per free core."""

import numpy as np
import torch

from affcli import threads
from affcli.model.cnmp import BlendedCNMP
from affcli.model.config import ModelConfig

from test_model_mechanisms import _image_rows, _rollouts, _sampler


def _model(s):
    torch.manual_seed(0)
    return BlendedCNMP(s.channels, ModelConfig(latent=16, hidden=16, conv_channels=(4, 4, 4)))


def test_encoding_each_distinct_image_once_gives_the_per_sample_latents():
    s = _sampler(_rollouts(["object", "outcome"]))
    b = s.draw(np.random.default_rng(0), 64, 5, 4, 1.0, image_of_object=True)
    assert len(b.unique_image) < 64 and torch.equal(b.unique_image[b.image_of], b.image)
    m = _model(s)
    once = m.encode(b.unique_image, b.obs_t, b.obs_y, b.obs_mask, b.weights, b.image_of)
    each = m.encode(b.image, b.obs_t, b.obs_y, b.obs_mask, b.weights)
    assert torch.allclose(once, each, atol=1e-6)


def test_shared_images_are_one_rollout_of_the_samples_own_object_per_batch():
    ro = _rollouts(["rollout"])
    s = _sampler(ro)
    own = s.draw(np.random.default_rng(3), 200, 5, 4, 1.0)
    shared = s.draw(np.random.default_rng(3), 200, 5, 4, 1.0, image_of_object=True, share_images=True)
    assert len(shared.unique_image) == 2  # two objects, one image each
    assert np.array_equal(ro.object[_image_rows(ro, own.image)], ro.object[_image_rows(ro, shared.image)])
    # from one batch to the next, the image of an object is another of its rollouts
    seen = {int(_image_rows(ro, s.draw(np.random.default_rng(k), 8, 5, 4, 1.0, image_of_object=True,
                               share_images=True).unique_image[:1])[0]) for k in range(30)}
    assert len(seen) > 5


def test_the_image_loss_on_a_subset_is_the_mean_over_that_subset():
    s = _sampler(_rollouts(["object", "outcome"]))
    m = _model(s)
    full = s.draw(np.random.default_rng(1), 32, 5, 4, 1.0)
    sub = s.draw(np.random.default_rng(1), 32, 5, 4, 1.0, image_targets=8)
    assert sub.image_targets.tolist() == list(range(0, 32, 4))
    _, per_full = m.loss(full)
    _, per_sub = m.loss(sub)
    for name in ("effect", "ur10"):  # the trajectory terms do not change
        assert torch.allclose(per_full[name], per_sub[name])
    # the image term: the mean NLL over the 8 decoded samples, as decoding all and keeping those
    from affcli.model.cnmp import mixture_nll

    latent = m.encode(full.image, full.obs_t, full.obs_y, full.obs_mask, full.weights)
    nll = mixture_nll(full.image, m.object_decoder.modes(latent), m.cfg.beta_nll)  # (32,)
    assert torch.allclose(per_sub["object"], nll[sub.image_targets].mean(), atol=1e-5)


def test_the_thread_count_is_the_one_asked_for_or_one_per_free_core(monkeypatch):
    assert threads.choose(3) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert threads.choose(0) == 2  # a pinned variable is kept
    monkeypatch.delenv("OMP_NUM_THREADS")
    n = threads.choose(0)
    assert 1 <= n <= threads.usable_cores()
    busy = threads.busy_elsewhere(0.05)
    assert busy is None or busy >= 0.0
    before = torch.get_num_threads()
    try:
        assert threads.apply(1) == 1 and torch.get_num_threads() == 1
        # a pinned count is never changed while a run goes on; an automatic one follows the load
        assert threads.Governor(1, 1, every_s=0.0).update() == 1
        gov = threads.Governor(0, 1, every_s=0.0)
        assert 1 <= gov.update() <= threads.usable_cores() and torch.get_num_threads() == gov.current
    finally:
        torch.set_num_threads(before)
