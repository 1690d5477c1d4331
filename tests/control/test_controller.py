"""Controller modes, action validation through the public API, safety, and closed loops."""

from __future__ import annotations

import dataclasses

from control_harness import make_sim, run_closed_loop
from gaitnet_common.constants import FOOT_RADIUS, NUM_JOINTS
from gaitnet_common.types import FootstepAction, RobotState
from gaitnet_control.controller import Controller, ControllerConfig, Mode
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner
import numpy as np
import pytest


def _walking_controller(**overrides: float) -> tuple[Controller, object, RobotState]:
    """A controller (ControllerConfig(**overrides)) that has stood up on the sim and walks."""
    sim = make_sim()
    ctrl = Controller(ControllerConfig(**overrides))
    state = sim.reset(0)
    for _ in range(1200):
        sim.step(ctrl.step(state))
        state = sim.state()
    assert ctrl.mode is Mode.WALK
    return ctrl, sim, state


@pytest.fixture(scope='module')
def walking() -> tuple[Controller, object, RobotState]:
    """A controller with the default config that has stood up on the sim and is in WALK."""
    return _walking_controller()


def test_config_checks_the_mpc_period() -> None:
    with pytest.raises(ValueError, match='integer'):
        ControllerConfig(mpc_period_ticks=2.5)
    assert ControllerConfig(mpc_period_ticks=20).mpc_dt == pytest.approx(0.02)


def test_actions_are_rejected_outside_walk() -> None:
    ctrl = Controller(ControllerConfig(mpc_prepare_solvers=False))
    ok, why = ctrl.submit_action(FootstepAction(leg=0, duration=0.2))
    assert not ok and 'WALK' in why
    assert ctrl.submit_action(FootstepAction()) == (True, 'no action')
    status = ctrl.status()
    assert (status.accepted, status.rejected) == (0, 1)


def test_fault_actions_are_rejected_and_counted(walking) -> None:
    ctrl, sim, state = walking
    before = ctrl.status()
    assert ctrl.submit_action(FootstepAction(leg=0, dx=0.02, duration=0.25))[0]
    state = _steps(ctrl, sim, state, 5)
    ok, why = ctrl.submit_action(FootstepAction(leg=0, duration=0.2))
    assert not ok and 'already in swing' in why
    assert ctrl.submit_action(FootstepAction(leg=3, duration=0.25))[0]
    ok, why = ctrl.submit_action(FootstepAction(leg=1, duration=0.2))
    assert not ok and 'legs already in swing' in why
    ok, why = ctrl.submit_action(FootstepAction(leg=1, dx=float('nan'), duration=0.2))
    assert not ok and 'finite' in why
    ok, why = ctrl.submit_action(FootstepAction(leg=1, duration=0.35))
    assert not ok and 'duration' in why
    status = ctrl.status()
    assert status.accepted - before.accepted == 2
    assert status.rejected - before.rejected == 4
    assert 'duration' in status.last_reject_reason
    assert list(status.in_swing) == [True, False, False, False]  # RR starts at the next step
    state = _steps(ctrl, sim, state, 1)
    assert list(ctrl.status().in_swing) == [True, False, False, True]
    state = _steps(ctrl, sim, state, 400)
    assert ctrl.mode is Mode.WALK and not ctrl.status().in_swing.any()
    assert abs(state.base_pos[2] - 0.28) < 0.02


def _steps(ctrl: Controller, sim: object, state: RobotState, n: int,
           age: float = 0.0) -> RobotState:
    for _ in range(n):
        cmd = ctrl.step(state, age)
        assert cmd.validate() is None
        assert np.all(np.abs(cmd.tau) <= ctrl.torque_limit + 1e-9)
        sim.step(cmd)
        state = sim.state()
    return state


def test_stale_state_damps_then_stands_again() -> None:
    sim = make_sim()
    ctrl = Controller()
    state = _steps(ctrl, sim, sim.reset(0), 1200)
    assert ctrl.mode is Mode.WALK
    cmd = ctrl.step(state, state_age=0.3)  # past stale_timeout (0.25 s)
    assert ctrl.mode is Mode.DAMPING and 'stale' in ctrl.mode_reason
    assert np.all(cmd.tau == 0.0) and np.all(cmd.kp == 0.0) and np.all(cmd.kd > 0.0)
    state = _steps(ctrl, sim, state, 100, age=0.3)
    assert ctrl.mode is Mode.DAMPING
    ctrl.step(state, state_age=0.0)
    assert ctrl.mode is Mode.STANDUP
    state = _steps(ctrl, sim, state, 1500)
    assert ctrl.mode is Mode.WALK
    assert abs(state.base_pos[2] - 0.28) < 0.01


