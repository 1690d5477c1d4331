"""Terrain generator: validation, void density, platforms, merged boxes, determinism."""

from __future__ import annotations

from gaitnet_sim.terrain import Terrain, TerrainConfig
import numpy as np
import pytest


@pytest.mark.parametrize('kwargs, match', [
    ({'kind': 'stairs'}, 'terrain kind'),
    ({'void_density': 0.65}, 'void_density'),
    ({'kind': 'curriculum', 'max_void_density': 0.5}, 'max_void_density'),
    ({'void_density': -0.01}, 'void_density'),
    ({'kind': 'curriculum', 'level': 10}, 'level'),
    ({'cell_size': 0.0}, 'cell_size'),
    ({'strip_length': 6.05}, 'whole number'),
])
def test_bad_config_is_a_clear_value_error(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Terrain(TerrainConfig(**kwargs))


@pytest.mark.parametrize('density', [0.1, 0.2, 0.4, 0.6])
def test_strip_void_fraction_matches_request(density: float) -> None:
    for seed in range(10):
        terrain = Terrain(TerrainConfig(kind='strip', void_density=density, seed=seed))
        assert abs(terrain.void_fraction() - density) <= 0.02, seed


@pytest.mark.parametrize('level', [0, 3, 9])
def test_curriculum_level_density(level: int) -> None:
    cfg = TerrainConfig(kind='curriculum', level=level)
    expected = level / 9 * 0.4
    for seed in range(10):
        terrain = Terrain(TerrainConfig(kind='curriculum', level=level, seed=seed))
        assert abs(terrain.void_fraction() - expected) <= 0.02
    assert cfg.density() == pytest.approx(expected)


def test_strip_layout_platform_and_spawn() -> None:
    cfg = TerrainConfig(kind='strip', void_density=0.4, seed=3)
    terrain = Terrain(cfg)
    assert terrain.shape == (48, 8)  # 6 m x 1 m of 0.125 m cells
    assert terrain.solid[:8].all()  # the 1 m start platform
    spawn = terrain.spawn_pose()
    assert (spawn.x, spawn.y, spawn.yaw) == (0.5, 0.0, 0.0)
    assert not terrain.is_void(spawn.x, spawn.y)
    # Outside the strip is void, with the floor below.
    assert terrain.is_void(0.5, 0.6) and terrain.height_at(0.5, 0.6) == -0.5
    assert terrain.height_at(spawn.x, spawn.y) == 0.0


def test_curriculum_platform_at_tile_centre_and_solid_border() -> None:
    terrain = Terrain(TerrainConfig(kind='curriculum', level=9, seed=1))
    spawn = terrain.spawn_pose()
    assert (spawn.x, spawn.y) == (0.0, 0.0)
    xs = np.linspace(-0.49, 0.49, 20)
    gx, gy = np.meshgrid(xs, xs)
    assert not terrain.is_void(gx, gy).any()  # 1 m platform around the spawn
    assert terrain.solid[:4].all() and terrain.solid[-4:].all()  # 0.5 m border
    assert terrain.bounds == (-2.0, 2.0, -2.0, 2.0)


def test_merged_boxes_cover_exactly_the_solid_cells() -> None:
    for cfg in (TerrainConfig(kind='strip', void_density=0.4, seed=5),
                TerrainConfig(kind='curriculum', level=6, seed=2),
                TerrainConfig(kind='flat')):
        terrain = Terrain(cfg)
        cover = np.zeros(terrain.shape, dtype=int)
        for i0, j0, ni, nj in terrain.rectangles():
            cover[i0:i0 + ni, j0:j0 + nj] += 1
        assert np.array_equal(cover, terrain.solid.astype(int))  # no gaps, no overlaps
        assert len(terrain.rectangles()) < terrain.solid.sum() or cfg.kind == 'flat'
    assert len(Terrain(TerrainConfig(kind='flat')).boxes()) == 1


def test_boxes_top_at_zero_and_reach_the_floor() -> None:
    terrain = Terrain(TerrainConfig(kind='strip', void_density=0.2))
    for box in terrain.boxes():
        assert box.center[2] + box.half_size[2] == pytest.approx(0.0)
        assert box.center[2] - box.half_size[2] == pytest.approx(-0.5)


def test_same_seed_same_terrain_other_seed_differs() -> None:
    a = Terrain(TerrainConfig(kind='strip', void_density=0.3, seed=7))
    b = Terrain(TerrainConfig(kind='strip', void_density=0.3, seed=7))
    c = Terrain(TerrainConfig(kind='strip', void_density=0.3, seed=8))
    assert np.array_equal(a.solid, b.solid)
    assert not np.array_equal(a.solid, c.solid)


def test_out_of_bounds_strip_checks_its_length_only() -> None:
    strip = Terrain(TerrainConfig(kind='strip'))
    assert strip.out_of_bounds(6.1, 0.0)
    assert strip.out_of_bounds(-0.1, 0.0)
    assert not strip.out_of_bounds(3.0, 2.0)  # off the side: falling, not a time-out
    tile = Terrain(TerrainConfig(kind='curriculum'))
    assert tile.out_of_bounds(0.0, 2.1)
    assert not tile.out_of_bounds(1.9, -1.9)
