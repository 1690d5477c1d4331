"""Ray-cast height patches agree with the terrain generator's own grid."""

from __future__ import annotations

from gaitnet_common.constants import NOMINAL_FOOT_XY
from gaitnet_sim.heightmap import HeightmapConfig
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np
import pytest

EDGE_MARGIN = 0.002  # m: skip cells whose centre is this close to a terrain cell edge


def expected_cell_xy(base_xy: np.ndarray, yaw: float, cfg: HeightmapConfig) -> np.ndarray:
    """World xy of cell (leg, r, c), written out from the types.HeightMap convention."""
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    out = np.empty((4, cfg.rows, cfg.cols, 2))
    for leg in range(4):
        centre = base_xy + rot @ np.array(NOMINAL_FOOT_XY[leg])
        for r in range(cfg.rows):
            for c in range(cfg.cols):
                offset = np.array([(r - (cfg.rows - 1) / 2) * cfg.resolution,
                                   (c - (cfg.cols - 1) / 2) * cfg.resolution])
                out[leg, r, c] = centre + rot @ offset
    return out


def place(sim: Go1Sim, x: float, y: float, yaw: float) -> None:
    sim.data.qpos[0:2] = (x, y)
    sim.data.qpos[3:7] = (np.cos(yaw / 2), 0, 0, np.sin(yaw / 2))
    sim.forward()


@pytest.mark.parametrize('x, y, yaw', [(0.5, 0.0, 0.0), (1.6, 0.1, 0.3), (3.2, -0.2, -2.0),
                                       (4.7, 0.35, np.pi / 2)])
def test_heightmap_matches_terrain_grid(x: float, y: float, yaw: float) -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip', void_density=0.4, seed=11)))
    place(sim, x, y, yaw)
    hm = sim.heightmap()
    cfg = sim.cfg.heightmap
    assert hm.heights.shape == (4, cfg.rows, cfg.cols) and hm.heights.dtype == np.float32
    assert hm.valid.dtype == bool and hm.yaw == pytest.approx(yaw)
    xy = expected_cell_xy(np.array([x, y]), yaw, cfg)
    terrain = sim.terrain
    # Distance of each cell centre to the nearest terrain cell edge.
    fx = np.mod(xy[..., 0] - terrain.origin[0], terrain.cell_size)
    fy = np.mod(xy[..., 1] - terrain.origin[1], terrain.cell_size)
    edge = np.minimum.reduce([fx, terrain.cell_size - fx, fy, terrain.cell_size - fy])
    clear = edge > EDGE_MARGIN
    void = terrain.is_void(xy[..., 0], xy[..., 1])
    solid = clear & ~void
    holes = clear & void
    assert solid.sum() > 100
    if x > 1.0:  # off the start platform both kinds are exercised
        assert holes.sum() > 100
    np.testing.assert_allclose(hm.heights[solid], 0.0, atol=1e-3)
    assert hm.valid[solid].all()
    assert not hm.valid[holes].any()
    np.testing.assert_allclose(hm.heights[holes], -0.5, atol=1e-3)  # the hole floor
    np.testing.assert_allclose(hm.centers, xy[:, 12, 12], atol=1e-12)


def test_heightmap_ignores_the_robot_and_sees_flat_ground() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    hm = sim.heightmap()
    assert hm.valid.all()
    np.testing.assert_allclose(hm.heights, 0.0, atol=1e-6)


def test_heightmap_layout_is_configurable() -> None:
    cfg = SimConfig(heightmap=HeightmapConfig(rows=5, cols=7, resolution=0.05))
    hm = Go1Sim(cfg).heightmap()
    assert hm.heights.shape == (4, 5, 7) and hm.resolution == 0.05
    with pytest.raises(ValueError, match='resolution'):
        HeightmapConfig(resolution=0.0).validate()
