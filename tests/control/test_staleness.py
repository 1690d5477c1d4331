"""Staleness that fits a sim: hold first, damp after the timeout, sim time where it is known;
tilt latches at once. And the deferred MPC (solved outside step(), applied later)."""

from __future__ import annotations

import math

from control_harness import make_sim, walk
from gaitnet_common.types import FootstepAction, RobotState
from gaitnet_control.controller import Controller, ControllerConfig, Mode
import numpy as np
import pytest


def _command(ctrl: Controller) -> np.ndarray:
    b = ctrl.batch
    return np.concatenate([b.cmd_q[0], b.cmd_qd[0], b.cmd_kp[0], b.cmd_kd[0], b.cmd_tau[0]])


@pytest.fixture(scope='module')
def walking() -> tuple[Controller, object, RobotState]:
    ctrl = Controller()
    sim, state = walk(ctrl)
    return ctrl, sim, state


def test_defaults_hold_before_they_damp() -> None:
    cfg = ControllerConfig()
    assert cfg.hold_timeout < cfg.stale_timeout <= cfg.stale_wall_timeout
    assert cfg.stale_timeout >= 0.25


@pytest.mark.parametrize('overrides, fragment', [
    ({'hold_timeout': 0.3}, 'hold_timeout < stale_timeout'),
    ({'stale_wall_timeout': 0.1}, 'stale_timeout <= stale_wall_timeout'),
    ({'hold_timeout': 0.0}, 'hold_timeout must be a finite number > 0'),
    ({'stale_timeout': math.nan}, 'stale_timeout'),
    ({'stale_wall_timeout': math.inf}, 'stale_wall_timeout'),
    ({'hold_timeout': '0.1'}, 'hold_timeout'),
    ({'stale_timeout': True}, 'stale_timeout'),
])
def test_timeouts_are_range_checked(overrides: dict, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment.replace('(', r'\(')):
        ControllerConfig(mpc_prepare_solvers=False, **overrides)


def test_a_short_wall_gap_holds_the_last_command(walking) -> None:
    ctrl, sim, state = walking
    before = _command(ctrl)
    tick, forces = ctrl.status().tick, ctrl.batch.forces[0].copy()
    events = ctrl.status().hold_events
    for _ in range(5):  # an old state (0.1 s) is held: same command, nothing advances
        cmd = ctrl.step(state, state_age=0.1)
        assert ctrl.mode is Mode.WALK and ctrl.holding
        assert np.array_equal(_command(ctrl), before)
        assert np.array_equal(cmd.tau, before[-12:])
    assert ctrl.status().tick == tick
    assert np.array_equal(ctrl.batch.forces[0], forces)
    status = ctrl.status()
    assert status.hold_events == events + 1  # one hold, however many ticks it lasted
    assert status.event_causes.get('hold_wall', 0) >= 1
    # The watchdog's path: a gap below stale_timeout holds too.
    assert np.array_equal(ctrl.notify_stale(0.2).tau, before[-12:])
    assert ctrl.mode is Mode.WALK
    sim.step(ctrl.step(state))  # a fresh state ends the hold
    assert not ctrl.holding and ctrl.status().tick == tick + 1
    assert ctrl.status().hold_events == events + 1


def test_the_wall_timeout_damps_without_a_sim_clock() -> None:
    ctrl = Controller()
    sim, state = walk(ctrl)
    cmd = ctrl.notify_stale(0.3)
    assert ctrl.mode is Mode.DAMPING and 'stale' in ctrl.mode_reason
    assert np.all(cmd.tau == 0.0) and np.all(cmd.kd == ctrl.cfg.damping_kd)
    status = ctrl.status()
    assert status.damp_events == 1 and status.event_causes['damp_stale_wall'] == 1
    ctrl.step(state)
    assert ctrl.mode is Mode.STANDUP  # stale damping ends with a fresh state


def test_a_frozen_sim_holds_until_the_wall_limit() -> None:
    ctrl = Controller()
    sim, state = walk(ctrl)
    before = _command(ctrl)
    # 0.5 s of wall time without a state, but the sim has not moved: a frozen world.
    cmd = ctrl.notify_stale(0.5, sim_age=0.0)
    assert ctrl.mode is Mode.WALK and ctrl.holding
    assert np.array_equal(cmd.tau, before[-12:])
    assert ctrl.status().event_causes == {'hold_wall': 1}
    ctrl.step(state, state_age=0.9, sim_age=0.001)  # still held, still one event
    assert ctrl.mode is Mode.WALK and ctrl.status().hold_events == 1
    ctrl.notify_stale(ctrl.cfg.stale_wall_timeout + 0.1, sim_age=0.0)
    assert ctrl.mode is Mode.DAMPING
    assert ctrl.status().event_causes['damp_stale_wall'] == 1


def test_sim_time_decides_where_it_is_known() -> None:
    ctrl = Controller()
    sim, state = walk(ctrl)
    ctrl.notify_stale(0.01, sim_age=0.05)  # the sim moved 50 ms without us: hold
    assert ctrl.mode is Mode.WALK and ctrl.status().event_causes == {'hold_sim': 1}
    ctrl.notify_stale(0.02, sim_age=0.3)  # 0.3 s of sim time: the world moved on
    assert ctrl.mode is Mode.DAMPING and 'sim time' in ctrl.mode_reason
    assert ctrl.status().event_causes['damp_stale_sim'] == 1
    with pytest.raises(ValueError, match='sim_age'):
        ctrl.step(state, sim_age=-0.1)


