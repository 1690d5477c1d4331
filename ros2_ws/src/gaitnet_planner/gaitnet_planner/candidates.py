"""Cost maps -> footstep candidates (thesis 3.3.3), numpy only.

Per leg: upsample the 5x5 cost map (pitch 0.075 m around the nominal foot) bilinearly onto
the leg's heightmap grid (clamped to the edge values beyond the cost-map span) -> add
Gaussian noise -> mask cells over voids, cells within the edge margin of a void (the void
mask dilated by ceil(margin / resolution) cells, square element) and, with
`unknown_is_void`, cells within that margin of the patch border (terrain unseen) -> mask
legs in swing, and everything when two or more legs are in swing -> keep the top_k
lowest-cost cells.

Layout of the fixed K_total = 4 * top_k + num_noaction rows: rows [l * top_k, (l+1) * top_k)
belong to leg l, its valid cells sorted by ascending cost first and no-action rows after
them; the last num_noaction (>= 1) rows are always no-action, so "do nothing" is always
available. No-action rows have leg -1 and dx = dy = cost = 0.

With the default 25x25 heightmap at 0.015 m (0.36 m span), the 2-cell margin leaves the
central 21x21 cells, i.e. exactly the +-0.15 m span the cost map covers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
import math
from typing import Any

from gaitnet_common.constants import (
    COSTMAP_GRID,
    COSTMAP_PITCH,
    FOOT_RADIUS,
    MAX_SWING_LEGS,
    NO_ACTION,
    NUM_LEGS,
)
from gaitnet_common.geometry import support_margins
from gaitnet_common.types import HeightMap
import numpy as np

__all__ = ['CandidateConfig', 'Candidates', 'dilate', 'foothold_mask', 'make_candidates',
           'make_candidates_batch', 'support_margins', 'upsample']


@dataclass(frozen=True)
class CandidateConfig:
    """Post-processing settings; defaults follow the thesis where it gives a value."""

    top_k: int = 8  # candidates kept per leg (thesis text 8, its code 16)
    num_noaction: int = 1  # trailing no-action rows (>= 1)
    noise: bool = True  # add exploration noise to the upsampled maps
    noise_std: float = 0.05  # std of the i.i.d. Gaussian noise per cell (costs span [0, 1])
    edge_margin: float = FOOT_RADIUS  # m, keep footholds this far from voids and edges
    extra_margin: float = 0.0  # m, added to edge_margin (a safety buffer)
    unknown_is_void: bool = True  # treat terrain beyond the patch border as a void
    max_swing_legs: int = MAX_SWING_LEGS  # legs in swing that mask every footstep
    grid_size: int = COSTMAP_GRID  # cost-map cells per side
    grid_pitch: float = COSTMAP_PITCH  # m between cost-map cells

    def __post_init__(self) -> None:
        if self.top_k < 1 or self.num_noaction < 1:
            raise ValueError('top_k and num_noaction must be >= 1')
        if self.noise_std < 0 or self.edge_margin < 0 or self.extra_margin < 0:
            raise ValueError('noise_std and margins must be >= 0')

    @property
    def num_candidates(self) -> int:
        return NUM_LEGS * self.top_k + self.num_noaction

    def margin_cells(self, resolution: float) -> int:
        """Dilation radius in heightmap cells."""
        return int(math.ceil((self.edge_margin + self.extra_margin) / resolution - 1e-9))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Candidates:
    """Post-processed candidates; arrays are (K,) or, from make_candidates_batch, (N, K)."""

    legs: np.ndarray  # int64, 0..3 or -1 (no action)
    dx: np.ndarray  # float32 m, yaw-aligned base frame offset from the nominal foot
    dy: np.ndarray  # float32 m
    cost: np.ndarray  # float32, upsampled + noise (0 on no-action rows)
    noaction: np.ndarray  # bool, True on no-action rows
    rows: np.ndarray  # int64 heightmap row of the cell (-1 on no-action rows)
    cols: np.ndarray  # int64 heightmap column of the cell (-1 on no-action rows)
    upsampled: np.ndarray  # float32 (..., 4, rows, cols) maps after noise, before masking
    mask: np.ndarray  # bool (..., 4, rows, cols) cells left after masking

    def select(self, i: int) -> Candidates:
        """Robot i's (K,) candidates out of a batch."""
        return Candidates(legs=self.legs[i], dx=self.dx[i], dy=self.dy[i], cost=self.cost[i],
                          noaction=self.noaction[i], rows=self.rows[i], cols=self.cols[i],
                          upsampled=self.upsampled[i], mask=self.mask[i])

    @property
    def valid(self) -> np.ndarray:
        """True on footstep rows."""
        return ~self.noaction

    def features(self) -> np.ndarray:
        """GaitNet candidate rows (..., K, 7) float32: [one-hot leg, dx, dy, cost]."""
        out = np.zeros(self.legs.shape + (NUM_LEGS + 3,), dtype=np.float32)
        step = ~self.noaction
        idx = np.nonzero(step)
        out[idx + (self.legs[step],)] = 1.0
        out[..., NUM_LEGS] = self.dx
        out[..., NUM_LEGS + 1] = self.dy
        out[..., NUM_LEGS + 2] = self.cost
        return out


