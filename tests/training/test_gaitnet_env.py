"""The GaitNet training environment: reward terms, terminations, commands, curriculum, and
the vectorised env's tick bookkeeping (with an untrained cost-map net: only the plumbing is
tested here, not what the candidates are worth)."""

from __future__ import annotations

import math

from gaitnet_planner.networks import CostMapModel, GaitNetActorCritic, GaitNetConfig
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_training.env import (
    REWARD_TERMS,
    STRIP_COMMANDS,
    CommandConfig,
    CurriculumConfig,
    EnvConfig,
    GaitNetVecEnv,
    RewardWeights,
    compute_reward_terms,
    next_level,
    sample_command,
    weighted_reward,
)
import numpy as np
import pytest
import torch

T = {name: i for i, name in enumerate(REWARD_TERMS)}


def _terms(lin=(0.1, 0.0, 0.0), ang=(0.0, 0.0, 0.2), grav=(0.0, 0.0, -1.0), u=(0.1, 0.0, 0.2),
           foot_vel=None, contact=(True,) * 4, acted=False, terminated=False) -> np.ndarray:
    fv = np.zeros((1, 4, 3)) if foot_vel is None else np.asarray(foot_vel, float)[None]
    return compute_reward_terms(np.array([lin]), np.array([ang]), np.array([grav]),
                                np.array([u]), fv, np.array([contact]), np.array([acted]),
                                np.array([terminated]))[0]


def test_perfect_tracking_gives_exp0_terms_and_no_penalties() -> None:
    terms = _terms()
    assert terms[T['is_alive']] == 1.0
    assert terms[T['track_lin_vel_xy_exp']] == 1.0
    assert terms[T['track_ang_vel_z_exp']] == 1.0
    for name in ('op_reward', 'is_terminated', 'lin_vel_z_l2', 'ang_vel_xy_l2',
                 'flat_orientation_l2', 'foot_slip'):
        assert terms[T[name]] == 0.0, name
    total = weighted_reward(terms[None], RewardWeights(), 0.04)[0]
    assert total == pytest.approx(0.04 * (0.4 + 0.5 + 0.5))
    assert weighted_reward(terms[None], RewardWeights(), None)[0] == pytest.approx(1.4)


def test_hand_computed_terms() -> None:
    s = math.sin(0.3)
    terms = _terms(lin=(-0.3, 0.0, 0.1), ang=(0.1, -0.2, 0.7), grav=(s, 0.0, -math.cos(0.3)),
                   u=(0.2, 0.0, 0.2),
                   foot_vel=[[3.0, 4.0, 9.0], [1.0, 0.0, 0.0], [0.0, 0.0, 5.0], [7.0, 7.0, 7.0]],
                   contact=(True, True, True, False), acted=True)
    assert terms[T['track_lin_vel_xy_exp']] == pytest.approx(math.exp(-0.25 / 0.25))
    assert terms[T['track_ang_vel_z_exp']] == pytest.approx(math.exp(-0.25 / 0.25))
    assert terms[T['lin_vel_z_l2']] == pytest.approx(0.01)
    assert terms[T['ang_vel_xy_l2']] == pytest.approx(0.05)
    assert terms[T['flat_orientation_l2']] == pytest.approx(s * s)
    # ||(3, 4)|| + ||(1, 0)|| + ||(0, 0)||; the lifted foot does not count.
    assert terms[T['foot_slip']] == pytest.approx(6.0)
    assert terms[T['op_reward']] == 1.0
    w = RewardWeights()
    expected = (0.4 + 0.5 * math.exp(-1) * 2 - 0.1 - 2.5 * 0.01 - 0.1 * 0.05 - 8 * s * s
                - 6 * 6.0)
    assert weighted_reward(terms[None], w, None)[0] == pytest.approx(expected)


