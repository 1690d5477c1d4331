"""Failed MPC solves escalate hold -> damping: the first failure of a streak holds the stance
forces in force (the stance feet unchanged) and is counted ('hold_mpc'), or, with the stance
feet changed, takes the static weight split ('static_split_mpc'); `mpc_failure_limit`
failures in a row damp the robot; a success ends the streak."""

from __future__ import annotations

import dataclasses

from control_harness import walk
from gaitnet_control import batch_controller
from gaitnet_control.controller import Controller, ControllerConfig, Mode
from gaitnet_control.mpc import GRAVITY
import numpy as np


def _failing(solve_many):
    """solve_many whose results are failures with the static weight split, as the MPC's."""
    def solve(mpcs, problems):
        out = []
        for mpc, problem, r in zip(mpcs, problems, solve_many(mpcs, problems), strict=True):
            contact = np.asarray(problem.contact, dtype=np.float64)
            static = np.zeros_like(r.forces)
            static[..., 2] = (mpc.mass * GRAVITY
                              / np.maximum(contact.sum(axis=1, keepdims=True), 1) * contact)
            out.append(dataclasses.replace(r, forces=static, solved=False,
                                           status='forced failure'))
        return out
    return solve


def _step_until_solves(ctrl, sim, state, n: int):
    """Step until n more MPC solves have been taken (or the robot damps)."""
    target = ctrl.status().mpc_solves + n
    for _ in range(ctrl.cfg.mpc_period_ticks * (n + 2)):
        sim.step(ctrl.step(state))
        state = sim.state()
        if ctrl.status().mpc_solves >= target or ctrl.mode is Mode.DAMPING:
            break
    return state


def test_a_failed_solve_holds_the_forces_then_failures_damp(monkeypatch) -> None:
    ctrl = Controller(ControllerConfig(mpc_failure_limit=3))
    sim, state = walk(ctrl)  # standing in WALK: the four feet in stance, no steps
    good = ctrl.batch.forces[0].copy()
    assert np.all(good[:, 2] > 0)
    real = batch_controller.solve_many
    monkeypatch.setattr(batch_controller, 'solve_many', _failing(real))
    state = _step_until_solves(ctrl, sim, state, 1)
    status = ctrl.status()
    assert ctrl.mode is Mode.WALK and ctrl.batch.mpc_fail_streak[0] == 1
    assert status.event_causes.get('hold_mpc') == 1
    # held: the last good solve's forces, not the failure's static split
    np.testing.assert_array_equal(ctrl.batch.forces[0], good)
    static = ctrl.batch.mpcs[0].mass * GRAVITY / 4
    assert not np.allclose(good[:, 2], static)
    state = _step_until_solves(ctrl, sim, state, 1)
    np.testing.assert_array_equal(ctrl.batch.forces[0], good)  # still held, one event
    assert ctrl.status().event_causes.get('hold_mpc') == 1
    state = _step_until_solves(ctrl, sim, state, 1)
    assert ctrl.mode is Mode.DAMPING  # the third in a row
    assert ctrl.status().event_causes.get('damp_mpc') == 1


def test_a_success_ends_the_hold_and_a_new_streak_counts_again(monkeypatch) -> None:
    ctrl = Controller(ControllerConfig(mpc_failure_limit=3))
    sim, state = walk(ctrl)
    real = batch_controller.solve_many
    monkeypatch.setattr(batch_controller, 'solve_many', _failing(real))
    state = _step_until_solves(ctrl, sim, state, 2)
    monkeypatch.setattr(batch_controller, 'solve_many', real)
    state = _step_until_solves(ctrl, sim, state, 1)
    assert ctrl.batch.mpc_fail_streak[0] == 0 and ctrl.mode is Mode.WALK
    monkeypatch.setattr(batch_controller, 'solve_many', _failing(real))
    state = _step_until_solves(ctrl, sim, state, 1)
    assert ctrl.status().event_causes.get('hold_mpc') == 2
    assert ctrl.mode is Mode.WALK


def test_changed_stance_feet_take_the_static_split(monkeypatch) -> None:
    ctrl = Controller(ControllerConfig(mpc_failure_limit=0))
    sim, state = walk(ctrl)
    ctrl.batch.forces[0, 1] = 0.0  # forces solved for a stance without foot 1
    real = batch_controller.solve_many
    monkeypatch.setattr(batch_controller, 'solve_many', _failing(real))
    _step_until_solves(ctrl, sim, state, 1)
    static = ctrl.batch.mpcs[0].mass * GRAVITY / 4
    np.testing.assert_allclose(ctrl.batch.forces[0][:, 2], static)
    causes = ctrl.status().event_causes
    assert 'hold_mpc' not in causes  # nothing was held
    assert causes.get('static_split_mpc') == 1
