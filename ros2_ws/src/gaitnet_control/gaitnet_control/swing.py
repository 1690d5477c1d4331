"""Swing-foot trajectory and its Cartesian PD tracking (as MIT's FootSwingTrajectory).

Horizontal motion follows a cubic Bezier from the lift-off point to the target (zero
velocity at both ends); height rises on a cubic Bezier to the apex at phase 0.5 and falls
on another to the target height. Everything is in world coordinates: the target is pinned
in the world when the swing starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SwingGains:
    """Cartesian PD of a swing foot, world frame."""

    kp: tuple[float, float, float]  # N/m along x, y, z (ControllerConfig.swing_kp)
    kd: tuple[float, float, float]  # N*s/m along x, y, z (ControllerConfig.swing_kd)

    def __post_init__(self) -> None:
        self.kp_array = np.asarray(self.kp, dtype=float)
        self.kd_array = np.asarray(self.kd, dtype=float)


def _bezier(s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Bezier blend with zero end slopes: value, d/ds, d2/ds2 at s in [0, 1]."""
    s = np.minimum(np.maximum(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s), 6.0 - 12.0 * s


def swing_reference(p0: np.ndarray, pf: np.ndarray, apex_height: float,
                    phase: np.ndarray | float, duration: np.ndarray | float,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired foot position, velocity and acceleration at `phase` in [0, 1] of the swing.

    The apex is `apex_height` above the higher of the two end points. Works on one swing
    (p0, pf (3,), phase and duration scalars) or a stack (p0, pf (..., 3), phase and duration
    (...)); the results have p0's shape.
    """
    p0 = np.asarray(p0, dtype=float)
    pf = np.asarray(pf, dtype=float)
    phase = np.minimum(np.maximum(np.asarray(phase, dtype=float), 0.0), 1.0)
    duration = np.asarray(duration, dtype=float)
    b, db, ddb = _bezier(phase)
    delta = pf - p0
    pos = p0 + delta * b[..., None]
    vel = delta * (db / duration)[..., None]
    acc = delta * (ddb / duration ** 2)[..., None]
    apex = np.maximum(p0[..., 2], pf[..., 2]) + apex_height
    rising = phase < 0.5
    z_from = np.where(rising, p0[..., 2], apex)
    z_to = np.where(rising, apex, pf[..., 2])
    bz, dbz, ddbz = _bezier(np.where(rising, phase * 2.0, phase * 2.0 - 1.0))
    rise = z_to - z_from
    pos[..., 2] = z_from + rise * bz
    vel[..., 2] = rise * dbz * 2.0 / duration
    acc[..., 2] = rise * ddbz * 4.0 / duration ** 2
    return pos, vel, acc


def swing_force(gains: SwingGains, pos_des: np.ndarray, vel_des: np.ndarray,
                pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Cartesian PD force on the foot (world frame, N); (3,) or stacks (..., 3)."""
    return gains.kp_array * (pos_des - pos) + gains.kd_array * (vel_des - vel)
