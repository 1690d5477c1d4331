"""x_c / x_g construction on a hand-made RobotState (thesis eq. 3.1, 3.2)."""

from __future__ import annotations

from gaitnet_common.constants import XC_DIM, XG_DIM
from gaitnet_common.types import RobotState
from gaitnet_planner.observations import build_xc, build_xc_batch, build_xg, build_xg_batch
import numpy as np


def hand_state() -> RobotState:
    s = RobotState()
    s.base_pos = np.array([5.0, -2.0, 0.31])
    s.base_lin_vel = np.array([0.1, -0.2, 0.03])
    s.base_ang_vel = np.array([0.4, 0.5, -0.6])
    s.gravity_base = np.array([0.1, 0.0, -0.99])
    s.foot_pos_base = np.array([[0.19, 0.13, -0.30], [0.18, -0.12, -0.31],
                                [-0.17, 0.11, -0.29], [-0.16, -0.14, -0.28]])
    s.foot_contact = np.array([True, False, True, True])
    return s


U = np.array([0.15, -0.05, 0.2])
XC_EXPECTED = np.array([0.19, 0.13, 0.18, -0.12, -0.17, 0.11, -0.16, -0.14,
                        0.31,
                        0.1, -0.2, 0.03,
                        0.4, 0.5, -0.6,
                        0.15, -0.05, 0.2], dtype=np.float32)


def test_xc_layout_and_dtype() -> None:
    xc = build_xc(hand_state(), U)
    assert xc.shape == (XC_DIM,)
    assert xc.dtype == np.float32
    np.testing.assert_array_equal(xc, XC_EXPECTED)


def test_xg_extends_xc_with_gravity_and_contacts() -> None:
    xg = build_xg(hand_state(), U)
    assert xg.shape == (XG_DIM,)
    np.testing.assert_array_equal(xg[:XC_DIM], XC_EXPECTED)
    np.testing.assert_array_equal(xg[18:21], np.array([0.1, 0.0, -0.99], np.float32))
    np.testing.assert_array_equal(xg[21:], [1.0, 0.0, 1.0, 1.0])


def test_batch_matches_single_and_broadcasts_command() -> None:
    a, b = hand_state(), RobotState()
    b.base_pos[2] = 0.28
    xs = build_xc_batch([a, b], U)
    np.testing.assert_array_equal(xs[0], build_xc(a, U))
    np.testing.assert_array_equal(xs[1], build_xc(b, U))
    us = np.array([U, -U])
    xg = build_xg_batch([a, b], us)
    np.testing.assert_array_equal(xg[1], build_xg(b, -U))
    assert xg.shape == (2, XG_DIM)
