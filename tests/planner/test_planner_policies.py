"""SingleLegPolicy and GaitNetPolicy decisions, make_policy and the planner.yaml defaults."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from gaitnet_common.types import HeightMap, RobotState
from gaitnet_planner.candidates import CandidateConfig
from gaitnet_planner.checkpoints import CheckpointError, save_checkpoint
from gaitnet_planner.networks import (
    CostMapInference,
    CostMapModel,
    GaitNetActorCritic,
    GaitNetConfig,
)
from gaitnet_planner.observations import build_xg
from gaitnet_planner.policies import (
    POLICY_KINDS,
    GaitNetPolicy,
    PlannerConfig,
    SingleLegPolicy,
    blocked_legs,
    candidate_config,
    candidates_batch,
    footsteps_from_actions,
    make_obs,
    make_policy,
    overlap_blocked,
)
from gaitnet_planner.registry import ABLATION_COST, ABLATION_DURATION, DEFAULT_POLICY, POLICIES
import numpy as np
import pytest
import torch
import yaml

N = 25
U = np.array([0.1, 0.0, 0.0])
NO_SWING = np.zeros(4, dtype=bool)
YAML = Path(__file__).resolve().parents[2] / 'ros2_ws/src/gaitnet_planner/config/planner.yaml'


def constant_costmap(maps: np.ndarray) -> CostMapModel:
    """A CostMapModel whose output is `maps` (4, 5, 5) whatever the input."""
    model = CostMapModel()
    with torch.no_grad():
        for leg, net in enumerate(model.legs):
            net.out.weight.zero_()
            net.out.bias.copy_(torch.as_tensor(maps[leg].ravel()))
    return model


def flat_heightmap() -> HeightMap:
    return HeightMap(heights=np.zeros((4, N, N), np.float32),
                     valid=np.ones((4, N, N), dtype=bool), centers=np.zeros((4, 2)),
                     yaw=0.0, resolution=0.015)


def state() -> RobotState:
    s = RobotState()
    s.base_pos[2] = 0.3
    s.foot_contact[:] = True
    return s


def baseline_maps() -> np.ndarray:
    maps = np.full((4, 5, 5), 0.8, dtype=np.float32)
    maps[0, 2, 2] = 0.5
    maps[2, 3, 2] = 0.1  # the global minimum: RL, dx = +0.075, dy = 0
    maps[3, 1, 1] = 0.3
    return maps


def test_single_leg_picks_the_lowest_cost_over_all_legs() -> None:
    policy = SingleLegPolicy(constant_costmap(baseline_maps()))
    d = policy.decide(state(), flat_heightmap(), U, NO_SWING)
    assert d.action.leg == 2
    assert d.action.dx == pytest.approx(0.075) and d.action.dy == pytest.approx(0.0)
    assert d.action.duration == 0.2
    assert d.chosen == 16  # first row of leg 2's slot
    assert d.cost_maps.shape == (4, 5, 5) and d.logits.shape == (33,)
    np.testing.assert_allclose(d.cost_maps, baseline_maps(), atol=1e-6)


def test_single_leg_waits_while_any_leg_swings_and_avoids_voids() -> None:
    policy = SingleLegPolicy(constant_costmap(baseline_maps()))
    d = policy.decide(state(), flat_heightmap(), U, np.array([False, False, False, True]))
    assert d.action.is_noop and d.candidates.noaction[d.chosen]
    hm = flat_heightmap()
    hm.valid[2, 14:20, 9:16] = False  # a hole over RL's best region (cell row 17, col 12)
    d = policy.decide(state(), hm, U, NO_SWING)
    assert (d.action.leg, d.action.dx, d.action.dy) == (3, pytest.approx(-0.075),
                                                        pytest.approx(-0.075))


def test_single_leg_never_adds_noise() -> None:
    policy = SingleLegPolicy(constant_costmap(baseline_maps()), CandidateConfig(noise=True))
    d = policy.decide(state(), flat_heightmap(), U, NO_SWING)
    assert not policy.cfg.noise
    assert d.candidates.cost[16] == pytest.approx(0.1, abs=1e-6)


def gaitnet(cfg: GaitNetConfig = GaitNetConfig()) -> GaitNetActorCritic:
    torch.manual_seed(0)
    model = GaitNetActorCritic(cfg)
    with torch.no_grad():
        model.actor.logit_head.weight.normal_(std=1.0)  # a decisive untrained policy
        model.actor.duration_head.weight.normal_(std=1.0)
    return model


def test_gaitnet_deterministic_is_reproducible_and_argmax() -> None:
    policy = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet(), seed=3)
    first = [policy.decide(state(), flat_heightmap(), U, NO_SWING) for _ in range(3)]
    policy.reset()
    again = [policy.decide(state(), flat_heightmap(), U, NO_SWING) for _ in range(3)]
    for a, b in zip(first, again):
        assert a.action == b.action and a.chosen == b.chosen
    d = first[0]
    masked = np.where(d.candidates.noaction, -np.inf, d.logits)
    noop = int(np.flatnonzero(d.candidates.noaction)[0])
    masked[noop] = d.logits[noop]
    assert d.chosen == int(np.argmax(masked))
    assert d.action.probability == 1.0
    if not d.action.is_noop:
        assert d.action.duration == pytest.approx(d.durations[d.chosen])
        assert 0.1 <= d.action.duration <= 0.3
    # Noise differs between successive decisions (same state), as seeded.
    assert not np.array_equal(first[0].candidates.cost, first[1].candidates.cost)


def test_gaitnet_sampled_is_seeded() -> None:
    policy = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet(), sample=True, seed=5)
    a = [policy.decide(state(), flat_heightmap(), U, NO_SWING).action for _ in range(5)]
    policy.reset(5)
    b = [policy.decide(state(), flat_heightmap(), U, NO_SWING).action for _ in range(5)]
    assert a == b
    assert all(0.0 < x.probability <= 1.0 for x in a)


def forward_leaning_state() -> RobotState:
    """Feet on a 0.4 x 0.3 m rectangle with the base 5 cm ahead of its centre: lifting a
    front leg leaves the base 3 cm outside the other feet's triangle, a rear leg 3 cm inside."""
    s = state()
    s.foot_pos_base[:, :2] = [[0.15, 0.15], [0.15, -0.15], [-0.25, 0.15], [-0.25, -0.15]]
    s.foot_pos_base[:, 2] = -0.3
    return s


