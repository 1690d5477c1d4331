"""MPC failures escalate: each failed solve falls back to the static split, and
`mpc_failure_limit` failures in a row damp the robot (latched until a reset)."""

from __future__ import annotations

import dataclasses

from control_harness import walk
from gaitnet_control import batch_controller
from gaitnet_control.controller import Controller, ControllerConfig, Mode
import numpy as np
import pytest


def _failing(solve_many):
    """solve_many whose results all report a failed solve (the static split)."""
    def solve(mpcs, problems):
        return [dataclasses.replace(r, solved=False, status='forced failure')
                for r in solve_many(mpcs, problems)]
    return solve


@pytest.mark.parametrize('limit', [3, 0])
def test_failed_solves_in_a_row_damp_the_robot(monkeypatch, limit: int) -> None:
    ctrl = Controller(ControllerConfig(mpc_failure_limit=limit))
    sim, state = walk(ctrl)
    solves, failures = ctrl.status().mpc_solves, ctrl.status().mpc_failures
    monkeypatch.setattr(batch_controller, 'solve_many', _failing(batch_controller.solve_many))
    period = ctrl.cfg.mpc_period_ticks
    for _ in range(period * 5):  # 5 MPC periods, every solve failing
        cmd = ctrl.step(state)
        sim.step(cmd)
        state = sim.state()
        if ctrl.mode is Mode.DAMPING:
            break
    status = ctrl.status()
    if limit == 0:  # never escalates: still walking on the static split
        assert ctrl.mode is Mode.WALK and status.mpc_failures >= failures + 4
        return
    assert ctrl.mode is Mode.DAMPING and ctrl.mode_reason.startswith('mpc failed 3 solves')
    assert status.mpc_failures == failures + 3 and status.mpc_solves == solves + 3
    assert status.event_causes.get('damp_mpc') == 1
    assert np.all(cmd.tau == 0.0) and np.all(cmd.kd == ctrl.cfg.damping_kd)  # that tick
    monkeypatch.undo()  # the solver works again, but the damping is latched
    for _ in range(50):
        sim.step(ctrl.step(state))
        state = sim.state()
        assert ctrl.mode is Mode.DAMPING
    ctrl.reset()
    assert ctrl.mode is Mode.STANDUP and ctrl.batch.mpc_fail_streak[0] == 0


def test_a_success_ends_the_streak(monkeypatch) -> None:
    ctrl = Controller(ControllerConfig(mpc_failure_limit=3))
    sim, state = walk(ctrl)
    real = batch_controller.solve_many
    calls = {'n': 0}

    def every_other(mpcs, problems):  # fail, succeed, fail, ...: never 3 in a row
        calls['n'] += 1
        return (_failing(real) if calls['n'] % 2 else real)(mpcs, problems)

    monkeypatch.setattr(batch_controller, 'solve_many', every_other)
    for _ in range(ctrl.cfg.mpc_period_ticks * 8):
        sim.step(ctrl.step(state))
        state = sim.state()
    assert ctrl.mode is Mode.WALK and calls['n'] >= 6
    assert ctrl.batch.mpc_fail_streak[0] <= 1


def test_the_limit_is_range_checked() -> None:
    with pytest.raises(ValueError, match='mpc_failure_limit must be an integer >= 0'):
        ControllerConfig(mpc_prepare_solvers=False, mpc_failure_limit=-1)
    with pytest.raises(ValueError, match='mpc_failure_limit must be an integer'):
        ControllerConfig(mpc_prepare_solvers=False, mpc_failure_limit=2.5)
