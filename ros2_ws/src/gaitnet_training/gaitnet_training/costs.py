"""Footstep cost factors and cost-map labels (thesis 3.3.2), pure numpy functions.

A rollout = one footstep (one leg to one cell of its 5x5 grid, 0.2 s swing) plus a short
settle. Per rollout the collector records seven factors, in this order (FACTOR_NAMES):

    running terms, time means over the rollout's control ticks
      lin_vel_z_l2            v_z^2 of the base (base frame), (m/s)^2
      ang_vel_xy_l2           w_x^2 + w_y^2 of the base (base frame), (rad/s)^2
      joint_torques_l2        sum of the 12 applied joint torques squared, (N m)^2
      joint_acc_l2            sum of the 12 joint accelerations squared, (rad/s^2)^2
      control_error           (u_vx - v_x)^2 + (u_vy - v_y)^2 + (u_wz - w_z)^2, yaw-aligned
    terminal terms, at the end of the rollout
      inscribed_circle_radius signed xy distance of the COM to the nearest edge of the support
                              polygon of the feet in contact (> 0 inside), m
      foot_hip_distance       sum over the 4 feet of the xy distance foot <-> point below the
                              leg's thigh joint (the nominal foot, base frame), m

The cost is the weighted sum (WEIGHTS, from the thesis code: 0.8, 0.04, 4e-4, 4e-8, 0.3,
-1.5, 0.7); a failed or unfinished footstep costs +inf. Each leg's 5x5 map is normalised to
[0, 1] on its own (min -> 0, max finite -> 1, inf -> 1).
"""

from __future__ import annotations

import math

import numpy as np

FACTOR_NAMES: tuple[str, ...] = (
    'lin_vel_z_l2', 'ang_vel_xy_l2', 'joint_torques_l2', 'joint_acc_l2', 'control_error',
    'inscribed_circle_radius', 'foot_hip_distance',
)
NUM_FACTORS = len(FACTOR_NAMES)
WEIGHTS: np.ndarray = np.array([0.8, 0.04, 4e-4, 4e-8, 0.3, -1.5, 0.7])


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of the 2-D cross product a x b (broadcast over leading axes)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (N, 2) points, (M, 2)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float)})
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and cross2(np.subtract(out[-1], out[-2]),
                                           np.subtract(p, out[-2])) <= 1e-12:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point p to the segment a-b (2-D)."""
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom <= 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def inscribed_circle_radius(com_xy: np.ndarray, feet_xy: np.ndarray) -> float:
    """Signed distance of the COM to the nearest edge of the support polygon, m.

    feet_xy (N, 2): the stance (contact) feet. Positive inside the convex hull, negative
    outside (minus the distance to the hull). With 2 feet the polygon is a segment and with
    1 a point: the result is minus the distance to it; with none it is -inf.
    """
    p = np.asarray(com_xy, dtype=float)[:2]
    hull = convex_hull(np.asarray(feet_xy, dtype=float).reshape(-1, 2))
    if len(hull) == 0:
        return -math.inf
    if len(hull) == 1:
        return -float(np.linalg.norm(p - hull[0]))
    if len(hull) == 2:
        return -segment_distance(p, hull[0], hull[1])
    edges = [(hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull))]
    dist = min(segment_distance(p, a, b) for a, b in edges)
    inside = all(cross2(b - a, p - a) >= 0.0 for a, b in edges)
    return dist if inside else -dist


def foot_hip_distance(feet_xy_base: np.ndarray, nominal_xy: np.ndarray) -> float:
    """Sum over the feet of the xy distance to the point below the thigh joint, m."""
    d = np.asarray(feet_xy_base, dtype=float)[:, :2] - np.asarray(nominal_xy, dtype=float)
    return float(np.linalg.norm(d, axis=1).sum())


def combine(factors: np.ndarray, failed: np.ndarray | None = None,
            weights: np.ndarray = WEIGHTS) -> np.ndarray:
    """Cost from factors (..., NUM_FACTORS); +inf where failed or a factor is not finite."""
    factors = np.asarray(factors, dtype=float)
    with np.errstate(invalid='ignore'):
        cost = factors @ np.asarray(weights, dtype=float)
    bad = ~np.isfinite(cost)
    if failed is not None:
        bad |= np.asarray(failed, dtype=bool)
    return np.where(bad, math.inf, cost)


def normalize_map(cost: np.ndarray) -> np.ndarray:
    """One leg's cost map to [0, 1]: (c - min) / (max - min) over the finite cells.

    Infinite (failed) cells -> 1.0; all cells failed -> all 1.0; all finite cells equal ->
    those cells 0.0.
    """
    cost = np.asarray(cost, dtype=float)
    finite = np.isfinite(cost)
    out = np.ones_like(cost)
    if not finite.any():
        return out
    lo, hi = cost[finite].min(), cost[finite].max()
    span = hi - lo
    out[finite] = (cost[finite] - lo) / span if span > 0.0 else 0.0
    return out


def normalize_maps(costs: np.ndarray) -> np.ndarray:
    """(4, g, g) raw costs -> (4, g, g) maps, each leg normalised on its own."""
    return np.stack([normalize_map(c) for c in np.asarray(costs, dtype=float)])


def normalize_joint(costs: np.ndarray) -> np.ndarray:
    """(4, g, g) raw costs -> (4, g, g): the four legs' grids as one map, to [0, 1] together.

    A footstep cost map is the four grids (thesis Fig 3.5); normalising them together keeps
    the costs comparable across legs, which the single-leg baseline (lowest cost over all
    legs) and GaitNet's candidate costs rely on. Infinite cells -> 1.0 as in normalize_map.
    """
    costs = np.asarray(costs, dtype=float)
    return normalize_map(costs.reshape(-1)).reshape(costs.shape)