def test_the_support_filter_blocks_legs_whose_liftoff_leaves_the_base_unsupported() -> None:
    maps = baseline_maps()
    maps[0, 2, 2] = 0.05  # FL's nominal foothold is now the cheapest step
    free = SingleLegPolicy(constant_costmap(maps))
    assert free.decide(forward_leaning_state(), flat_heightmap(), U, NO_SWING).action.leg == 0
    filtered = SingleLegPolicy(constant_costmap(maps), min_support_margin=-0.02)
    d = filtered.decide(forward_leaning_state(), flat_heightmap(), U, NO_SWING)
    assert d.action.leg == 2  # the cheapest of the supported legs
    assert not np.any(np.isin(d.candidates.legs, [0, 1]))
    gn = GaitNetPolicy(constant_costmap(maps), gaitnet(), sample=True, min_support_margin=-0.02)
    for _ in range(5):
        d = gn.decide(forward_leaning_state(), flat_heightmap(), U, NO_SWING)
        assert d.action.leg in (-1, 2, 3)
    cfg = PlannerConfig(policy='single_leg', support_filter=True, min_support_margin=-0.02)
    assert cfg.to_dict()['support_filter'] is True


def test_the_overlap_rule_blocks_a_second_swing_below_its_speed_only() -> None:
    one_swinging = np.array([True, False, False, False])
    slow, fast = np.array([0.1, 0.0, 0.0]), np.array([0.09, 0.09, 0.0])  # |v| 0.1, 0.127
    assert blocked_legs(state(), slow, one_swinging, None, 0.0) is None  # off
    assert blocked_legs(state(), slow, one_swinging, None, 0.12).all()
    assert blocked_legs(state(), fast, one_swinging, None, 0.12) is None
    assert blocked_legs(state(), slow, NO_SWING, None, 0.12) is None  # nothing in swing
    rule = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet(), sample=True,
                         overlap_min_speed=0.12)
    free = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet(), sample=True)
    stepped = 0
    for _ in range(10):
        assert rule.decide(state(), flat_heightmap(), slow, one_swinging).action.is_noop
        stepped += not free.decide(state(), flat_heightmap(), slow, one_swinging).action.is_noop
        assert rule.decide(state(), flat_heightmap(), slow, NO_SWING).candidates.legs.size > 1
    assert stepped > 0  # without the rule the untrained net does lift a second leg
    assert make_policy(PlannerConfig(policy='gaitnet_dagger',
                                     overlap_min_speed=0.12)).overlap_min_speed == 0.12
    # Above its speed the rule leaves the support filter's answer as it is.
    lean = forward_leaning_state()
    np.testing.assert_array_equal(blocked_legs(lean, fast, one_swinging, -0.02, 0.12),
                                  [True, True, False, False])
    assert blocked_legs(lean, slow, one_swinging, -0.02, 0.12).all()
    # Batched (the training env): per robot, and None when off.
    u = np.array([[0.1, 0.0, 0.0], [0.1, 0.1, 0.0], [0.0, 0.0, 0.0]])
    swing = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]], dtype=bool)
    np.testing.assert_array_equal(overlap_blocked(u, swing, 0.12)[:, 0], [True, False, False])
    assert overlap_blocked(u, swing, 0.12).shape == (3, 4)
    assert overlap_blocked(u, swing, 0.0) is None


