"""CostMapModel and GaitNetActorCritic: shapes, the action distribution, ablations."""

from __future__ import annotations

import math

from gaitnet_planner.networks import (
    CostMapModel,
    FootstepDistribution,
    GaitNetActorCritic,
    GaitNetConfig,
    GaitNetObs,
)
import pytest
import torch


def make_obs(cfg: GaitNetConfig, b: int = 4, seed: int = 0) -> GaitNetObs:
    """Random candidates in the planner's layout: per-leg slots, last row(s) no-action."""
    g = torch.Generator().manual_seed(seed)
    k = cfg.num_candidates
    legs = torch.arange(4).repeat_interleave(cfg.top_k)
    noaction = torch.zeros(b, k, dtype=torch.bool)
    noaction[:, 4 * cfg.top_k:] = True
    noaction[:, cfg.top_k - 2:cfg.top_k] = True  # leg 0 has only top_k - 2 valid cells
    cand = torch.zeros(b, k, 7)
    cand[:, :4 * cfg.top_k, :4] = torch.nn.functional.one_hot(legs, 4).float()
    cand[:, :, 4:6] = 0.15 * torch.rand(b, k, 2, generator=g) - 0.075
    cand[:, :, 6] = torch.rand(b, k, generator=g)
    cand[noaction] = 0.0
    return GaitNetObs(torch.randn(b, 25, generator=g), cand, noaction)


def test_costmap_shapes_and_unshared_legs() -> None:
    model = CostMapModel()
    assert model(torch.zeros(7, 18)).shape == (7, 4, 5, 5)
    params = [dict(net.named_parameters()) for net in model.legs]
    assert params[0]['fc1.weight'].shape == (64, 18)
    assert params[0]['conv.weight'].shape == (2, 1, 3, 3)
    assert params[0]['out.weight'].shape == (25, 128)
    x = torch.randn(3, 18)
    with torch.no_grad():
        before = model(x)
        model.legs[2].out.bias.add_(1.0)
        after = model(x)
    torch.testing.assert_close(after[:, 2], before[:, 2] + 1.0)
    torch.testing.assert_close(after[:, [0, 1, 3]], before[:, [0, 1, 3]])


def test_costmap_normalization_is_applied() -> None:
    model = CostMapModel()
    x = torch.randn(2, 18)
    mean, std = torch.full((18,), 0.5), torch.full((18,), 2.0)
    with torch.no_grad():
        expected = torch.stack([net((x - mean) / std) for net in model.legs], dim=1)
        model.set_normalization(mean, std)
        torch.testing.assert_close(model(x), expected)


def test_gaitnet_shapes_with_padded_noaction_rows() -> None:
    cfg = GaitNetConfig()
    assert cfg.num_candidates == 33
    model = GaitNetActorCritic(cfg)
    obs = make_obs(cfg)
    res = model.act(obs)
    assert res.action.shape == (4, 2)
    assert res.log_prob.shape == (4,)
    assert res.value is not None and res.value.shape == (4,)
    assert res.logits.shape == (4, 33) and res.duration_mean.shape == (4, 33)
    log_prob, entropy, value = model.evaluate(obs, res.action)
    assert log_prob.shape == entropy.shape == value.shape == (4,)
    torch.testing.assert_close(log_prob, res.log_prob)
    assert torch.all((res.duration_mean >= 0.1) & (res.duration_mean <= 0.3))
    # Untrained duration head starts near the thesis' mean swing time.
    assert torch.allclose(res.duration_mean, torch.tensor(0.24), atol=0.01)


def test_noaction_rows_ignore_their_features() -> None:
    cfg = GaitNetConfig()
    model = GaitNetActorCritic(cfg)
    obs = make_obs(cfg)
    cand = obs.candidates.clone()
    cand[obs.noaction] = 5.0
    other = GaitNetObs(obs.xg, cand, obs.noaction)
    with torch.no_grad():
        torch.testing.assert_close(model.actor_outputs(other), model.actor_outputs(obs))
        torch.testing.assert_close(model.value(other), model.value(obs))


def test_log_prob_hand_computed() -> None:
    # Rows: two footsteps, then three no-action rows (only the first of them survives).
    logits = torch.tensor([[1.0, 2.0, 0.5, 7.0, -3.0]])
    duration = torch.tensor([[0.20, 0.25, 0.15, 0.15, 0.15]])
    noaction = torch.tensor([[False, False, True, True, True]])
    dist = FootstepDistribution(logits, duration, noaction, 0.01, None)
    lse = math.log(math.exp(1.0) + math.exp(2.0) + math.exp(0.5))
    # Footstep 1 with duration 0.26: z = (0.26 - 0.25) / 0.01 = 1.
    normal = -0.5 - math.log(0.01) - 0.5 * math.log(2 * math.pi)
    lp = dist.log_prob(torch.tensor([[1.0, 0.26]]))
    assert lp.item() == pytest.approx(2.0 - lse + normal, abs=1e-4)
    # The no-action row has no duration term.
    lp_noop = dist.log_prob(torch.tensor([[2.0, 0.123]]))
    assert lp_noop.item() == pytest.approx(0.5 - lse, abs=1e-5)
    p = torch.tensor([math.exp(1.0 - lse), math.exp(2.0 - lse), math.exp(0.5 - lse)])
    assert dist.entropy().item() == pytest.approx(float(-(p * p.log()).sum()), abs=1e-5)
    assert torch.isneginf(dist.logits[0, 3:]).all()
    assert dist.probs[0, 3:].sum().item() == 0.0


