"""PPO loss and update on a tiny fixed batch; actor/critic shapes with padded candidates."""

from __future__ import annotations

from gaitnet_common.constants import NUM_LEGS, XG_DIM
from gaitnet_planner.networks import CANDIDATE_DIM, GaitNetActorCritic, GaitNetConfig, GaitNetObs
from gaitnet_training.ppo import PPO, PPOConfig, RolloutStorage, ppo_loss
import pytest
import torch


def _obs(b: int, cfg: GaitNetConfig, seed: int = 0) -> GaitNetObs:
    """A batch whose rows have a varying number of real candidates, the rest padded."""
    g = torch.Generator().manual_seed(seed)
    k = cfg.num_candidates
    cand = torch.zeros(b, k, CANDIDATE_DIM)
    noaction = torch.ones(b, k, dtype=torch.bool)
    for i in range(b):
        real = i % (k - 1)  # row 0: no footstep at all (two legs in swing)
        for j in range(real):
            leg = j // cfg.top_k
            cand[i, j, leg] = 1.0
            cand[i, j, NUM_LEGS:NUM_LEGS + 2] = 0.1 * torch.randn(2, generator=g)
            cand[i, j, NUM_LEGS + 2] = torch.rand(1, generator=g)
            noaction[i, j] = False
    return GaitNetObs(torch.randn(b, XG_DIM, generator=g), cand, noaction)


def test_actor_critic_shapes_with_padded_noaction_candidates() -> None:
    cfg = GaitNetConfig(top_k=2)
    model = GaitNetActorCritic(cfg)
    obs = _obs(5, cfg)
    res = model.act(obs, generator=torch.Generator().manual_seed(1))
    assert res.action.shape == (5, 2) and res.log_prob.shape == (5,)
    assert res.value.shape == (5,) and res.logits.shape == (5, cfg.num_candidates)
    # Row 0 has only no-action rows: the first one is the only choice.
    assert int(res.action[0, 0]) == 0
    # Never an extra (masked) no-action row.
    chosen = res.action[:, 0].long()
    first_noop = obs.noaction.int().argmax(1)
    is_noop = obs.noaction.gather(1, chosen[:, None]).squeeze(1)
    assert torch.all(~is_noop | (chosen == first_noop))
    logp, ent, value = model.evaluate(obs, res.action)
    assert torch.allclose(logp, res.log_prob) and ent.shape == (5,) and value.shape == (5,)
    assert torch.isfinite(ent).all() and ent[0] == 0.0


def _batch(model: GaitNetActorCritic, obs: GaitNetObs) -> dict[str, torch.Tensor]:
    with torch.no_grad():
        res = model.act(obs, generator=torch.Generator().manual_seed(2))
    adv = torch.linspace(-1.0, 1.0, obs.xg.shape[0])
    return {'xg': obs.xg, 'candidates': obs.candidates, 'noaction': obs.noaction,
            'actions': res.action, 'log_probs': res.log_prob, 'values': res.value,
            'advantages': adv, 'returns': res.value + adv}


def test_ratio_one_at_start_makes_the_clipped_objective_the_plain_one() -> None:
    cfg = GaitNetConfig(top_k=2)
    torch.manual_seed(0)
    model = GaitNetActorCritic(cfg)
    batch = _batch(model, _obs(8, cfg))
    with torch.no_grad():
        terms = ppo_loss(model, batch, PPOConfig())
    assert float(terms.approx_kl) == pytest.approx(0.0, abs=1e-6)
    assert float(terms.clip_fraction) == 0.0
    assert float(terms.surrogate) == pytest.approx(float(terms.unclipped_surrogate), abs=1e-6)
    assert float(terms.surrogate) == pytest.approx(-float(batch['advantages'].mean()), abs=1e-6)
    # Values equal the stored ones: clipped and plain value losses agree (returns - V = A).
    assert float(terms.value) == pytest.approx(float(batch['advantages'].pow(2).mean()),
                                               rel=1e-5)
    expected = (float(terms.surrogate) + 0.5 * float(terms.value)
                - 0.02 * float(terms.entropy))
    assert float(terms.loss) == pytest.approx(expected, rel=1e-5)