def test_gaitnet_two_swinging_legs_means_no_action() -> None:
    policy = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet(), sample=True)
    for _ in range(5):
        d = policy.decide(state(), flat_heightmap(), U, np.array([True, True, False, False]))
        assert d.action.is_noop


def test_gaitnet_rejects_non_finite_state() -> None:
    policy = GaitNetPolicy(constant_costmap(baseline_maps()), gaitnet())
    s = state()
    s.base_lin_vel[0] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        policy.decide(s, flat_heightmap(), U, NO_SWING)


def test_make_policy_from_checkpoints(tmp_path: Path) -> None:
    costmap = save_checkpoint(tmp_path / 'costmap.pt', constant_costmap(baseline_maps()),
                              commit='test')
    ablated = save_checkpoint(tmp_path / 'dur.pt', gaitnet(GaitNetConfig(
        top_k=4, fixed_duration=0.247)), commit='test')
    policy = make_policy(PlannerConfig(policy='gaitnet_duration_ablated',
                                       costmap_model=str(costmap), gaitnet_model=str(ablated)))
    assert isinstance(policy, GaitNetPolicy) and policy.cfg.top_k == 4
    for _ in range(10):
        d = policy.decide(state(), flat_heightmap(), U, NO_SWING)
        assert d.candidates.legs.shape == (17,)
        if not d.action.is_noop:
            assert d.action.duration == pytest.approx(0.247)
    single = make_policy(PlannerConfig(policy='single_leg', costmap_model=str(costmap)))
    assert isinstance(single, SingleLegPolicy)
    assert single.decide(state(), flat_heightmap(), U, NO_SWING).action.leg == 2


def test_make_policy_reports_a_missing_checkpoint(tmp_path: Path) -> None:
    costmap = save_checkpoint(tmp_path / 'costmap.pt', CostMapModel(), commit='test')
    with pytest.raises(CheckpointError, match='absent.pt: no such checkpoint file'):
        make_policy(PlannerConfig(costmap_model=str(costmap),
                                  gaitnet_model=str(tmp_path / 'absent.pt')))
    with pytest.raises(ValueError, match='policy'):
        PlannerConfig(policy='random')