def test_a_fallen_robot_is_terminated_and_pays_the_penalty() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='curriculum', level=0)))
    b = sim.index.qpos_base
    sim.data.qpos[b + 2] = 0.08  # lying on the ground ...
    sim.data.qpos[b + 3:b + 7] = (math.cos(0.8), math.sin(0.8), 0.0, 0.0)  # ... rolled 92 deg
    sim.forward()
    term = sim.termination()
    assert term.terminated and not term.time_out
    state = sim.state()
    terms = compute_reward_terms(state.base_lin_vel[None], state.base_ang_vel[None],
                                 state.gravity_base[None], np.zeros((1, 3)), np.zeros((1, 4, 3)),
                                 state.foot_contact[None], np.array([False]),
                                 np.array([term.terminated]))[0]
    assert terms[T['is_terminated']] == 1.0 and terms[T['is_alive']] == 0.0
    assert terms[T['flat_orientation_l2']] > 0.9
    # A time-out is not a failure: alive, no penalty.
    timeout = _terms(terminated=False)
    assert timeout[T['is_terminated']] == 0.0 and timeout[T['is_alive']] == 1.0


def test_commands_follow_a3() -> None:
    rng = np.random.default_rng(0)
    cfg = CommandConfig()
    u = np.array([sample_command(rng, cfg) for _ in range(4000)])
    assert np.all(np.abs(u[:, :2]) <= 0.2) and np.all(np.abs(u[:, 2]) <= 0.4)
    zero = np.all(u == 0.0, axis=1).mean()
    assert 0.03 < zero < 0.07
    assert u[:, 0].std() > 0.1 and u[:, 2].std() > 0.2


def test_strip_commands_hold_one_forward_speed_for_the_episode() -> None:
    rng = np.random.default_rng(0)
    u = np.array([sample_command(rng, STRIP_COMMANDS) for _ in range(2000)])
    assert np.all((u[:, 0] >= 0.05) & (u[:, 0] <= 0.2)) and not np.any(u[:, 1:])
    # Held: the next resample lies past any episode (evaluate.py's 20 s included).
    assert min(STRIP_COMMANDS.resample_range) > 3600.0


@pytest.mark.parametrize('level', [0, 5, 9])
def test_strip_terrain_levels_have_the_tiles_void_densities(level: int) -> None:
    tile = EnvConfig().terrain_config(level, seed=4)
    strip = EnvConfig(terrain='strip').terrain_config(level, seed=4)
    assert tile.kind == 'curriculum' and strip.kind == 'strip'
    assert strip.void_density == pytest.approx(tile.density()) and strip.seed == 4
    assert strip.void_density == pytest.approx(level / 9 * 0.4)
    with pytest.raises(ValueError, match='terrain'):
        EnvConfig(terrain='stairs').terrain_config(level)


def test_a_strip_robot_walks_the_evaluation_strip() -> None:
    torch.manual_seed(0)
    cfg = EnvConfig(num_envs=1, seed=2, terrain='strip', commands=STRIP_COMMANDS)
    cfg.curriculum.start_level = 9
    env = GaitNetVecEnv(cfg, CostMapModel())
    env.reset()
    robot = env.groups[0].robots[0]
    terrain = env.groups[0].eng.sims[0].terrain
    assert terrain.cfg.kind == 'strip' and terrain.cfg.void_density == pytest.approx(0.4)
    assert terrain.void_fraction() == pytest.approx(0.4, abs=0.01)
    # On the strip's spawn platform, facing +x, with a forward command.
    x, y = robot.state.base_pos[:2]
    assert 0.0 < x < terrain.cfg.platform_length and abs(y) < 0.1
    assert 0.05 <= robot.u[0] <= 0.2 and robot.u[1] == 0.0 == robot.u[2]
    env.close()


