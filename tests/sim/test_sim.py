"""Go1Sim invariants: determinism, no NaN, the PD law, command rejection, readout, resets."""

from __future__ import annotations

from dataclasses import replace

from gaitnet_common.constants import NUM_JOINTS, STAND_JOINT_POS
from gaitnet_common.types import JointCommand, JointCommandBatch, RobotStateBatch
from gaitnet_sim.sim import Go1Sim, SimBatch, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np
import pytest

TAU_MAX = 45.43


def strip_cfg(density: float = 0.4, seed: int = 0) -> SimConfig:
    return SimConfig(terrain=TerrainConfig(kind='strip', void_density=density, seed=seed))


def stand_command(kp: float = 60.0, kd: float = 2.0) -> JointCommand:
    return JointCommand(q=np.array(STAND_JOINT_POS), kp=np.full(NUM_JOINTS, kp),
                        kd=np.full(NUM_JOINTS, kd))


def random_torque_run(sim: Go1Sim, seed: int, ticks: int) -> np.ndarray:
    """qpos after every tick under random feed-forward torques (a new command every 10 ms)."""
    rng = np.random.default_rng(seed)
    out = np.empty((ticks, sim.model.nq))
    cmd = None
    for t in range(ticks):
        if t % 10 == 0:
            cmd = JointCommand(tau=rng.uniform(-TAU_MAX, TAU_MAX, NUM_JOINTS),
                               kd=np.full(NUM_JOINTS, 0.5))
        sim.step(cmd)
        out[t] = sim.data.qpos
    return out


def test_same_seed_and_inputs_give_identical_trajectories() -> None:
    a, b = Go1Sim(strip_cfg(seed=4)), Go1Sim(strip_cfg(seed=4))
    qa, qb = random_torque_run(a, 1, 2000), random_torque_run(b, 1, 2000)
    assert np.array_equal(qa, qb)
    # A reset with the same seed reproduces the episode in the same instance too.
    a.reset(seed=4)
    assert np.array_equal(random_torque_run(a, 1, 2000), qa)
    # Other inputs give another trajectory (the test can fail).
    a.reset(seed=4)
    assert not np.array_equal(random_torque_run(a, 2, 2000), qa)


@pytest.mark.parametrize('terrain', [
    TerrainConfig(kind='flat'),
    TerrainConfig(kind='strip', void_density=0.4, seed=2),
    TerrainConfig(kind='curriculum', level=9, seed=3),
])
def test_no_nan_over_10_s_of_random_torques(terrain: TerrainConfig) -> None:
    sim = Go1Sim(SimConfig(terrain=terrain))
    qpos = random_torque_run(sim, 0, 10_000)
    assert np.isfinite(qpos).all()
    assert sim.state().is_finite()
    assert np.isfinite(sim.heightmap().heights).all()
    assert sim.time == pytest.approx(10.0)


def test_safe_default_is_joint_damping() -> None:
    sim = Go1Sim(strip_cfg())
    sim.data.qvel[6:] = np.linspace(-2, 2, NUM_JOINTS)
    sim.forward()
    qd = sim.state().qd
    sim.step()
    assert not sim.has_command
    np.testing.assert_allclose(sim.state().tau, -sim.cfg.default_kd * qd)


def test_pd_law_and_clamp() -> None:
    sim = Go1Sim(strip_cfg())
    rng = np.random.default_rng(0)
    cmd = JointCommand(q=rng.normal(0, 1, 12), qd=rng.normal(0, 1, 12),
                       kp=rng.uniform(0, 50, 12), kd=rng.uniform(0, 3, 12),
                       tau=rng.normal(0, 5, 12))
    cmd.tau[0] = 1e4  # far beyond the actuator limit
    before = sim.state()
    sim.step(cmd)
    expected = (cmd.kp * (cmd.q - before.q) + cmd.kd * (cmd.qd - before.qd) + cmd.tau)
    expected = np.clip(expected, -TAU_MAX, TAU_MAX)
    np.testing.assert_allclose(sim.state().tau, expected, rtol=1e-12, atol=1e-9)
    assert sim.state().tau[0] == TAU_MAX
    np.testing.assert_array_equal(sim.data.ctrl, sim.state().tau)


@pytest.mark.parametrize('bad', [
    JointCommand(q=np.zeros(11)),
    JointCommand(tau=np.full(NUM_JOINTS, np.nan)),
    JointCommand(kp=np.full(NUM_JOINTS, np.inf)),
    JointCommand(kd=-np.ones(NUM_JOINTS)),
])
def test_invalid_command_keeps_the_previous_one(bad: JointCommand) -> None:
    good = stand_command()
    a, b = Go1Sim(strip_cfg()), Go1Sim(strip_cfg())
    for sim in (a, b):
        for _ in range(50):
            sim.step(good)
    a.step(bad)
    b.step(good)
    assert a.rejected_commands == 1 and a.last_rejection
    assert b.rejected_commands == 0
    np.testing.assert_array_equal(a.state().tau, b.state().tau)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