def test_make_policy_checks_the_ablation_matches_the_policy(tmp_path: Path) -> None:
    costmap = save_checkpoint(tmp_path / 'costmap.pt', CostMapModel(), commit='test')
    plain = save_checkpoint(tmp_path / 'plain.pt', GaitNetActorCritic(), commit='test')
    flags = {ABLATION_COST: 'ablate_cost', ABLATION_DURATION: 'fixed_duration'}
    ablations = [(e.name, flags[e.ablation]) for e in POLICIES.values() if e.ablation]
    assert ('gaitnet_cost_ablated', 'ablate_cost') in ablations
    assert ('gaitnet_duration_ablated', 'fixed_duration') in ablations
    assert ('gaitnet_cost_ablated_ppo', 'ablate_cost') in ablations
    assert ('gaitnet_duration_ablated_ppo', 'fixed_duration') in ablations
    for policy, flag in ablations:
        with pytest.raises(CheckpointError, match=f'plain.pt: policy {policy} .*{flag}'):
            make_policy(PlannerConfig(policy=policy, costmap_model=str(costmap),
                                      gaitnet_model=str(plain)))
    cost_ablated = save_checkpoint(tmp_path / 'ca.pt', GaitNetActorCritic(
        GaitNetConfig(ablate_cost=True)), commit='test')
    policy = make_policy(PlannerConfig(policy='gaitnet_cost_ablated',
                                       costmap_model=str(costmap),
                                       gaitnet_model=str(cost_ablated)))
    assert policy.name == 'gaitnet_cost_ablated'


def test_planner_yaml_mirrors_the_config_defaults() -> None:
    params = yaml.safe_load(YAML.read_text())['planner']['ros__parameters']
    defaults = PlannerConfig().to_dict()
    # The policy's default is the registry's only (gaitnet_planner.registry.DEFAULT_POLICY).
    assert set(params) == {f.name for f in fields(PlannerConfig)} - {'policy'}
    assert PlannerConfig(**params).policy == DEFAULT_POLICY
    assert DEFAULT_POLICY in POLICY_KINDS
    for name, value in params.items():
        assert value == defaults[name], name


def test_gaitnet_policy_matches_the_torch_actor() -> None:
    model = gaitnet()
    policy = GaitNetPolicy(constant_costmap(baseline_maps()), model, seed=2)
    s = state()
    for swing in (NO_SWING, np.array([False, True, False, False])):
        d = policy.decide(s, flat_heightmap(), U, swing)
        with torch.no_grad():
            res = model.act(make_obs(build_xg(s, U), d.candidates), deterministic=True,
                            with_value=False)
        assert d.chosen == int(res.action[0, 0])
        np.testing.assert_allclose(d.logits, res.logits[0].numpy(), rtol=1e-4, atol=1e-5)
        if not d.action.is_noop:
            assert d.action.duration == pytest.approx(float(res.action[0, 1]), rel=1e-5)


def test_batch_helpers_for_rollouts() -> None:
    """N robots: x_c -> cost maps -> candidates -> actor-critic -> FootstepActions."""
    cfg = GaitNetConfig(top_k=4)
    model = gaitnet(cfg)
    n = 3
    xc = np.zeros((n, 18), np.float32)
    xg = np.zeros((n, 25), np.float32)
    valid = np.ones((n, 4, N, N), dtype=bool)
    swing = np.zeros((n, 4), dtype=bool)
    swing[2, :2] = True
    maps, cands = candidates_batch(constant_costmap(baseline_maps()), xc, valid, 0.015, swing,
                                   np.random.default_rng(0), candidate_config(cfg))
    assert maps.shape == (n, 4, 5, 5) and cands.legs.shape == (n, 17)
    fast_maps, fast = candidates_batch(CostMapInference(constant_costmap(baseline_maps())), xc,
                                       valid, 0.015, swing, np.random.default_rng(0),
                                       candidate_config(cfg))
    np.testing.assert_allclose(fast_maps, maps, atol=1e-6)
    np.testing.assert_array_equal(fast.legs, cands.legs)
    res = model.act(make_obs(xg, cands), generator=torch.Generator().manual_seed(0))
    assert res.value is not None and res.value.shape == (n,)
    actions = footsteps_from_actions(cands, res.action.detach().numpy(),
                                     res.log_prob.exp().detach().numpy())
    assert len(actions) == n and actions[2].is_noop
    for i, a in enumerate(actions):
        row = int(res.action[i, 0])
        assert a.leg == cands.legs[i, row]
        if not a.is_noop:
            assert a.dx == pytest.approx(float(cands.dx[i, row]))
            assert 0.1 <= a.duration <= 0.3
