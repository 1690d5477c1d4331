"""Network inputs built from the robot state and the command (thesis eq. 3.1 and 3.2).

x_c (18, the cost-map network input) =
    [foot xy in the base frame (8: FL x, FL y, FR x, FR y, RL x, RL y, RR x, RR y),
     base height in the world (1), base linear velocity in the base frame (3),
     base angular velocity in the base frame (3), command u = [vx, vy, wz] (3)]
x_g (25, the GaitNet input) = x_c + [gravity direction in the base frame (3),
     foot contacts as 0/1 (4)]

Foot positions are absolute base-frame positions (not offsets from the nominal feet), as in
the thesis. Everything is float32, the dtype the networks consume.
"""

from __future__ import annotations

from collections.abc import Sequence

from gaitnet_common.constants import NUM_LEGS, XC_DIM, XG_DIM
from gaitnet_common.types import RobotState
import numpy as np

# Slices of x_c / x_g, for normalisation statistics and inspection.
XC_FOOT_XY = slice(0, 8)
XC_BASE_Z = slice(8, 9)
XC_LIN_VEL = slice(9, 12)
XC_ANG_VEL = slice(12, 15)
XC_COMMAND = slice(15, 18)
XG_GRAVITY = slice(18, 21)
XG_CONTACT = slice(21, 25)


def xc_from_arrays(foot_pos_base: np.ndarray, base_z: np.ndarray, lin_vel: np.ndarray,
                   ang_vel: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Batched x_c from stacked arrays of N robots.

    foot_pos_base (N, 4, 3) or (N, 4, 2) m; base_z (N,) world m; lin_vel (N, 3) and
    ang_vel (N, 3) in the base frame; u (N, 3) or (3,) (broadcast). Returns (N, 18) float32.
    """
    feet = np.asarray(foot_pos_base, dtype=np.float64)
    n = feet.shape[0]
    if feet.shape[1:2] != (NUM_LEGS,) or feet.shape[2] < 2:
        raise ValueError(f'foot_pos_base has shape {feet.shape}, expected (N, 4, 3)')
    out = np.empty((n, XC_DIM), dtype=np.float32)
    out[:, XC_FOOT_XY] = feet[:, :, :2].reshape(n, 2 * NUM_LEGS)
    out[:, XC_BASE_Z] = np.asarray(base_z, dtype=np.float64).reshape(n, 1)
    out[:, XC_LIN_VEL] = np.asarray(lin_vel, dtype=np.float64).reshape(n, 3)
    out[:, XC_ANG_VEL] = np.asarray(ang_vel, dtype=np.float64).reshape(n, 3)
    out[:, XC_COMMAND] = np.broadcast_to(np.asarray(u, dtype=np.float64), (n, 3))
    return out


def xg_from_arrays(xc: np.ndarray, gravity_base: np.ndarray,
                   foot_contact: np.ndarray) -> np.ndarray:
    """Batched x_g: x_c (N, 18) + gravity in the base frame (N, 3) + contacts (N, 4)."""
    xc = np.asarray(xc, dtype=np.float32)
    n = xc.shape[0]
    if xc.shape != (n, XC_DIM):
        raise ValueError(f'x_c has shape {xc.shape}, expected (N, {XC_DIM})')
    out = np.empty((n, XG_DIM), dtype=np.float32)
    out[:, :XC_DIM] = xc
    out[:, XG_GRAVITY] = np.asarray(gravity_base, dtype=np.float64).reshape(n, 3)
    out[:, XG_CONTACT] = np.asarray(foot_contact).reshape(n, NUM_LEGS).astype(np.float32)
    return out


def build_xc_batch(states: Sequence[RobotState], u: np.ndarray) -> np.ndarray:
    """x_c for N states; u is (N, 3) or one (3,) command for all. Returns (N, 18)."""
    return xc_from_arrays(
        np.stack([s.foot_pos_base for s in states]),
        np.array([s.base_pos[2] for s in states]),
        np.stack([s.base_lin_vel for s in states]),
        np.stack([s.base_ang_vel for s in states]),
        u,
    )


def build_xg_batch(states: Sequence[RobotState], u: np.ndarray) -> np.ndarray:
    """x_g for N states; u is (N, 3) or one (3,) command for all. Returns (N, 25)."""
    return xg_from_arrays(
        build_xc_batch(states, u),
        np.stack([s.gravity_base for s in states]),
        np.stack([s.foot_contact for s in states]),
    )


def build_xc(state: RobotState, u: np.ndarray) -> np.ndarray:
    """x_c (18,) float32 of one state and command u = [vx, vy, wz]."""
    return build_xc_batch([state], u)[0]


def build_xg(state: RobotState, u: np.ndarray) -> np.ndarray:
    """x_g (25,) float32 of one state and command u = [vx, vy, wz]."""
    return build_xg_batch([state], u)[0]