def test_a_mixed_env_walks_odd_robots_on_the_strip_under_held_forward_speeds() -> None:
    cfg = EnvConfig(terrain='mixed')
    assert [cfg.robot_terrain(i) for i in range(4)] == ['curriculum', 'strip'] * 2
    assert cfg.terrain_config(5, seed=4, robot=3).kind == 'strip'
    assert cfg.terrain_config(5, seed=4, robot=2).kind == 'curriculum'
    assert EnvConfig(terrain='strip').robot_commands(1) is not STRIP_COMMANDS
    with pytest.raises(ValueError, match='robot'):  # a mixed env's terrain needs the robot
        cfg.terrain_config(5)
    from gaitnet_training.env import RobotGroup
    # A worker's group holds robots by their index in the env: robot 1 alone is a strip one.
    lone = RobotGroup(EnvConfig(terrain='mixed', seed=2), [1])
    assert lone.eng.sims[0].terrain.cfg.kind == 'strip'
    assert lone.robots[0].commands == STRIP_COMMANDS
    torch.manual_seed(0)
    cfg = EnvConfig(num_envs=2, seed=2, terrain='mixed')  # A.3 commands on the tiles
    cfg.curriculum.start_level = 5
    env = GaitNetVecEnv(cfg, CostMapModel())
    env.reset()
    group = env.groups[0]
    tile_robot, strip_robot = group.robots
    assert tile_robot.commands is cfg.commands and strip_robot.commands == STRIP_COMMANDS
    for _ in range(2):  # the first episode, then a new one: each robot keeps its terrain
        kinds = [sim.terrain.cfg.kind for sim in group.eng.sims]
        assert kinds == ['curriculum', 'strip']
        assert 0.05 <= strip_robot.u[0] <= 0.2 and not strip_robot.u[1:].any()
        assert strip_robot.next_resample > 3600.0
        assert tile_robot.next_resample < 11.0  # A.3 resamples every 2.5-10 s
        group._reset([0, 1])
    env.close()


def test_curriculum_promotes_demotes_and_clamps() -> None:
    cfg = CurriculumConfig()
    assert next_level(3, failed=True, moved=5.0, commanded=1.0, cfg=cfg) == 2
    assert next_level(0, failed=True, moved=0.0, commanded=1.0, cfg=cfg) == 0
    assert next_level(3, failed=False, moved=0.6, commanded=1.0, cfg=cfg) == 4
    assert next_level(3, failed=False, moved=0.4, commanded=1.0, cfg=cfg) == 3
    assert next_level(9, failed=False, moved=2.0, commanded=1.0, cfg=cfg) == 9
    off = CurriculumConfig(enabled=False)
    assert next_level(3, failed=True, moved=0.0, commanded=1.0, cfg=off) == 3


def test_env_decides_every_40_ticks_in_walk_and_bootstraps_time_outs() -> None:
    torch.manual_seed(0)
    cfg = EnvConfig(num_envs=2, seed=3, episode_duration=1.4)
    env = GaitNetVecEnv(cfg, CostMapModel())  # untrained net: plumbing only
    model = GaitNetActorCritic(GaitNetConfig())
    group = env.groups[0]
    sims = group.eng.sims
    obs = env.reset()
    assert obs.xg.shape == (2, 25) and obs.candidates.shape == (2, 33, 7)
    gen = torch.Generator().manual_seed(0)
    time_outs = 0
    for _ in range(14):
        for i, sim in enumerate(sims):
            assert group.eng.ctrl.mode_of(i).value == 'WALK'
            assert sim.tick % cfg.decision_ticks == 0  # a planner tick
        ticks = [sim.tick for sim in sims]
        with torch.no_grad():
            act = model.act(obs, generator=gen).action
        # Make the robots stand still (no-action) so that they live to the time-out.
        act[:, 0] = obs.noaction.int().argmax(1).float()
        st = env.step(act.numpy())
        for i, sim in enumerate(sims):
            if not (st.terminated[i] or st.time_out[i]):
                assert sim.tick == ticks[i] + cfg.decision_ticks
        assert st.reward.shape == (2,) and st.terms.shape == (2, len(REWARD_TERMS))
        if st.time_out.any():
            time_outs += int(st.time_out.sum())
            assert st.terminal_obs is not None
            assert st.terminal_obs.xg.shape[0] == len(st.terminal_index)
            assert np.array_equal(st.terminal_index, np.flatnonzero(st.time_out))
            assert all(e.survived and e.reason == 'time_out' for e in st.episodes)
        obs = st.obs
    assert time_outs == 2  # both robots reached the 1.4 s time-out once
    timing, ticks = env.take_timing()
    assert ticks > 14 * 2 * 30 and timing['physics'] > 0.0 and timing['controller'] > 0.0
    state = env.get_state()
    assert len(state['levels']) == 2 and len(state['robot_rng']) == 2
    env.close()


