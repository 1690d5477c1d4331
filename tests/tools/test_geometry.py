"""gaitnet_common.geometry: yaw, nominal feet and height-map cells agree with their definitions."""

from __future__ import annotations

import math

from gaitnet_common.constants import NOMINAL_FOOT_XY
from gaitnet_common.geometry import (
    heightmap_cells,
    mat_to_rpy,
    nominal_foot_world,
    quat_to_mat,
    yaw_of,
    yaw_rotation,
)
from gaitnet_common.types import HeightMap
import numpy as np
import pytest


def _quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


@pytest.mark.parametrize('rpy', [(0.0, 0.0, 0.7), (0.1, -0.2, -2.5), (-0.3, 0.25, 3.0)])
def test_yaw_of_is_the_zyx_yaw(rpy: tuple[float, float, float]) -> None:
    q = _quat(*rpy)
    assert mat_to_rpy(quat_to_mat(q)) == pytest.approx(rpy, abs=1e-12)
    assert yaw_of(q) == pytest.approx(rpy[2], abs=1e-12)


def test_nominal_foot_world_rotates_the_offset_foot_by_yaw() -> None:
    base = np.array([1.0, -0.5, 0.3])
    for leg in range(4):
        local = np.array([*NOMINAL_FOOT_XY[leg], 0.0]) + [0.05, -0.02, 0.0]
        want = base[:2] + (yaw_rotation(0.9) @ local)[:2]
        np.testing.assert_allclose(nominal_foot_world(leg, base, 0.9, (0.05, -0.02)), want,
                                   atol=1e-15)
        assert nominal_foot_world(leg, base, 0.0)[0] == base[0] + NOMINAL_FOOT_XY[leg][0]


def test_heightmap_cells_find_each_cell_centre() -> None:
    rows, cols, res, yaw = 5, 7, 0.02, 0.6
    centers = np.array([[0.2, 0.1], [0.2, -0.1], [-0.2, 0.1], [-0.2, -0.1]])
    hm = HeightMap(heights=np.zeros((4, rows, cols), np.float32),
                   valid=np.ones((4, rows, cols), bool), centers=centers, yaw=yaw,
                   resolution=res)
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing='ij')
    local = np.stack([(r - (rows - 1) / 2) * res, (c - (cols - 1) / 2) * res], axis=-1)
    world = centers[2] + local @ yaw_rotation(yaw)[:2, :2].T
    rr, cc, inside = heightmap_cells(hm, world[..., 0], world[..., 1])
    assert rr.shape == (4, rows, cols)
    np.testing.assert_array_equal(rr[2], r)
    np.testing.assert_array_equal(cc[2], c)
    assert inside[2].all()
    far, _, off = heightmap_cells(hm, np.array([5.0]), np.array([5.0]))
    assert not off.any() and far.shape == (4, 1)
