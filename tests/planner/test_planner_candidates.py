"""Candidate post-processing on hand-made heightmaps (thesis 3.3.3)."""

from __future__ import annotations

from gaitnet_common.geometry import support_margins
from gaitnet_common.types import HeightMap
from gaitnet_planner.candidates import (
    CandidateConfig,
    dilate,
    foothold_mask,
    make_candidates,
    make_candidates_batch,
    upsample,
)
import numpy as np
import pytest

RES = 0.015
N = 25
NO_NOISE = CandidateConfig(noise=False)


def heightmap(valid: np.ndarray | None = None) -> HeightMap:
    v = np.ones((4, N, N), dtype=bool) if valid is None else valid
    return HeightMap(heights=np.zeros((4, N, N), np.float32), valid=v,
                     centers=np.zeros((4, 2)), yaw=0.0, resolution=RES)


def ramp_maps() -> np.ndarray:
    """Distinct costs per cell; leg l's best cell is its (l % 5, 2) cell, cost 0.01 * l."""
    maps = np.linspace(0.2, 1.0, 25, dtype=np.float32).reshape(5, 5)[None].repeat(4, 0)
    maps = maps.copy()
    for leg in range(4):
        maps[leg, leg % 5, 2] = 0.01 * leg
    return maps


NO_SWING = np.zeros(4, dtype=bool)


def test_upsample_hits_grid_cells_interpolates_and_clamps() -> None:
    maps = np.random.default_rng(0).random((4, 5, 5)).astype(np.float32)
    up = upsample(maps, N, N, RES)
    assert up.shape == (4, N, N)
    # Cost-map cell i sits at heightmap row 12 + 5 * (i - 2).
    np.testing.assert_allclose(up[:, 2::5, 2::5], maps, atol=1e-6)
    # Row 4 lies 2/5 of the way from cost-map row 0 (heightmap row 2) to row 1 (row 7).
    np.testing.assert_allclose(up[:, 4, 2], 0.6 * maps[:, 0, 0] + 0.4 * maps[:, 1, 0],
                               atol=1e-6)
    # Beyond +-0.15 m the edge value is held.
    np.testing.assert_allclose(up[:, 0, 2], maps[:, 0, 0], atol=1e-6)
    np.testing.assert_allclose(up[:, 24, 24], maps[:, 4, 4], atol=1e-6)


def test_margin_cells() -> None:
    assert CandidateConfig().margin_cells(RES) == 2  # ceil(0.023 / 0.015)
    assert CandidateConfig(extra_margin=0.01).margin_cells(RES) == 3
    assert CandidateConfig(edge_margin=0.03).margin_cells(RES) == 2  # exactly 2 cells


def test_border_margin_leaves_the_cost_map_span() -> None:
    mask = foothold_mask(np.ones((4, N, N), bool), RES, CandidateConfig())
    assert mask.sum() == 4 * 21 * 21
    assert mask[:, 2:23, 2:23].all()
    open_border = foothold_mask(np.ones((4, N, N), bool), RES,
                                CandidateConfig(unknown_is_void=False))
    assert open_border.all()


def test_void_cell_and_its_margin_are_masked() -> None:
    valid = np.ones((4, N, N), dtype=bool)
    valid[0, 12, 12] = False
    cands = make_candidates(ramp_maps(), heightmap(valid), NO_SWING, None, NO_NOISE)
    m = cands.mask[0]
    assert not m[10:15, 10:15].any()
    assert m[9, 12] and m[15, 12] and m[12, 9] and m[12, 15] and m[9, 9]
    assert cands.mask[1:].sum() == 3 * 21 * 21
    rows, cols = cands.rows[:8], cands.cols[:8]
    assert not np.any((np.abs(rows - 12) <= 2) & (np.abs(cols - 12) <= 2))


def test_non_finite_height_counts_as_void() -> None:
    hm = heightmap()
    hm.heights[3, 5, 20] = np.nan
    cands = make_candidates(ramp_maps(), hm, NO_SWING, None, NO_NOISE)
    assert not cands.mask[3, 3:8, 18:23].any()
    assert cands.mask[3, 10, 10]