def test_tilt_latches_damping_at_once_even_while_holding() -> None:
    ctrl = Controller(ControllerConfig(mpc_prepare_solvers=False))
    state = RobotState()
    state.base_pos[2] = 0.28
    state.base_quat = np.array([np.cos(0.5), np.sin(0.5), 0.0, 0.0])  # roll 1 rad
    ctrl.step(state)
    assert ctrl.mode is Mode.DAMPING and ctrl.mode_reason.startswith('tilt')
    assert ctrl.status().event_causes == {'damp_tilt': 1}
    ctrl.step(state, state_age=0.1)  # a hold keeps the damping command
    assert ctrl.mode is Mode.DAMPING
    upright = RobotState()
    upright.base_pos[2] = 0.28
    ctrl.step(upright)
    assert ctrl.mode is Mode.DAMPING and ctrl.mode_reason.startswith('tilt')  # latched
    assert ctrl.status().damp_events == 1


def test_deferred_mpc_walks_with_late_results() -> None:
    """The MPC solved outside step() and applied 3 ticks after its request: the robot stands
    up, enters WALK and steps; a result from before a reset is dropped."""
    ctrl = Controller()
    ctrl.set_mpc_deferred(True)
    sim = make_sim()
    state = sim.reset(0)
    in_flight: list[tuple[int, object, object]] = []
    applied = 0
    first_leg = 0
    for k in range(2500):
        while in_flight and in_flight[0][0] <= k:
            _, req, result = in_flight.pop(0)
            applied += ctrl.apply_mpc_result(req, result)
        if ctrl.mode is Mode.WALK and k % 300 == 0:
            ok, why = ctrl.submit_action(FootstepAction(leg=first_leg, dx=0.02, duration=0.2))
            assert ok, why
            first_leg = (first_leg + 1) % 4
        sim.step(ctrl.step(state))
        state = sim.state()
        req = ctrl.take_mpc_request()
        if req is not None:
            assert ctrl.take_mpc_request() is None  # handed out once
            in_flight.append((k + 3, req, ctrl.solve_request(req)))
    status = ctrl.status()
    assert ctrl.mode is Mode.WALK and status.damp_events == 0
    assert applied == status.mpc_solves > 60 and status.accepted >= 5
    assert abs(state.base_pos[2] - 0.28) < 0.02
    # A request of the old episode does not touch the new one.
    ctrl.step(state)
    while (req := ctrl.take_mpc_request()) is None:
        sim.step(ctrl.step(state))
        state = sim.state()
    result = ctrl.solve_request(req)
    ctrl.reset()
    assert not ctrl.apply_mpc_result(req, result)
    assert ctrl.status().mpc_solves == 0


def _crawl(skip: int, ticks: int = 6000) -> tuple[float, int, list[float]]:
    """Crawl at 0.1 m/s (a leg every 0.3 s of sim time), the controller stepping on every
    `skip`-th state only (the sim holds its command in between, as a realtime node behind
    the sim does): distance walked, touchdowns and their sim times."""
    ctrl = Controller()
    sim = make_sim()
    state = sim.reset(0)
    next_t = x0 = None
    sent = 0
    cmd = None
    for k in range(ticks):
        if k % skip == 0:
            if ctrl.mode is Mode.WALK and next_t is None:
                next_t, x0 = state.time, state.base_pos[0]
                ctrl.set_command(np.array([0.1, 0.0, 0.0]))
            if next_t is not None and state.time >= next_t - 1e-9:
                ok, why = ctrl.submit_action(FootstepAction(leg=(2, 0, 3, 1)[sent % 4],
                                                            dx=0.072, duration=0.24))
                assert ok, why
                sent += 1
                next_t += 0.3
            cmd = ctrl.step(state)
        sim.step(cmd)
        state = sim.state()
    assert ctrl.mode is Mode.WALK
    tds = list(ctrl.batch.touchdowns(0))
    return float(state.base_pos[0] - x0), len(tds), [td.time for td in tds]


def test_skipped_states_keep_the_sim_time_base() -> None:
    """Timers and targets advance by the ticks between the states stepped on, so a
    controller that sees every 4th state walks as one that sees them all."""
    dist_all, n_all, times_all = _crawl(1)
    dist_4, n_4, times_4 = _crawl(4)
    assert dist_all > 0.4
    assert dist_4 == pytest.approx(dist_all, rel=0.05)
    assert n_4 == n_all
    # touchdowns at the same sim times, to the 4 ms the skipping allows
    assert np.max(np.abs(np.array(times_4) - np.array(times_all))) <= 0.004 + 1e-9


def test_a_request_from_before_a_restore_is_dropped() -> None:
    ctrl = Controller()
    sim, state = walk(ctrl)
    snap = ctrl.batch.snapshot(0)
    ctrl.set_mpc_deferred(True)
    while (req := ctrl.take_mpc_request()) is None:
        sim.step(ctrl.step(state))
        state = sim.state()
    result = ctrl.solve_request(req)
    solves = ctrl.status().mpc_solves
    ctrl.batch.restore(0, snap)  # the snapshot's epoch is older than the request's
    assert not ctrl.apply_mpc_result(req, result)
    assert ctrl.status().mpc_solves == snap.arrays['mpc_solves'] <= solves