def _filled_storage(model: GaitNetActorCritic, cfg: GaitNetConfig) -> RolloutStorage:
    obs = _obs(16, cfg, seed=3)
    storage = RolloutStorage(2, 8, cfg.num_candidates, XG_DIM, CANDIDATE_DIM)
    with torch.no_grad():
        res = model.act(obs, generator=torch.Generator().manual_seed(4))
    reward = torch.where(res.log_prob > res.log_prob.median(), 1.0, -1.0)
    for t in range(2):
        sl = slice(8 * t, 8 * (t + 1))
        storage.add(GaitNetObs(obs.xg[sl], obs.candidates[sl], obs.noaction[sl]),
                    res.action[sl], res.log_prob[sl], res.value[sl], reward[sl],
                    torch.ones(8, dtype=torch.bool), torch.zeros(8))
    storage.compute_returns(torch.zeros(8), 0.99, 0.95)
    return storage


def test_update_moves_the_policy_towards_positive_advantages() -> None:
    cfg = GaitNetConfig(top_k=2)
    torch.manual_seed(0)
    model = GaitNetActorCritic(cfg)
    storage = _filled_storage(model, cfg)
    before = storage.flat()
    ppo = PPO(model, PPOConfig(learning_rate=1e-3), torch.Generator().manual_seed(5))
    stats = ppo.update(storage)
    assert {'loss', 'value', 'entropy', 'approx_kl', 'clip_fraction', 'grad_norm'} <= set(stats)
    with torch.no_grad():
        logp, _, _ = model.evaluate(GaitNetObs(before['xg'], before['candidates'],
                                               before['noaction']), before['actions'])
    gain = (logp - before['log_probs']) * before['advantages'].sign()
    assert float(gain.mean()) > 0.0
    with pytest.raises(RuntimeError):
        for _ in range(3):
            storage.add(GaitNetObs(before['xg'][:8], before['candidates'][:8],
                                   before['noaction'][:8]),
                        before['actions'][:8], before['log_probs'][:8], before['values'][:8],
                        torch.ones(8), torch.zeros(8, dtype=torch.bool), torch.zeros(8))

def test_value_only_update_trains_the_critic_and_leaves_the_actor() -> None:
    cfg = GaitNetConfig(top_k=2)
    torch.manual_seed(0)
    model = GaitNetActorCritic(cfg)
    storage = _filled_storage(model, cfg)
    actor0 = {k: v.clone() for k, v in model.actor.state_dict().items()}
    critic0 = {k: v.clone() for k, v in model.value_mlp.state_dict().items()}
    data = storage.flat()
    obs = GaitNetObs(data['xg'], data['candidates'], data['noaction'])
    with torch.no_grad():
        err0 = float((model.value(obs) - data['returns']).pow(2).mean())
    ppo = PPO(model, PPOConfig(learning_rate=1e-3), torch.Generator().manual_seed(5))
    ppo.update(storage, value_only=True)
    for k, v in model.actor.state_dict().items():
        assert torch.equal(v, actor0[k]), k
    assert any(not torch.equal(v, critic0[k]) for k, v in model.value_mlp.state_dict().items())
    with torch.no_grad():
        err1 = float((model.value(obs) - data['returns']).pow(2).mean())
    assert err1 < err0
    # The actor's Adam moments were never created, so a later full update starts clean.
    assert all(id(p) not in {id(q) for q in ppo.optimizer.state}
               for p in model.actor.parameters())


