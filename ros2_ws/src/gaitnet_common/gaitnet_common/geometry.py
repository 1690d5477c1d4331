"""Rotations, nominal feet and static support: plain numpy geometry shared by every core.

Quaternions are (w, x, y, z); `quat_to_mat` rotates base-frame vectors into the world.
Yaw-aligned base frame: the base frame rotated by the base yaw only (roll and pitch removed);
footstep offsets (dx, dy) and cost maps live in it, relative to constants.NOMINAL_FOOT_XY.
`heightmap_cells` finds the height-map cells under world points.
"""

from __future__ import annotations

import math

import numpy as np

from gaitnet_common.constants import NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_common.types import HeightMap


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (base -> world) of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_rpy(rot: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of a rotation matrix, rad."""
    pitch = -math.asin(min(max(float(rot[2, 0]), -1.0), 1.0))
    roll = math.atan2(rot[2, 1], rot[2, 2])
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    return np.array([roll, pitch, yaw])


def yaw_of(quat: np.ndarray) -> float:
    """ZYX yaw of a unit quaternion (w, x, y, z), rad (no normalisation)."""
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_rotation(yaw: float) -> np.ndarray:
    """3x3 rotation about world z by `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def nominal_foot_world(leg: int, base_pos: np.ndarray, yaw: float,
                       offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """World xy of a leg's nominal foot position plus `offset` (dx, dy, yaw-aligned base
    frame, m): where a footstep action (leg, dx, dy) puts the foot."""
    c, s = np.cos(yaw), np.sin(yaw)
    nx, ny = NOMINAL_FOOT_XY[leg][0] + offset[0], NOMINAL_FOOT_XY[leg][1] + offset[1]
    return np.array([base_pos[0] + c * nx - s * ny, base_pos[1] + s * nx + c * ny])


def support_margins(base_xy: np.ndarray, feet_xy: np.ndarray) -> np.ndarray:
    """Static stability of lifting each leg: (4,) signed distances, m.

    Entry l is the distance from base_xy (the base origin's ground projection, a stand-in for
    the centre of mass) to the nearest edge of the triangle of the other three feet
    (feet_xy (4, 2), world): > 0 inside, < 0 outside. The crawl is dynamic (the MPC balances
    with the COM a little outside: median +0.6 cm, 5th percentile -1.3 to -3 cm over the
    liftoffs of surviving episodes here), but the balance losses that end most failed
    episodes start with a liftoff far outside (docs/RESULTS.md, failure census).
    """
    p = np.asarray(base_xy, dtype=float)
    feet = np.asarray(feet_xy, dtype=float)
    out = np.empty(NUM_LEGS)
    for leg in range(NUM_LEGS):
        tri = feet[[i for i in range(NUM_LEGS) if i != leg]]
        a, b, c = tri
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) < 0:
            b, c = c, b  # counter-clockwise, so the inward normal is the left one
        dist = math.inf
        for u, v in ((a, b), (b, c), (c, a)):
            e = v - u
            length = math.hypot(e[0], e[1])
            if length < 1e-9:  # two feet on one spot: no triangle
                dist = -math.inf
                break
            dist = min(dist, (-(p[0] - u[0]) * e[1] + (p[1] - u[1]) * e[0]) / length)
        out[leg] = dist
    return out


def heightmap_cells(hm: HeightMap, x: np.ndarray, y: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest cell of world points (x, y) in every leg's patch of a height map.

    Returns (rows, cols, inside), each of shape (legs,) + x.shape: int64 cell indices (see
    types.HeightMap for the layout) and whether the point lies on that leg's patch (the
    indices are out of range where it does not).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    c, s = math.cos(hm.yaw), math.sin(hm.yaw)
    legs, rows, cols = hm.valid.shape
    per_leg = (legs,) + (1,) * x.ndim
    centers = np.asarray(hm.centers, dtype=float)[:legs]
    dx = x[None] - centers[:, 0].reshape(per_leg)
    dy = y[None] - centers[:, 1].reshape(per_leg)
    r = np.rint((c * dx + s * dy) / hm.resolution + (rows - 1) / 2).astype(np.int64)
    k = np.rint((-s * dx + c * dy) / hm.resolution + (cols - 1) / 2).astype(np.int64)
    inside = (r >= 0) & (r < rows) & (k >= 0) & (k < cols)
    return r, k, inside


__all__ = ['heightmap_cells', 'mat_to_rpy', 'nominal_foot_world', 'quat_to_mat',
           'support_margins', 'yaw_of', 'yaw_rotation']