@lru_cache(maxsize=16)
def _interp_matrix(n: int, resolution: float, grid_size: int, pitch: float) -> np.ndarray:
    """(n, grid_size) bilinear weights from cost-map cells to n heightmap cells (clamped)."""
    offsets = (np.arange(n) - (n - 1) / 2.0) * resolution
    u = np.clip(offsets / pitch + (grid_size - 1) / 2.0, 0.0, grid_size - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.int64), grid_size - 2)
    t = u - i0
    w = np.zeros((n, grid_size))
    w[np.arange(n), i0] = 1.0 - t
    w[np.arange(n), i0 + 1] += t
    w.setflags(write=False)
    return w


def upsample(cost_maps: np.ndarray, rows: int, cols: int, resolution: float,
             pitch: float = COSTMAP_PITCH) -> np.ndarray:
    """Bilinear upsampling of (..., g, g) maps onto (..., rows, cols) heightmap cells."""
    g = cost_maps.shape[-1]
    wr = _interp_matrix(rows, float(resolution), g, float(pitch))
    wc = _interp_matrix(cols, float(resolution), g, float(pitch))
    return (wr @ np.asarray(cost_maps, dtype=np.float64) @ wc.T).astype(np.float32)


def dilate(mask: np.ndarray, radius: int, border_value: bool) -> np.ndarray:
    """Square binary dilation of the last two axes by `radius` cells (separable).

    Cells beyond the array count as `border_value`.
    """
    if radius <= 0:
        return mask.copy()
    rows, cols = mask.shape[-2:]
    width = 2 * radius + 1
    padded = np.full(mask.shape[:-2] + (rows + 2 * radius, cols + 2 * radius), border_value,
                     dtype=bool)
    padded[..., radius:radius + rows, radius:radius + cols] = mask
    acc = padded[..., 0:rows, :].copy()
    for s in range(1, width):
        acc |= padded[..., s:s + rows, :]
    out = acc[..., 0:cols].copy()
    for s in range(1, width):
        out |= acc[..., s:s + cols]
    return out


def foothold_mask(valid: np.ndarray, resolution: float, cfg: CandidateConfig) -> np.ndarray:
    """Cells (..., 4, rows, cols) where a foot may land: solid and clear of voids/edges."""
    void = ~np.asarray(valid, dtype=bool)
    return ~dilate(void, cfg.margin_cells(resolution), border_value=cfg.unknown_is_void)


