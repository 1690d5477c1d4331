"""numpy inference snapshots agree with the torch modules they were made from."""

from __future__ import annotations

from gaitnet_planner.networks import (
    CostMapInference,
    CostMapModel,
    GaitNetActorCritic,
    GaitNetActorInference,
    GaitNetConfig,
)
import numpy as np
import pytest
from test_planner_networks import make_obs
import torch


def spread(model: GaitNetActorCritic) -> GaitNetActorCritic:
    """Larger head weights so logits and durations differ visibly between candidates."""
    torch.manual_seed(1)
    with torch.no_grad():
        model.actor.logit_head.weight.normal_(std=1.0)
        model.actor.duration_head.weight.normal_(std=1.0)
        model.actor.noaction_embedding.normal_(std=1.0)
    model.set_normalization(torch.rand(25), torch.rand(25) + 0.5)
    return model


def test_costmap_inference_matches_torch() -> None:
    torch.manual_seed(0)
    model = CostMapModel()
    model.set_normalization(torch.rand(18), torch.rand(18) + 0.5)
    fast = CostMapInference(model)
    x = torch.randn(7, 18)
    with torch.no_grad():
        ref = model(x).numpy()
    np.testing.assert_allclose(fast(x.numpy()), ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(fast(x.numpy()[3]), ref[3], rtol=1e-5, atol=1e-5)
    assert fast(x.numpy()).shape == (7, 4, 5, 5)


@pytest.mark.parametrize('cfg', [GaitNetConfig(), GaitNetConfig(ablate_cost=True),
                                 GaitNetConfig(top_k=16, fixed_duration=0.247)])
def test_actor_inference_matches_torch(cfg: GaitNetConfig) -> None:
    model = spread(GaitNetActorCritic(cfg))
    fast = GaitNetActorInference(model)
    obs = make_obs(cfg, b=5)
    with torch.no_grad():
        logits, durations = model.actor_outputs(obs)
        mode = model.distribution(obs).mode()
    np_obs = [t.numpy() for t in obs]
    f_logits, f_durations = fast.outputs(*np_obs)
    np.testing.assert_allclose(f_logits, logits.numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(f_durations, durations.numpy(), rtol=1e-5, atol=1e-6)
    index, duration, _ = fast.choose(f_logits, f_durations, np_obs[2])
    np.testing.assert_array_equal(index, mode[:, 0].numpy().astype(int))
    np.testing.assert_allclose(duration, mode[:, 1].numpy(), rtol=1e-5)


def test_sampling_follows_the_masked_categorical() -> None:
    cfg = GaitNetConfig(top_k=2)
    model = spread(GaitNetActorCritic(cfg))
    fast = GaitNetActorInference(model)
    obs = make_obs(cfg, b=1)
    n = 8000
    np_obs = [t.numpy() for t in obs]
    logits, durations = fast.outputs(*np_obs)
    noaction = np.repeat(np_obs[2], n, axis=0)
    index, duration, prob = fast.choose(np.repeat(logits, n, axis=0),
                                        np.repeat(durations, n, axis=0), noaction,
                                        np.random.default_rng(0))
    with torch.no_grad():
        probs = model.distribution(obs).probs[0].numpy()
    freq = np.bincount(index, minlength=probs.size) / n
    np.testing.assert_allclose(freq, probs, atol=0.02)  # ~3.5 sigma at n = 8000
    assert np.all(freq[probs == 0] == 0)  # the extra no-action rows
    np.testing.assert_allclose(prob, probs[index], rtol=1e-4)
    step = ~noaction[0][index]
    err = duration[step] - durations[0][index[step]]
    assert err.std() == pytest.approx(0.01, rel=0.1)
    assert np.all(duration[~step] == durations[0][index[~step]])