@pytest.mark.parametrize('min_speed', [0.0, 1.0])
def test_the_overlap_rule_leaves_only_no_action_while_a_slow_robot_swings(
        min_speed: float) -> None:
    from gaitnet_planner.policies import PlannerConfig

    assert EnvConfig().overlap_min_speed == PlannerConfig().overlap_min_speed  # as deployed
    torch.manual_seed(0)
    env = GaitNetVecEnv(EnvConfig(num_envs=2, seed=3, overlap_min_speed=min_speed),
                        CostMapModel())
    obs = env.reset()
    act = np.zeros((2, 2), dtype=np.float32)
    act[:, 0] = (~obs.noaction).int().argmax(1).numpy()  # the first step candidate: a lift
    act[:, 1] = 0.25  # s, still in swing at the next decision
    obs = env.step(act).obs
    assert env.groups[0].eng.ctrl.in_swing.any(axis=1).all()
    # Every command is below 1 m/s: with the rule no second leg may lift; without it the
    # three stance legs keep their candidates.
    assert bool(obs.noaction.all()) == (min_speed > 0.0)
    env.close()


def test_worker_processes_give_the_same_numbers_as_one_process() -> None:
    torch.manual_seed(0)
    costmap = CostMapModel()
    model = GaitNetActorCritic(GaitNetConfig())
    results = []
    for workers in (1, 2):
        env = GaitNetVecEnv(EnvConfig(num_envs=2, seed=5, workers=workers), costmap)
        obs = env.reset()
        gen = torch.Generator().manual_seed(1)
        rewards = []
        for _ in range(3):
            with torch.no_grad():
                act = model.act(obs, generator=gen).action
            st = env.step(act.numpy())
            rewards.append(st.reward)
            obs = st.obs
        results.append((np.stack(rewards), obs.xg.numpy().copy()))
        env.close()
    # Same robots, seeds and order; only last-digit float differences between processes.
    np.testing.assert_allclose(results[0][0], results[1][0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(results[0][1], results[1][1], rtol=1e-6, atol=1e-6)


def test_warm_start_restores_the_simulated_warm_up() -> None:
    from gaitnet_training.env import RobotGroup, _raw_obs

    obs = []
    for warm in (True, False):
        group = RobotGroup(EnvConfig(warm_start=warm, seed=11), [0], levels=[2])
        group.reset()
        sim, robot = group.eng.sims[0], group.robots[0]
        first_tick = sim.tick
        group.reset()  # warm: restored; cold: simulated again
        assert group.eng.ctrl.mode_of(0).value == 'WALK' and sim.tick == first_tick
        assert sim.terrain_cfg.level == 2
        assert (robot.warm is not None) == warm
        obs.append(_raw_obs([robot.raw()]))
    # Equal up to the OSQP warm start the cold warm-up inherits from the first episode.
    np.testing.assert_allclose(obs[0].xg, obs[1].xg, atol=1e-3)
    np.testing.assert_array_equal(obs[0].valid, obs[1].valid)
    np.testing.assert_array_equal(obs[0].xc[:, 15:], obs[1].xc[:, 15:])  # same command
