"""Go1Sim's command timeout: a held command expires into joint damping after
`command_timeout` s of sim time without a new valid command, within one tick."""

from __future__ import annotations

from gaitnet_common.constants import NUM_JOINTS, STAND_JOINT_POS
from gaitnet_common.types import JointCommand
from gaitnet_sim.sim import Go1Sim, SimConfig
import numpy as np
import pytest


def push_command() -> JointCommand:
    """A stand command with a feed-forward torque (what a dead controller leaves on)."""
    return JointCommand(q=np.array(STAND_JOINT_POS), kp=np.full(NUM_JOINTS, 40.0),
                        kd=np.full(NUM_JOINTS, 1.0), tau=np.full(NUM_JOINTS, 3.0))


def is_damping(sim: Go1Sim) -> bool:
    """The torque of the last step was -default_kd * qd exactly (no kp, no feed-forward)."""
    # The step applied tau from the joint velocity before it; mj_step2 then advanced qvel,
    # so compare with the PD law's inputs: kp = 0, offset = 0.
    return bool(np.all(sim._kp == 0.0) and np.all(sim._offset == 0.0)
                and np.all(sim._kd == sim.cfg.default_kd))


@pytest.mark.parametrize('timeout', [0.1, 0.025])
def test_held_command_expires_into_damping_within_one_tick(timeout: float) -> None:
    sim = Go1Sim(SimConfig(command_timeout=timeout))
    for _ in range(20):
        sim.step(push_command())
    n = round(timeout / sim.cfg.physics_dt)
    applied = []
    for _ in range(n + 5):
        sim.step(None)
        applied.append(not is_damping(sim))
    # The command was in force for exactly `timeout` s (ticks last .. last + n - 1).
    held = sum(applied) + 1  # + the step that accepted it
    assert held == n, (held, n)
    assert applied[:n - 1] == [True] * (n - 1) and not any(applied[n - 1:])
    assert sim.command_timed_out and sim.command_timeouts == 1
    # The torque now is pure damping: -kd * qd, no feed-forward.
    qd = sim.state().qd
    sim.step(None)
    np.testing.assert_allclose(sim.state().tau, -sim.cfg.default_kd * qd, atol=1e-12)
    assert sim.command_timeouts == 1, 'one event, counted once'


def test_invalid_commands_do_not_refresh_the_timeout() -> None:
    sim = Go1Sim(SimConfig(command_timeout=0.05))
    sim.step(push_command())
    bad = JointCommand(tau=np.full(NUM_JOINTS, np.nan))
    for _ in range(60):
        sim.step(bad)
    assert sim.command_timed_out and sim.rejected_commands == 60


def test_a_new_command_ends_the_timeout_and_a_second_event_counts() -> None:
    sim = Go1Sim(SimConfig(command_timeout=0.01))
    sim.step(push_command())
    for _ in range(12):
        sim.step(None)
    assert sim.command_timed_out
    sim.step(push_command())
    assert not sim.command_timed_out and not is_damping(sim)
    for _ in range(12):
        sim.step(None)
    assert sim.command_timeouts == 2


def test_steady_commands_never_time_out_and_zero_disables() -> None:
    sim = Go1Sim(SimConfig(command_timeout=0.01))
    for _ in range(200):
        sim.step(push_command())
    assert sim.command_timeouts == 0
    off = Go1Sim(SimConfig(command_timeout=0.0))
    off.step(push_command())
    for _ in range(500):
        off.step(None)
    assert off.command_timeouts == 0 and not is_damping(off)


def test_snapshot_restores_the_timeout_state() -> None:
    sim = Go1Sim(SimConfig(command_timeout=0.01))
    sim.step(push_command())
    for _ in range(5):
        sim.step(None)
    snap = sim.snapshot()
    for _ in range(10):
        sim.step(None)
    assert sim.command_timed_out
    sim.restore(snap)
    assert not sim.command_timed_out
    for _ in range(4):
        sim.step(None)
    assert not sim.command_timed_out
    sim.step(None)
    assert sim.command_timed_out


def test_the_timeout_counts_from_the_state_the_command_answers() -> None:
    sim = Go1Sim(SimConfig(command_timeout=0.02))
    for _ in range(5):
        sim.step(push_command())
    sim.step(push_command(), age=15)  # delivered 15 ticks after its state
    assert sim.command_tick == sim.tick - 1 - 15
    held = 1  # steps that applied it
    while True:
        sim.step(None)
        if is_damping(sim):
            break
        held += 1
    assert held == 20 - 15 and sim.command_timeouts == 1
    # A command answering a state older than the timeout is not applied, and counted.
    sim.step(push_command(), age=20)
    assert is_damping(sim) and sim.stale_commands == 1 and sim.command_timeouts == 1
    sim.step(push_command(), age=0)
    assert not is_damping(sim) and not sim.command_timed_out


@pytest.mark.parametrize('value', [-0.1, float('nan'), float('inf')])
def test_bad_timeout_is_refused(value: float) -> None:
    with pytest.raises(ValueError, match='command_timeout'):
        SimConfig(command_timeout=value).validate()