def test_adaptive_learning_rate_follows_the_kl() -> None:
    cfg = GaitNetConfig(top_k=2)
    torch.manual_seed(0)
    model = GaitNetActorCritic(cfg)
    ppo = PPO(model, PPOConfig(learning_rate=1e-3, desired_kl=0.01))
    ppo._adapt_lr(0.05)  # > 2 x desired: smaller
    assert ppo.learning_rate == pytest.approx(1e-3 / 1.5)
    ppo._adapt_lr(0.01)  # within the band: unchanged
    assert ppo.learning_rate == pytest.approx(1e-3 / 1.5)
    ppo._adapt_lr(0.001)  # < desired / 2: larger
    assert ppo.learning_rate == pytest.approx(1e-3)
    for _ in range(100):
        ppo._adapt_lr(1.0)
    assert ppo.learning_rate == pytest.approx(PPOConfig().lr_min)
    # A real update reports the step size it ended with.
    stats = PPO(model, PPOConfig(learning_rate=1e-3, desired_kl=1e-9)).update(
        _filled_storage(model, cfg))
    assert stats['learning_rate'] < 1e-3


def test_footstep_kl_is_zero_for_itself_and_matches_a_hand_computation() -> None:
    from gaitnet_planner.networks import FootstepDistribution
    from gaitnet_training.ppo import footstep_kl

    noaction = torch.tensor([[False, False, True, True]])  # 2 footsteps, 1 no-action, 1 pad
    ref = FootstepDistribution(torch.tensor([[1.0, 0.0, -1.0, 5.0]]),
                               torch.tensor([[0.20, 0.25, 0.2, 0.2]]), noaction, 0.01, None)
    new = FootstepDistribution(torch.tensor([[0.0, 0.0, 0.0, -3.0]]),
                               torch.tensor([[0.21, 0.25, 0.1, 0.3]]), noaction, 0.01, None)
    assert float(footstep_kl(ref, ref)[0]) == pytest.approx(0.0, abs=1e-7)
    # Row 3 is an extra no-action row: masked. p_ref over rows 0-2 = softmax(1, 0, -1).
    e = torch.exp(torch.tensor([1.0, 0.0, -1.0]))
    p = e / e.sum()
    q = torch.full((3,), 1.0 / 3.0)
    categorical = float((p * (p / q).log()).sum())
    duration = float(p[0]) * 0.01 ** 2 / (2 * 0.01 ** 2)  # only row 0's mean moved
    assert float(footstep_kl(ref, new)[0]) == pytest.approx(categorical + duration, rel=1e-5)
    fixed = FootstepDistribution(new.logits.clone(), new.duration_mean, noaction, 0.01, 0.247)
    fixed_ref = FootstepDistribution(ref.logits.clone(), ref.duration_mean, noaction, 0.01,
                                     0.247)
    assert float(footstep_kl(fixed_ref, fixed)[0]) == pytest.approx(categorical, rel=1e-5)


def test_the_anchor_pulls_the_policy_back_to_its_reference() -> None:
    import copy

    cfg = GaitNetConfig(top_k=2)
    torch.manual_seed(0)
    reference = GaitNetActorCritic(cfg)
    model = copy.deepcopy(reference)
    with torch.no_grad():  # move the policy away from the reference
        for p in model.actor.parameters():
            p.add_(0.3 * torch.randn_like(p))
    storage = _filled_storage(model, cfg)
    data = storage.flat()
    obs = GaitNetObs(data['xg'], data['candidates'], data['noaction'])
    from gaitnet_training.ppo import footstep_kl

    def kl() -> float:
        with torch.no_grad():
            return float(footstep_kl(reference.distribution(obs), model.distribution(obs)).mean())

    before = kl()
    storage.advantages.zero_()  # no policy signal: only the anchor acts on the actor
    ppo = PPO(model, PPOConfig(learning_rate=1e-3, entropy_coef=0.0, anchor_coef=1.0,
                               normalize_advantages=False),
              torch.Generator().manual_seed(5), reference=reference)
    stats = ppo.update(storage)
    assert stats['anchor_kl'] > 0.0
    assert kl() < before
