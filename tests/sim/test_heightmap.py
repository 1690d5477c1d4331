"""Height patches agree with the terrain generator's own grid; the grid trace equals
MuJoCo's ray casts."""

from __future__ import annotations

from gaitnet_common.constants import NOMINAL_FOOT_XY
from gaitnet_sim.heightmap import HeightmapConfig, HeightScanner
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import Terrain, TerrainConfig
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


@pytest.mark.parametrize('source_height', [1000.0, 1.5])
@pytest.mark.parametrize('kind', ['strip', 'curriculum'])
def test_grid_trace_equals_mujoco_rays(kind: str, source_height: float) -> None:
    """'grid' gives MuJoCo's ray heights cell for cell, wall hits included (a low source
    makes the rays into holes drift far enough to meet many walls, some after two lines)."""
    terrain = Terrain(TerrainConfig(kind=kind, void_density=0.4, level=6, seed=3))
    grid = HeightScanner(HeightmapConfig(method='grid', source_height=source_height), terrain)
    rays = HeightScanner(HeightmapConfig(method='rays', source_height=source_height), terrain)
    rng = np.random.default_rng(7)
    x0, x1, y0, y1 = terrain.grid_bounds
    walls = 0
    for _ in range(12):  # bases over the grid and past its edges
        base = np.array([rng.uniform(x0 - 0.2, x1 + 0.2), rng.uniform(y0 - 0.3, y1 + 0.3),
                         rng.uniform(0.1, 0.4)])
        yaw = rng.uniform(-np.pi, np.pi)
        a, b = grid.scan(base, yaw, tick=3), rays.scan(base, yaw, tick=3)
        np.testing.assert_allclose(a.heights, b.heights, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.centers, b.centers)
        walls += int(((a.heights < -1e-6) & (a.heights > -terrain.void_depth + 1e-6)).sum())
    if source_height < 10:
        assert walls > 100  # the wall case is exercised


def test_unknown_method_is_rejected() -> None:
    with pytest.raises(ValueError, match='method'):
        HeightmapConfig(method='lidar').validate()


@pytest.mark.parametrize('source_height', [1000.0, 1.5])
def test_grid_trace_equals_mujoco_rays_on_grid_lines(source_height: float) -> None:
    """Rays that meet z = 0 exactly on a grid line or corner (a box's closed top edge), or
    that run along a grid line below it, hit what MuJoCo's rays hit."""
    terrain = Terrain(TerrainConfig(kind='curriculum', void_density=0.4, level=6, seed=3))
    scanner = HeightScanner(HeightmapConfig(method='rays', source_height=source_height),
                            terrain)
    cs, (ox, oy), (nx, ny) = terrain.cell_size, terrain.origin, terrain.shape
    rng = np.random.default_rng(1)
    edges = 0
    for _ in range(30):
        base = np.array([ox + rng.integers(0, nx) * cs, oy + rng.integers(0, ny) * cs, 0.3])
        xy = base[:2] + rng.integers(-3, 4, size=(scanner.n, 2)) * cs  # corners (exact)
        third = scanner.n // 3
        xy[:third, 1] += rng.uniform(-cs, cs, third)  # on x lines only
        source = np.array([base[0], base[1], base[2] + source_height])
        grid, rays = scanner._trace(xy, source), scanner._cast(xy, source, base)
        np.testing.assert_allclose(grid, rays, rtol=0, atol=1e-9)
        # top hits on an edge whose square at (floor x, floor y) is a hole
        edges += int(((grid > -1e-9) & terrain.is_void(xy[:, 0], xy[:, 1])).sum())
    assert edges > 100  # the edge case is exercised