def make_candidates_batch(cost_maps: np.ndarray, valid: np.ndarray, resolution: float,
                          in_swing: np.ndarray, rng: np.random.Generator | None,
                          cfg: CandidateConfig = CandidateConfig(),
                          blocked: np.ndarray | None = None) -> Candidates:
    """Candidates for N robots: cost_maps (N, 4, g, g), valid (N, 4, rows, cols),
    in_swing (N, 4). rng is required when cfg.noise is on. Arrays come back (N, K).

    blocked (N, 4), optional: legs in stance that must not step now (support_margins); they
    get no candidates but, unlike legs in swing, do not count towards max_swing_legs."""
    cost_maps = np.asarray(cost_maps, dtype=np.float32)
    valid = np.asarray(valid, dtype=bool)
    in_swing = np.asarray(in_swing, dtype=bool)
    n, _, rows, cols = valid.shape
    if cost_maps.shape != (n, NUM_LEGS, cfg.grid_size, cfg.grid_size):
        raise ValueError(f'cost_maps has shape {cost_maps.shape}, expected '
                         f'({n}, {NUM_LEGS}, {cfg.grid_size}, {cfg.grid_size})')
    if in_swing.shape != (n, NUM_LEGS):
        raise ValueError(f'in_swing has shape {in_swing.shape}, expected ({n}, {NUM_LEGS})')
    up = upsample(cost_maps, rows, cols, resolution, cfg.grid_pitch)
    if cfg.noise and cfg.noise_std > 0:
        if rng is None:
            raise ValueError('noise is on: pass a seeded numpy Generator')
        up += np.float32(cfg.noise_std) * rng.standard_normal(up.shape, dtype=np.float32)
    mask = foothold_mask(valid, resolution, cfg)
    leg_ok = ~in_swing & (in_swing.sum(axis=1, keepdims=True) < cfg.max_swing_legs)
    if blocked is not None:
        leg_ok &= ~np.asarray(blocked, dtype=bool).reshape(n, NUM_LEGS)
    mask &= leg_ok[:, :, None, None]

    k = cfg.top_k
    flat = np.where(mask, up, np.inf).reshape(n, NUM_LEGS, rows * cols)
    order = np.argsort(flat, axis=-1, kind='stable')[..., :k]  # (n, 4, k) cell indices
    best = np.take_along_axis(flat, order, axis=-1)
    step = np.isfinite(best)  # (n, 4, k)
    cell_r, cell_c = np.divmod(order, cols)

    total = cfg.num_candidates
    legs = np.full((n, total), NO_ACTION, dtype=np.int64)
    r_out = np.full((n, total), -1, dtype=np.int64)
    c_out = np.full((n, total), -1, dtype=np.int64)
    cost = np.zeros((n, total), dtype=np.float32)
    slot = slice(0, NUM_LEGS * k)
    leg_ids = np.broadcast_to(np.arange(NUM_LEGS)[None, :, None], step.shape)
    legs[:, slot] = np.where(step, leg_ids, NO_ACTION).reshape(n, -1)
    r_out[:, slot] = np.where(step, cell_r, -1).reshape(n, -1)
    c_out[:, slot] = np.where(step, cell_c, -1).reshape(n, -1)
    cost[:, slot] = np.where(step, best, 0.0).reshape(n, -1)
    noaction = legs == NO_ACTION
    dx = np.where(noaction, 0.0, (r_out - (rows - 1) / 2.0) * resolution).astype(np.float32)
    dy = np.where(noaction, 0.0, (c_out - (cols - 1) / 2.0) * resolution).astype(np.float32)
    return Candidates(legs=legs, dx=dx, dy=dy, cost=cost, noaction=noaction, rows=r_out,
                      cols=c_out, upsampled=up, mask=mask)


def make_candidates(cost_maps: np.ndarray, heightmap: HeightMap, in_swing: np.ndarray,
                    rng: np.random.Generator | None,
                    cfg: CandidateConfig = CandidateConfig(),
                    blocked: np.ndarray | None = None) -> Candidates:
    """Candidates for one robot: cost_maps (4, g, g), in_swing (4,), blocked (4,) or None.
    Arrays come back (K,).

    Cells with a non-finite height count as voids.
    """
    valid = np.asarray(heightmap.valid, dtype=bool) & np.isfinite(heightmap.heights)
    return make_candidates_batch(
        np.asarray(cost_maps)[None], valid[None], heightmap.resolution,
        np.asarray(in_swing)[None], rng, cfg,
        None if blocked is None else np.asarray(blocked)[None]).select(0)
