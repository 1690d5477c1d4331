"""Leg state machine: validity rules, reasons, counters, swing ends and touchdown records."""

from __future__ import annotations

import dataclasses

from gaitnet_common.types import FootstepAction
from gaitnet_control.config import ControllerConfig
from gaitnet_control.legs import LegConfig, LegStateMachine
import numpy as np
import pytest


def leg_config(**changes) -> LegConfig:
    """The controller's leg rules (ControllerConfig's defaults), with `changes`."""
    return dataclasses.replace(ControllerConfig(mpc_prepare_solvers=False).leg_config(),
                               **changes)


def _start(sm: LegStateMachine, leg: int, duration: float = 0.2) -> None:
    sm.start(leg, duration, np.zeros(3), np.array([0.1, 0.0, 0.023]))


@pytest.mark.parametrize('action, fragment', [
    (FootstepAction(leg=4), 'out of range'),
    (FootstepAction(leg=-2), 'out of range'),
    (FootstepAction(leg=0, dx=float('nan')), 'finite'),
    (FootstepAction(leg=0, dy=float('inf')), 'finite'),
    (FootstepAction(leg=0, dx=0.3), 'exceeds'),
    (FootstepAction(leg=0, duration=0.05), 'duration'),
    (FootstepAction(leg=0, duration=0.31), 'duration'),
])
def test_invalid_actions_are_rejected_with_a_reason(action, fragment) -> None:
    sm = LegStateMachine(leg_config())
    reason = sm.check(action, walking=True)
    assert reason is not None and fragment in reason


def test_rules_on_legs_in_swing() -> None:
    sm = LegStateMachine(leg_config())
    assert sm.check(FootstepAction(leg=0), walking=False) == 'controller is not in WALK mode'
    assert sm.check(FootstepAction(leg=0), walking=True) is None
    _start(sm, 0)
    assert 'already in swing' in sm.check(FootstepAction(leg=0), walking=True)
    assert sm.check(FootstepAction(leg=3), walking=True) is None
    _start(sm, 3)
    assert 'legs already in swing' in sm.check(FootstepAction(leg=1), walking=True)
    # Pending (accepted, not yet started) actions count as swinging.
    sm2 = LegStateMachine(leg_config())
    assert 'already in swing' in sm2.check(FootstepAction(leg=2), True, pending=(2,))
    assert 'legs already in swing' in sm2.check(FootstepAction(leg=1), True, pending=(0, 2))


def test_counters_and_last_reason() -> None:
    sm = LegStateMachine(leg_config())
    sm.record(None)
    sm.record('bad')
    sm.record('worse')
    assert (sm.accepted, sm.rejected, sm.last_reject_reason) == (1, 2, 'worse')


def test_swing_ends_on_timer_and_records_touchdown() -> None:
    sm = LegStateMachine(leg_config())
    _start(sm, 1, duration=0.1)
    feet = np.zeros((4, 3))
    feet[1] = [0.105, 0.0, 0.023]
    no_contact = np.zeros(4, dtype=bool)
    for _ in range(99):
        assert sm.advance(0.001, no_contact, feet, 0.0) == []
    assert sm.remaining()[1] == pytest.approx(0.001, abs=1e-9)
    (td,) = sm.advance(0.001, no_contact, feet, 0.1)
    assert td.leg == 1 and not td.early
    assert td.error_xy == pytest.approx(0.005)
    assert not sm.in_swing().any()
    assert sm.landing_errors() == pytest.approx([0.005])


def test_early_contact_ends_swing_only_late_in_the_swing() -> None:
    sm = LegStateMachine(leg_config(early_contact_phase=0.6))
    _start(sm, 2, duration=0.1)
    contact = np.ones(4, dtype=bool)
    feet = np.zeros((4, 3))
    for _ in range(59):  # contact before 60 % of the swing is ignored (e.g. at lift-off)
        assert sm.advance(0.001, contact, feet, 0.0) == []
    (td,) = sm.advance(0.001, contact, feet, 0.06)
    assert td.early