def test_nan_state_is_rejected_and_safe() -> None:
    ctrl = Controller(ControllerConfig(mpc_prepare_solvers=False))
    state = RobotState()
    state.q[:] = 0.5
    state.base_ang_vel[1] = float('nan')
    cmd = ctrl.step(state)
    assert ctrl.mode is Mode.DAMPING and 'NaN' in ctrl.mode_reason
    assert cmd.validate() is None and np.all(cmd.tau == 0.0)
    assert ctrl.notify_stale(0.2).kd.shape == (NUM_JOINTS,)
    assert not ctrl.set_command(np.array([np.nan, 0.0, 0.0]))


def test_tilt_latches_damping_until_reset() -> None:
    ctrl = Controller(ControllerConfig(mpc_prepare_solvers=False))
    state = RobotState()
    state.base_pos[2] = 0.28
    state.base_quat = np.array([np.cos(0.5), np.sin(0.5), 0.0, 0.0])  # roll 1 rad
    ctrl.step(state)
    assert ctrl.mode is Mode.DAMPING and ctrl.mode_reason.startswith('tilt')
    state.base_quat = np.array([1.0, 0.0, 0.0, 0.0])
    ctrl.step(state)
    assert ctrl.mode is Mode.DAMPING
    ctrl.reset()
    ctrl.step(state)
    assert ctrl.mode is Mode.STANDUP


def test_standing_closed_loop_carries_the_weight() -> None:
    sim = make_sim()
    ctrl = Controller()
    log = run_closed_loop(sim, ctrl, 3.0)
    t = np.array(log.times)
    late = t > 1.5
    pos = np.array(log.base_pos)[late]
    weight = ctrl.kin.rigid_body.mass * 9.81
    assert np.mean(np.array(log.contact_fz)[late]) == pytest.approx(weight, rel=0.03)
    assert np.all(np.abs(pos[:, 2] - ctrl.cfg.body_height) < 0.01)
    assert np.ptp(pos[:, 0]) < 0.02 and np.ptp(pos[:, 1]) < 0.02


def test_crawl_closed_loop_walks_forward() -> None:
    sim = make_sim()
    ctrl = Controller()
    planner = ScriptedPlanner(ScriptedConfig(pattern='crawl', swing_duration=0.24))
    log = run_closed_loop(sim, ctrl, 4.0, u=np.array([0.1, 0.0, 0.0]), planner=planner)
    assert not log.terminated
    t, pos = np.array(log.times), np.array(log.base_pos)
    walk = t > 2.0
    speed = np.polyfit(t[walk], pos[walk, 0], 1)[0]
    assert speed == pytest.approx(0.1, rel=0.2)
    status = ctrl.status()
    assert status.touchdowns >= 8 and status.rejected == 0
    assert status.landing_error_median < 0.01


def test_instances_are_independent() -> None:
    a = Controller(ControllerConfig(mpc_prepare_solvers=False))
    b = Controller(ControllerConfig(mpc_prepare_solvers=False))
    a.set_command(np.array([0.2, 0.0, 0.0]))
    a.submit_action(FootstepAction(leg=0))
    assert np.all(b._u == 0.0) and b.status().rejected == 0


def test_stance_hold_pulls_a_stance_foot_back_to_its_touchdown_spot() -> None:
    kp, kd = 400.0, 0.0
    ctrl, sim, state = _walking_controller(stance_hold_kp=kp, stance_hold_kd=kd)
    # Standing still: every foot is at its hold spot, so the hold adds (almost) nothing.
    assert np.allclose(ctrl._hold[:, :2], ctrl.kin.foot_pos[:, :2], atol=2e-3)
    solves = ctrl.mpc_solves
    while ctrl.mpc_solves == solves:  # right after a solve: the next two ticks reuse it
        sim.step(ctrl.step(state))
        state = sim.state()
    solves = ctrl.mpc_solves
    before = ctrl.step(state).tau.copy()
    ctrl._hold[0, 0] += 0.05  # FL's spot 5 cm ahead of the foot
    after = ctrl.step(state).tau
    assert ctrl.mpc_solves == solves, 'the same MPC forces in both ticks'
    expected = ctrl.kin.leg_jac[0].T @ np.array([kp * 0.05, 0.0, 0.0])
    assert after[:3] - before[:3] == pytest.approx(expected, abs=1e-6)
    assert after[3:] == pytest.approx(before[3:], abs=1e-9)


def test_crawl_with_the_stance_hold_walks_as_without() -> None:
    sim = make_sim()
    ctrl = Controller(ControllerConfig(stance_hold_kp=400.0, stance_hold_kd=20.0))
    planner = ScriptedPlanner(ScriptedConfig(pattern='crawl', swing_duration=0.24))
    log = run_closed_loop(sim, ctrl, 4.0, u=np.array([0.1, 0.0, 0.0]), planner=planner)
    assert not log.terminated
    t, pos = np.array(log.times), np.array(log.base_pos)
    walk = t > 2.0
    assert np.polyfit(t[walk], pos[walk, 0], 1)[0] == pytest.approx(0.1, rel=0.2)
    status = ctrl.status()
    assert status.touchdowns >= 8 and status.landing_error_median < 0.01