def test_top_k_ordering_and_offsets() -> None:
    cfg = NO_NOISE
    cands = make_candidates(ramp_maps(), heightmap(), NO_SWING, None, cfg)
    k = cfg.top_k
    assert cands.legs.shape == (4 * k + 1,)
    for leg in range(4):
        sl = slice(leg * k, (leg + 1) * k)
        assert np.all(cands.legs[sl] == leg)
        assert np.all(np.diff(cands.cost[sl]) >= 0)
        # The best cell is the cost-map cell (leg % 5, 2): offset ((leg % 5 - 2) * 0.075, 0).
        assert cands.dx[leg * k] == pytest.approx((leg % 5 - 2) * 0.075)
        assert cands.dy[leg * k] == pytest.approx(0.0)
        assert cands.cost[leg * k] == pytest.approx(0.01 * leg)
        # Every kept cost is <= every valid cell's cost that was not kept.
        up = np.where(cands.mask[leg], cands.upsampled[leg], np.inf)
        assert cands.cost[sl].max() <= np.sort(up.ravel())[k]
    r, c = cands.rows[:-1], cands.cols[:-1]
    np.testing.assert_allclose(cands.dx[:-1], (r - 12) * RES, atol=1e-7)
    np.testing.assert_allclose(cands.dy[:-1], (c - 12) * RES, atol=1e-7)
    assert cands.noaction[-1] and cands.legs[-1] == -1


def test_swing_leg_is_masked() -> None:
    in_swing = np.array([False, True, False, False])
    cands = make_candidates(ramp_maps(), heightmap(), in_swing, None, NO_NOISE)
    k = NO_NOISE.top_k
    assert not cands.mask[1].any()
    assert np.all(cands.legs[k:2 * k] == -1)
    assert not np.any(cands.legs == 1)
    assert np.sum(~cands.noaction) == 3 * k


def test_two_legs_in_swing_leave_only_noaction() -> None:
    in_swing = np.array([True, False, False, True])
    cands = make_candidates(ramp_maps(), heightmap(), in_swing, None, NO_NOISE)
    assert cands.noaction.all()
    assert not cands.mask.any()
    assert np.all(cands.dx == 0) and np.all(cands.cost == 0) and np.all(cands.rows == -1)


def test_a_blocked_leg_gets_no_candidates_but_does_not_count_as_swinging() -> None:
    in_swing = np.array([True, False, False, False])
    blocked = np.array([False, False, True, False])
    cands = make_candidates(ramp_maps(), heightmap(), in_swing, None, NO_NOISE, blocked)
    assert set(cands.legs[~cands.noaction].tolist()) == {1, 3}  # not two legs "in swing"
    assert not cands.mask[2].any()


def test_support_margins_of_a_square_stance() -> None:
    # feet at the corners of a 0.4 x 0.3 m rectangle (FL, FR, RL, RR), base at the centre:
    # lifting any leg leaves the centre on the diagonal of the other three (margin 0)
    feet = np.array([[0.2, 0.15], [0.2, -0.15], [-0.2, 0.15], [-0.2, -0.15]])
    np.testing.assert_allclose(support_margins(np.zeros(2), feet), 0.0, atol=1e-12)
    # base 5 cm forward: lifting a front leg puts it 5 * 0.6 = 3 cm outside the diagonal
    # (the diagonal's normal is (0.6, 0.8) for a 0.4 x 0.3 rectangle), a rear leg inside
    m = support_margins(np.array([0.05, 0.0]), feet)
    np.testing.assert_allclose(m, [-0.03, -0.03, 0.03, 0.03], atol=1e-12)
    # the order of the feet does not matter (the triangle's winding is normalised)
    np.testing.assert_allclose(support_margins(np.array([0.05, 0.0]), feet[[1, 0, 3, 2]]),
                               m[[1, 0, 3, 2]], atol=1e-12)


def test_padding_when_a_leg_has_few_valid_cells() -> None:
    valid = np.ones((4, N, N), dtype=bool)
    valid[2] = False
    valid[2, 10:15, 10:17] = True  # after the 2-cell margin: row 12, cols 12..14 = 3 cells
    cfg = CandidateConfig(top_k=6, noise=False, num_noaction=2)
    cands = make_candidates(ramp_maps(), heightmap(valid), NO_SWING, None, cfg)
    assert cands.legs.shape == (4 * 6 + 2,)
    slot = slice(12, 18)
    np.testing.assert_array_equal(cands.legs[slot], [2, 2, 2, -1, -1, -1])
    assert set(cands.cols[12:15]) == {12, 13, 14} and set(cands.rows[12:15]) == {12}
    assert cands.noaction[-2:].all()


