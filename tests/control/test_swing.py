"""Swing trajectory: end points, apex, zero end velocities, velocity = d(position)/dt."""

from __future__ import annotations

from gaitnet_control.swing import SwingGains, swing_force, swing_reference
import numpy as np
import pytest

P0 = np.array([0.1, 0.2, 0.003])
PF = np.array([0.2, 0.15, 0.023])


def test_endpoints_and_apex() -> None:
    pos, vel, _ = swing_reference(P0, PF, 0.06, 0.0, 0.24)
    assert pos == pytest.approx(P0) and vel == pytest.approx(np.zeros(3))
    pos, vel, _ = swing_reference(P0, PF, 0.06, 1.0, 0.24)
    assert pos == pytest.approx(PF) and vel == pytest.approx(np.zeros(3))
    pos, vel, _ = swing_reference(P0, PF, 0.06, 0.5, 0.24)
    assert pos[2] == pytest.approx(PF[2] + 0.06)
    assert vel[2] == pytest.approx(0.0)
    assert pos[:2] == pytest.approx((P0[:2] + PF[:2]) / 2)
    heights = [swing_reference(P0, PF, 0.06, s, 0.24)[0][2] for s in np.linspace(0, 1, 101)]
    assert max(heights) == pytest.approx(PF[2] + 0.06)


def test_velocity_is_the_derivative_of_position() -> None:
    duration, ds = 0.2, 1e-5
    for s in (0.1, 0.3, 0.49, 0.7, 0.95):
        p1 = swing_reference(P0, PF, 0.06, s - ds, duration)[0]
        p2 = swing_reference(P0, PF, 0.06, s + ds, duration)[0]
        vel = swing_reference(P0, PF, 0.06, s, duration)[1]
        assert vel == pytest.approx((p2 - p1) / (2 * ds * duration), rel=1e-4, abs=1e-6)


def test_pd_force() -> None:
    gains = SwingGains(kp=(100.0, 200.0, 300.0), kd=(1.0, 2.0, 3.0))
    f = swing_force(gains, np.array([0.01, 0.01, 0.01]), np.ones(3), np.zeros(3), np.zeros(3))
    assert f == pytest.approx([2.0, 4.0, 6.0])