def test_masked_rows_never_sampled() -> None:
    logits = torch.tensor([[0.0, 0.0, 0.0, 9.0, 9.0]]).repeat(2000, 1)
    duration = torch.full((2000, 5), 0.2)
    noaction = torch.tensor([[False, True, False, True, True]]).repeat(2000, 1)
    dist = FootstepDistribution(logits, duration, noaction, 0.01, None)
    action = dist.sample(torch.Generator().manual_seed(1))
    index = action[:, 0].long()
    counts = torch.bincount(index, minlength=5)
    assert counts[3] == 0 and counts[4] == 0
    assert counts[0] > 500 and counts[1] > 500 and counts[2] > 500
    step = index != 1
    assert action[step, 1].std().item() == pytest.approx(0.01, rel=0.15)
    assert torch.all(action[~step, 1] == 0.2)  # no-action: the mean, no noise


def test_sampling_is_seeded() -> None:
    cfg = GaitNetConfig()
    model = GaitNetActorCritic(cfg)
    obs = make_obs(cfg, b=16)
    a = model.act(obs, generator=torch.Generator().manual_seed(3)).action
    b = model.act(obs, generator=torch.Generator().manual_seed(3)).action
    torch.testing.assert_close(a, b)


def test_deterministic_act_is_argmax_with_mean_duration() -> None:
    cfg = GaitNetConfig()
    model = GaitNetActorCritic(cfg)
    with torch.no_grad():
        model.actor.logit_head.weight.normal_(std=1.0)  # spread the logits
    obs = make_obs(cfg, b=8)
    res = model.act(obs, deterministic=True)
    masked = res.logits.masked_fill(obs.noaction, float('-inf'))
    first_noop = obs.noaction.float().argmax(dim=1)
    masked[torch.arange(8), first_noop] = res.logits[torch.arange(8), first_noop]
    index = masked.argmax(dim=1)
    torch.testing.assert_close(res.action[:, 0], index.float())
    torch.testing.assert_close(res.action[:, 1], res.duration_mean[torch.arange(8), index])


def test_ablate_cost_zeroes_the_cost_input() -> None:
    torch.manual_seed(0)
    for ablate in (False, True):
        cfg = GaitNetConfig(ablate_cost=ablate)
        model = GaitNetActorCritic(cfg)
        with torch.no_grad():
            model.actor.logit_head.weight.normal_(std=1.0)
        obs = make_obs(cfg)
        cand = obs.candidates.clone().requires_grad_(True)
        logits, duration = model.actor_outputs(GaitNetObs(obs.xg, cand, obs.noaction))
        (logits.sum() + duration.sum() + model.value(
            GaitNetObs(obs.xg, cand, obs.noaction)).sum()).backward()
        changed = obs.candidates.clone()
        changed[..., 6] += 0.7
        with torch.no_grad():
            other = model.actor_outputs(GaitNetObs(obs.xg, changed, obs.noaction))[0]
        cost_grad = cand.grad[..., 6].abs().sum().item()
        if ablate:
            assert cost_grad == 0.0
            torch.testing.assert_close(other, logits.detach(), rtol=0, atol=0)
        else:
            assert cost_grad > 0.0
            assert not torch.allclose(other, logits.detach())


def test_fixed_duration() -> None:
    cfg = GaitNetConfig(fixed_duration=0.247)
    model = GaitNetActorCritic(cfg)
    obs = make_obs(cfg)
    res = model.act(obs, generator=torch.Generator().manual_seed(0))
    assert torch.all(res.duration_mean == 0.247)
    assert torch.all(res.action[:, 1] == 0.247)
    dist = model.distribution(obs)
    index = res.action[:, 0].long()
    torch.testing.assert_close(res.log_prob, dist.log_probs[torch.arange(4), index])
    with pytest.raises(ValueError, match='fixed_duration'):
        GaitNetActorCritic(GaitNetConfig(fixed_duration=0.5))


def test_actor_accepts_any_k_but_critic_needs_k_total() -> None:
    model = GaitNetActorCritic(GaitNetConfig(top_k=8))
    big = make_obs(GaitNetConfig(top_k=16))
    logits, _ = model.actor_outputs(big)
    assert logits.shape == (4, 65)
    with pytest.raises(ValueError, match='critic expects 33 candidates, got 65'):
        model.value(big)


def test_ppo_style_backward_reaches_both_heads() -> None:
    cfg = GaitNetConfig()
    model = GaitNetActorCritic(cfg)
    obs = make_obs(cfg)
    action = model.act(obs).action.detach()
    action[:, 0] = 0  # force a footstep row so the duration term counts
    log_prob, entropy, value = model.evaluate(obs, action)
    (-(log_prob.mean()) - 0.02 * entropy.mean() + 0.5 * value.pow(2).mean()).backward()
    assert model.actor.duration_head.weight.grad.abs().sum() > 0
    assert model.actor.logit_head.weight.grad.abs().sum() > 0
    assert model.value_mlp[-1].weight.grad.abs().sum() > 0
    assert model.critic.noaction_embedding.grad is not None