def test_seeded_noise_reproducible_and_noise_off_deterministic() -> None:
    cfg = CandidateConfig(noise=True, noise_std=0.05)
    a = make_candidates(ramp_maps(), heightmap(), NO_SWING, np.random.default_rng(7), cfg)
    b = make_candidates(ramp_maps(), heightmap(), NO_SWING, np.random.default_rng(7), cfg)
    c = make_candidates(ramp_maps(), heightmap(), NO_SWING, np.random.default_rng(8), cfg)
    np.testing.assert_array_equal(a.upsampled, b.upsampled)
    np.testing.assert_array_equal(a.rows, b.rows)
    assert not np.array_equal(a.upsampled, c.upsampled)
    clean = upsample(ramp_maps(), N, N, RES)
    assert np.std(a.upsampled - clean) == pytest.approx(0.05, rel=0.1)
    d = make_candidates(ramp_maps(), heightmap(), NO_SWING, np.random.default_rng(1), NO_NOISE)
    e = make_candidates(ramp_maps(), heightmap(), NO_SWING, None, NO_NOISE)
    np.testing.assert_array_equal(d.upsampled, clean)
    np.testing.assert_array_equal(d.rows, e.rows)
    with pytest.raises(ValueError, match='seeded numpy Generator'):
        make_candidates(ramp_maps(), heightmap(), NO_SWING, None, cfg)


def test_features_rows() -> None:
    in_swing = np.array([False, False, True, False])
    cands = make_candidates(ramp_maps(), heightmap(), in_swing, None, NO_NOISE)
    f = cands.features()
    assert f.shape == (33, 7) and f.dtype == np.float32
    step = ~cands.noaction
    np.testing.assert_array_equal(f[step, :4].argmax(1), cands.legs[step])
    np.testing.assert_array_equal(f[step, :4].sum(1), 1.0)
    assert np.all(f[cands.noaction] == 0)
    np.testing.assert_array_equal(f[:, 4], cands.dx)
    np.testing.assert_array_equal(f[:, 6], cands.cost)


def test_batch_matches_single() -> None:
    rng = np.random.default_rng(0)
    maps = rng.random((3, 4, 5, 5)).astype(np.float32)
    valid = rng.random((3, 4, N, N)) > 0.05
    swing = np.array([[False] * 4, [True, False, False, False], [True, True, False, False]])
    batch = make_candidates_batch(maps, valid, RES, swing, None, NO_NOISE)
    assert batch.legs.shape == (3, 33)
    assert batch.features().shape == (3, 33, 7)
    for i in range(3):
        one = make_candidates(maps[i], heightmap(valid[i]), swing[i], None, NO_NOISE)
        np.testing.assert_array_equal(batch.legs[i], one.legs)
        np.testing.assert_array_equal(batch.cost[i], one.cost)
        np.testing.assert_array_equal(batch.dx[i], one.dx)


def test_dilate_matches_a_brute_force_square_dilation() -> None:
    rng = np.random.default_rng(3)
    mask = rng.random((2, 9, 11)) < 0.08
    for radius in (0, 1, 2, 3):
        for border in (False, True):
            expected = np.zeros_like(mask)
            for b in range(2):
                for r in range(9):
                    for c in range(11):
                        r0, r1, c0, c1 = r - radius, r + radius + 1, c - radius, c + radius + 1
                        outside = r0 < 0 or c0 < 0 or r1 > 9 or c1 > 11
                        window = mask[b, max(r0, 0):r1, max(c0, 0):c1]
                        expected[b, r, c] = window.any() or (border and outside)
            np.testing.assert_array_equal(dilate(mask, radius, border), expected)


def test_other_heightmap_grids() -> None:
    """A 31x31 patch at 0.01 m: offsets, grid-cell hits and the margin follow the resolution."""
    res, n = 0.01, 31
    maps = ramp_maps()
    up = upsample(maps, n, n, res)
    # Cost-map cell i sits at offset (i - 2) * 0.075 m = row 15 + 7.5 (i - 2): rows 0 and 30
    # are beyond +-0.15 m (clamped), row 15 is the centre cell.
    np.testing.assert_allclose(up[:, 15, 15], maps[:, 2, 2], atol=1e-6)
    np.testing.assert_allclose(up[:, 0, 15], maps[:, 0, 2], atol=1e-6)
    hm = HeightMap(heights=np.zeros((4, n, n), np.float32), valid=np.ones((4, n, n), bool),
                   centers=np.zeros((4, 2)), yaw=0.0, resolution=res)
    cands = make_candidates(maps, hm, NO_SWING, None, NO_NOISE)
    assert NO_NOISE.margin_cells(res) == 3  # ceil(0.023 / 0.01)
    assert cands.mask.sum() == 4 * 25 * 25
    step = ~cands.noaction
    np.testing.assert_allclose(cands.dx[step], (cands.rows[step] - 15) * res, atol=1e-7)
    np.testing.assert_allclose(cands.dy[step], (cands.cols[step] - 15) * res, atol=1e-7)
