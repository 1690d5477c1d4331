"""Cost factors and cost-map normalisation (gaitnet_training/costs.py) on hand-worked cases."""

from __future__ import annotations

import math

from gaitnet_training import costs
import numpy as np
import pytest

SQUARE = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])  # side 0.4


def test_square_centre_is_half_side() -> None:
    assert costs.inscribed_circle_radius(np.zeros(2), SQUARE) == pytest.approx(0.2)


def test_square_point_order_and_interior_points_do_not_matter() -> None:
    pts = np.vstack([SQUARE[[2, 0, 3, 1]], [[0.05, 0.0]]])
    assert costs.inscribed_circle_radius(np.array([0.1, 0.0]), pts) == pytest.approx(0.1)


def test_com_outside_is_negative_distance() -> None:
    assert costs.inscribed_circle_radius(np.array([0.5, 0.0]), SQUARE) == pytest.approx(-0.3)
    # beyond a corner: distance to the corner
    r = costs.inscribed_circle_radius(np.array([0.5, 0.6]), SQUARE)
    assert r == pytest.approx(-math.hypot(0.3, 0.4))


def test_triangle_incircle() -> None:
    # right triangle with legs 3 and 4 (hypotenuse 5): inradius (3 + 4 - 5) / 2 = 1,
    # incentre at (1, 1)
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    assert costs.inscribed_circle_radius(np.array([1.0, 1.0]), tri) == pytest.approx(1.0)
    # a point on an edge has radius 0
    assert costs.inscribed_circle_radius(np.array([2.0, 0.0]), tri) == pytest.approx(0.0)
    # equilateral triangle of side 1 around its centroid: 1 / (2 sqrt 3)
    eq = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3) / 2]])
    r = costs.inscribed_circle_radius(eq.mean(0), eq)
    assert r == pytest.approx(1 / (2 * math.sqrt(3)))


def test_degenerate_support() -> None:
    seg = np.array([[0.0, -0.1], [0.0, 0.1]])
    assert costs.inscribed_circle_radius(np.array([0.03, 0.0]), seg) == pytest.approx(-0.03)
    assert costs.inscribed_circle_radius(np.array([0.3, 0.4]), seg[:1] * 0) \
        == pytest.approx(-0.5)
    assert costs.inscribed_circle_radius(np.zeros(2), np.zeros((0, 2))) == -math.inf


def test_foot_hip_distance() -> None:
    nominal = np.array([[0.2, 0.1], [0.2, -0.1], [-0.2, 0.1], [-0.2, -0.1]])
    feet = nominal.copy()
    assert costs.foot_hip_distance(feet, nominal) == pytest.approx(0.0)
    feet[1] += [0.03, 0.04]
    assert costs.foot_hip_distance(feet, nominal) == pytest.approx(0.05)


def test_combine_weights_and_failure() -> None:
    f = np.zeros((3, costs.NUM_FACTORS))
    f[0, 2] = 100.0  # 100 (N m)^2 torque -> 0.04
    f[1, 5] = 0.1  # 0.1 m inscribed radius -> -0.15 (larger radius = cheaper)
    f[2, 0] = np.nan
    c = costs.combine(f)
    assert c[0] == pytest.approx(0.04)
    assert c[1] == pytest.approx(-0.15)
    assert c[2] == math.inf
    assert costs.combine(f[:1], failed=np.array([True]))[0] == math.inf
    assert costs.WEIGHTS.tolist() == [0.8, 0.04, 4e-4, 4e-8, 0.3, -1.5, 0.7]


def test_normalize_map_range_and_worst_cost() -> None:
    c = np.arange(25, dtype=float).reshape(5, 5) - 3.0
    c[4, 4] = math.inf
    m = costs.normalize_map(c)
    assert m.min() == 0.0 and m[0, 0] == 0.0
    assert m[4, 4] == 1.0  # failed = worst
    assert m[4, 3] == pytest.approx(1.0)  # largest finite cost
    assert m[2, 2] == pytest.approx(12 / 23)
    assert np.all((m >= 0) & (m <= 1))


def test_normalize_map_edge_cases() -> None:
    assert np.all(costs.normalize_map(np.full((5, 5), math.inf)) == 1.0)
    flat = np.full((5, 5), 0.3)
    flat[0, 0] = math.inf
    m = costs.normalize_map(flat)
    assert m[0, 0] == 1.0 and np.all(m.ravel()[1:] == 0.0)
    maps = costs.normalize_maps(np.stack([np.arange(25.0).reshape(5, 5) * k
                                          for k in (1, 2, 3, 4)]))
    assert maps.shape == (4, 5, 5)
    assert np.allclose(maps[0], maps[3])  # each leg on its own scale


def test_joint_normalisation_spans_all_four_legs() -> None:
    from gaitnet_training.costs import normalize_joint

    costs = np.zeros((4, 5, 5))
    costs[0] += 1.0  # FL is worse everywhere than the other legs
    costs[1, 2, 2] = -1.0  # the best cell of the whole map
    costs[3, 0, 0] = np.inf  # a failed step
    maps = normalize_joint(costs)
    assert maps[1, 2, 2] == 0.0 and maps[3, 0, 0] == 1.0
    assert maps.min() == 0.0 and maps.max() == 1.0
    assert np.all(maps[0] > maps[2])  # costs stay comparable across legs