def _without_contact(state: RobotState, legs: list[int]) -> RobotState:
    contact = np.array(state.foot_contact, dtype=bool)
    contact[legs] = False
    return dataclasses.replace(state, foot_contact=contact)


def test_replan_drops_a_foot_without_contact_from_the_mpc_after_contact_loss_time() -> None:
    ctrl, sim, state = _walking_controller(contact_loss_time=0.02, contact_loss_replan=True)
    weight = ctrl.kin.rigid_body.mass * 9.81
    assert ctrl._forces[0, 2] > 0.1 * weight
    for _ in range(19):  # 19 ms without FL's contact: still planned for
        sim.step(ctrl.step(_without_contact(state, [0])))
        state = sim.state()
    assert not ctrl._unloaded.any() and ctrl._forces[0, 2] > 0.1 * weight
    solves = ctrl.mpc_solves
    cmd = ctrl.step(_without_contact(state, [0]))  # the 20th: unloaded, the MPC re-plans
    assert ctrl._unloaded.tolist() == [True, False, False, False]
    assert ctrl.mpc_solves == solves + 1
    assert np.allclose(ctrl._forces[0], 0.0)
    assert ctrl._forces[1:, 2].sum() == pytest.approx(weight, rel=0.15)
    # FL is held at its spot (swing gains plus gravity), not pushed by an MPC force.
    assert np.abs(cmd.tau[:3]).max() < 5.0
    sim.step(cmd)
    state = sim.state()
    assert state.foot_contact[0], 'the sim foot still touches: only the reading was removed'
    ctrl.step(state)  # contact again: back in the MPC at once
    assert not ctrl._unloaded.any() and ctrl._forces[0, 2] > 0.1 * weight


def test_replan_keeps_min_stance_legs_in_the_mpc() -> None:
    ctrl, sim, state = _walking_controller(contact_loss_time=0.02, contact_loss_replan=True)
    for _ in range(25):
        sim.step(ctrl.step(_without_contact(state, [0, 1, 2, 3])))
        state = sim.state()
    assert np.count_nonzero(~ctrl._unloaded) == ctrl.cfg.min_stance_legs


def test_without_replan_an_unloaded_foot_stays_in_the_mpc() -> None:
    for cfg in ({'contact_loss_time': 0.0}, {'contact_loss_time': 0.02}):  # off; gate only
        ctrl, sim, state = _walking_controller(**cfg)
        for _ in range(40):
            sim.step(ctrl.step(_without_contact(state, [0])))
            state = sim.state()
        assert ctrl._unloaded[0] == (cfg['contact_loss_time'] > 0.0)
        assert ctrl._forces[0, 2] > 0.0


def test_an_unloaded_foot_reaches_down_to_the_ground_but_not_into_a_void() -> None:
    ctrl = Controller(ControllerConfig(mpc_prepare_solvers=False, contact_reach=0.01,
                                       contact_reach_max=0.05))
    ctrl._hold[0] = (0.2, 0.1, FOOT_RADIUS + 0.02)  # a swing that ended 2 cm above the ground
    ctrl.set_height_function(lambda x, y: 0.0)
    assert ctrl._reach_target(0) == pytest.approx([0.2, 0.1, FOOT_RADIUS - 0.01])
    ctrl.set_height_function(lambda x, y: -0.5)  # a hole under the spot: stay at the spot
    assert ctrl._reach_target(0) == pytest.approx([0.2, 0.1, FOOT_RADIUS + 0.02])


def test_a_lift_off_must_leave_three_loaded_feet_or_a_diagonal() -> None:
    ctrl, sim, state = _walking_controller(contact_loss_time=0.02)
    for _ in range(20):  # FL reads no contact: unloaded
        sim.step(ctrl.step(_without_contact(state, [0])))
        state = sim.state()
    assert ctrl._unloaded.tolist() == [True, False, False, False]
    ok, why = ctrl.submit_action(FootstepAction(leg=2, duration=0.25))  # leaves FR, RR
    assert not ok and 'would leave only FR, RR loaded (unloaded: FL)' in why
    assert ctrl.submit_action(FootstepAction(leg=3, duration=0.25))[0]  # leaves FR, RL
    assert ctrl.submit_action(FootstepAction(leg=0, duration=0.25))[0]  # FL itself may step
    # Off, the schedule's rules alone: RL may lift beside a swinging FL (leaving FR, RR).
    ctrl, sim, state = _walking_controller(contact_loss_time=0.0)
    assert ctrl.submit_action(FootstepAction(leg=0, duration=0.25))[0]
    state = _steps(ctrl, sim, state, 1)
    assert ctrl.submit_action(FootstepAction(leg=2, duration=0.25))[0]