def test_state_readout_matches_mujoco() -> None:
    sim = Go1Sim(strip_cfg())
    for _ in range(300):
        sim.step(stand_command())
    sim.data.qvel[:6] = (0.3, -0.2, 0.1, 0.5, -0.4, 0.2)
    sim.forward()
    s = sim.state()
    m, d = sim.model, sim.data
    rot = d.xmat[m.body('trunk').id].reshape(3, 3)
    feet = np.array([d.site_xpos[m.site(leg).id] for leg in ('FL', 'FR', 'RL', 'RR')])
    np.testing.assert_allclose(s.foot_pos_base, (feet - d.qpos[:3]) @ rot, atol=1e-12)
    np.testing.assert_allclose(s.base_lin_vel, rot.T @ d.qvel[:3], atol=1e-12)
    np.testing.assert_allclose(s.base_ang_vel, d.qvel[3:6])
    np.testing.assert_allclose(s.gravity_base, rot.T @ np.array([0, 0, -1.0]), atol=1e-12)
    assert s.foot_contact.all()  # standing on the platform
    assert s.tick == 300 and s.time == pytest.approx(0.3)
    # Lift the robot: no contacts.
    sim.data.qpos[2] += 0.2
    sim.forward()
    assert not sim.state().foot_contact.any()


def test_state_arrays_are_copies() -> None:
    sim = Go1Sim(strip_cfg())
    s = sim.state()
    s.q[:] = 99.0
    s.base_pos[:] = 99.0
    assert not np.any(sim.data.qpos == 99.0)


def test_reset_rebuilds_only_when_the_terrain_changes() -> None:
    sim = Go1Sim(strip_cfg(seed=1))
    assert sim.builds == 1
    for _ in range(100):
        sim.step(stand_command())
    state = sim.reset()
    assert sim.builds == 1 and sim.tick == 0 and not sim.has_command
    assert state.base_pos[:2].tolist() == [0.5, 0.0]
    solid = sim.terrain.solid.copy()
    sim.reset(seed=2)
    assert sim.builds == 2 and not np.array_equal(solid, sim.terrain.solid)
    sim.reset(terrain=TerrainConfig(kind='curriculum'), level=4)
    assert sim.builds == 3 and sim.terrain.cfg.level == 4
    assert sim.terrain_cfg.kind == 'curriculum'
    sim.step(stand_command())
    assert sim.state().is_finite()


def test_spawn_feet_just_above_the_platform() -> None:
    sim = Go1Sim(strip_cfg())
    feet_z = sim.data.site_xpos[sim.index.foot_sites, 2]
    np.testing.assert_allclose(feet_z.min() - 0.023, sim.cfg.spawn_clearance, atol=1e-9)


def test_robot_stands_under_a_stand_command() -> None:
    sim = Go1Sim(strip_cfg())
    for _ in range(1000):
        sim.step(stand_command())
    s = sim.state()
    assert 0.2 < s.base_pos[2] < 0.3
    assert s.foot_contact.all()
    assert not sim.termination().done


def test_batch_runs_independent_sims() -> None:
    batch = SimBatch.create(3, strip_cfg(), seeds=[0, 1, 2])
    assert len(batch) == 3
    assert not np.array_equal(batch.sims[0].terrain.solid, batch.sims[1].terrain.solid)
    cmds = JointCommandBatch.zeros(3)
    cmds.set_row(0, stand_command())
    cmds.set_row(2, JointCommand(tau=np.full(NUM_JOINTS, 5.0)))
    for _ in range(20):
        batch.step(cmds)
    states = batch.states()
    assert [s.tick for s in states] == [20, 20, 20]
    assert not np.array_equal(states[0].q, states[2].q)
    assert len(batch.heightmaps()) == 3 and len(batch.terminations()) == 3
    batch.reset(seeds=[5], which=[1])
    assert batch.sims[1].tick == 0 and batch.sims[0].tick == 20
    with pytest.raises(ValueError, match='seeds'):
        SimBatch.create(2, strip_cfg(), seeds=[1])


