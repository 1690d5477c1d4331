"""Kinematics from the MJCF: Jacobians vs finite differences, nominal feet, rigid body."""

from __future__ import annotations

from gaitnet_common.constants import NOMINAL_FOOT_XY, STAND_JOINT_POS
from gaitnet_common.geometry import mat_to_rpy, quat_to_mat
from gaitnet_control.kinematics import Kinematics, lift_keeps_support
import numpy as np
import pytest


def _pose(kin: Kinematics, q: np.ndarray, quat: np.ndarray,
          qd: np.ndarray | None = None, v: np.ndarray | None = None,
          w: np.ndarray | None = None) -> None:
    zeros = np.zeros(3)
    kin.update(np.array([0.3, -0.2, 0.28]), quat, q, zeros if v is None else v,
               zeros if w is None else w, np.zeros(12) if qd is None else qd)


def test_leg_jacobians_match_finite_differences() -> None:
    kin = Kinematics()
    rng = np.random.default_rng(0)
    q = np.array(STAND_JOINT_POS) + rng.uniform(-0.3, 0.3, 12)
    quat = np.array([0.98, 0.05, -0.1, 0.15])
    quat /= np.linalg.norm(quat)
    _pose(kin, q, quat)
    jac = kin.leg_jac.copy()
    feet = kin.foot_pos.copy()
    eps = 1e-6
    for j in range(12):
        dq = q.copy()
        dq[j] += eps
        _pose(kin, dq, quat)
        leg, k = divmod(j, 3)
        numeric = (kin.foot_pos[leg] - feet[leg]) / eps
        assert jac[leg][:, k] == pytest.approx(numeric, abs=1e-5)
        others = [i for i in range(4) if i != leg]
        assert np.allclose(kin.foot_pos[others], feet[others], atol=1e-12)


def test_foot_velocity_includes_the_base_motion() -> None:
    kin = Kinematics()
    q = np.array(STAND_JOINT_POS)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    w = np.array([0.0, 0.0, 1.0])
    _pose(kin, q, quat, v=np.array([0.5, 0.0, 0.0]), w=w)
    r = kin.foot_pos - np.array([0.3, -0.2, 0.28])
    expected = np.array([0.5, 0.0, 0.0]) + np.cross(w, r)
    assert kin.foot_vel == pytest.approx(expected, abs=1e-9)


def test_stand_feet_are_below_the_nominal_positions() -> None:
    rb = Kinematics().rigid_body
    assert rb.stand_foot_base[:, :2] == pytest.approx(np.array(NOMINAL_FOOT_XY), abs=1e-3)
    assert rb.mass == pytest.approx(12.74, abs=0.01)
    assert np.all(np.linalg.eigvalsh(rb.inertia_base) > 0)


def test_rotation_helpers() -> None:
    quat = np.array([np.cos(0.35), 0.0, 0.0, np.sin(0.35)])  # yaw 0.7
    assert mat_to_rpy(quat_to_mat(quat)) == pytest.approx([0.0, 0.0, 0.7])


def test_gravity_torques_hold_a_lifted_leg() -> None:
    kin = Kinematics()
    _pose(kin, np.array(STAND_JOINT_POS), np.array([1.0, 0, 0, 0]))
    # Legs hang forward of the knee: thigh and calf torques are non-zero, the hip's small.
    assert np.all(np.abs(kin.leg_gravity[:, 1]) > 0.1)
    assert np.all(np.abs(kin.leg_gravity) < 5.0)


def unsupported_lifts(loaded: np.ndarray) -> list[bool]:
    return [not lift_keeps_support(leg, loaded) for leg in range(4)]


def test_a_lift_must_leave_three_loaded_feet_or_a_loaded_diagonal() -> None:
    four = np.ones(4, dtype=bool)
    assert all(lift_keeps_support(leg, four) for leg in range(4))
    fr_up = np.array([True, False, True, True])  # FR in swing (or without load)
    # FL would leave RL, RR; RR would leave FL, RL; RL leaves the diagonal FL, RR.
    np.testing.assert_array_equal(unsupported_lifts(fr_up), [True, False, False, True])
    assert lift_keeps_support(1, fr_up)  # FR carries nothing: re-stepping it is free
    two = np.array([True, False, False, True])  # the diagonal FL, RR only
    np.testing.assert_array_equal(unsupported_lifts(two), [True, False, False, True])
    assert not np.any(unsupported_lifts(np.zeros(4, dtype=bool)))