def test_batch_equals_the_sims_one_by_one() -> None:
    """read/step/terminations of a SimBatch give bit-identically what state/step/
    termination of each sim give, including an invalid command (rejected, last held) and
    robots that fall (terminations)."""
    def commands(t: int) -> JointCommandBatch:
        cmds = JointCommandBatch.zeros(3)
        cmds.set_row(0, stand_command())
        cmds.set_row(1, JointCommand(tau=np.full(NUM_JOINTS, 3.0 * np.sin(t / 50))))
        bad = stand_command()
        if t % 7 == 0:
            bad.q[3] = np.nan
        cmds.set_row(2, bad)
        return cmds

    batch = SimBatch.create(3, strip_cfg(density=0.4), seeds=[0, 1, 2])
    alone = [Go1Sim(replace(strip_cfg(density=0.4), terrain=replace(
        strip_cfg(density=0.4).terrain, seed=s))) for s in (0, 1, 2)]
    out = RobotStateBatch.empty(3)
    for t in range(400):
        cmds = commands(t)
        batch.step(cmds)
        for i, sim in enumerate(alone):
            sim.step(cmds.row(i))
        batch.read(out)
        terms = batch.terminations(read=out)
        for i, sim in enumerate(alone):
            s, r = sim.state(), out.row(i)
            for name in ('base_pos', 'base_quat', 'base_lin_vel', 'base_ang_vel',
                         'gravity_base', 'q', 'qd', 'tau', 'foot_pos_base', 'foot_contact'):
                np.testing.assert_array_equal(getattr(r, name), getattr(s, name))
            assert (r.tick, r.time) == (s.tick, s.time)
            assert terms[i] == sim.termination()
    assert batch.sims[2].rejected_commands == alone[2].rejected_commands > 0
    assert any(t.done for t in terms)  # the unpowered robot has fallen


def test_batch_step_with_read_equals_step_then_read() -> None:
    """step(..., read=out) gives what step then read give, for a subset of rows, with an
    invalid command among them, and after a reset that builds a new model (new MjData)."""
    cfg = strip_cfg(density=0.4)
    fused, apart = (SimBatch.create(3, cfg, seeds=[0, 1, 2]) for _ in range(2))
    out_fused, out_apart = RobotStateBatch.empty(3), RobotStateBatch.empty(3)
    rng = np.random.default_rng(0)
    for t in range(300):
        if t == 150:
            for b in (fused, apart):
                b.reset(seeds=[7], which=[1])  # another terrain: a new MjData
        cmds = JointCommandBatch.zeros(3)
        for i in range(3):
            cmd = stand_command()
            cmd.tau[:] = rng.normal(0.0, 2.0, NUM_JOINTS)
            if t % 11 == i:
                cmd.kp[0] = -1.0  # invalid: rejected, the last command held
            cmds.set_row(i, cmd)
        rows = np.array([0, 2]) if t % 3 == 0 else None
        fused.step(cmds, rows, read=out_fused)
        apart.step(cmds, rows)
        apart.read(out_apart, rows)
        for name in ('base_pos', 'base_quat', 'base_lin_vel', 'base_ang_vel', 'gravity_base',
                     'q', 'qd', 'tau', 'foot_pos_base', 'foot_contact', 'tick', 'time'):
            np.testing.assert_array_equal(getattr(out_fused, name), getattr(out_apart, name))
        np.testing.assert_array_equal(fused.termination_codes(read=out_fused),
                                      apart.termination_codes(read=out_apart))
    assert fused.sims[1].builds == 2
    # A read from before a later step is not trusted: the codes are those of the new state.
    fallen = RobotStateBatch.empty(3)
    fused.read(fallen)
    for _ in range(400):
        fused.step(JointCommandBatch.zeros(3))  # unpowered: the robots fall
    np.testing.assert_array_equal(fused.termination_codes(read=fallen),
                                  fused.termination_codes())
    assert (fused.termination_codes() != 0).all()
    assert [s.rejected_commands for s in fused.sims] == [s.rejected_commands
                                                         for s in apart.sims]


def test_bad_sim_config_is_a_clear_value_error() -> None:
    with pytest.raises(ValueError, match='physics_dt'):
        Go1Sim(SimConfig(physics_dt=0.0))
    with pytest.raises(ValueError, match='whole number'):
        Go1Sim(SimConfig(episode_duration=20.0005))
    with pytest.raises(ValueError, match='void_density'):
        Go1Sim(strip_cfg(density=0.65))


def test_foot_velocities_and_joint_accelerations() -> None:
    sim = Go1Sim(strip_cfg())
    sim.data.qpos[2] += 0.3  # in the air
    sim.data.qvel[0:3] = (0.4, -0.1, 0.2)  # pure translation of the whole robot
    sim.forward()
    np.testing.assert_allclose(sim.foot_velocities(), np.tile([0.4, -0.1, 0.2], (4, 1)),
                               atol=1e-12)
    sim.step(JointCommand(tau=np.full(NUM_JOINTS, 5.0)))
    qdd = sim.joint_accelerations()
    assert qdd.shape == (NUM_JOINTS,) and np.abs(qdd).max() > 1.0
    np.testing.assert_allclose(qdd, sim.data.qacc[6:])


def test_snapshot_restore_continues_bit_identically() -> None:
    sim = Go1Sim(strip_cfg(seed=3))
    random_torque_run(sim, 0, 300)
    snap = sim.snapshot()
    first = random_torque_run(sim, 1, 500)
    tau_first = sim.state().tau
    sim.restore(snap)
    assert sim.tick == 300
    again = random_torque_run(sim, 1, 500)
    assert np.array_equal(first, again)
    assert np.array_equal(tau_first, sim.state().tau)
