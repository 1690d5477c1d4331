"""Void-grid terrain: a grid of solid squares with missing squares (holes), as in the thesis.

The terrain is a boolean grid `solid[i, j]` of square cells; cell (i, j) covers
x in [origin_x + i * cell_size, origin_x + (i + 1) * cell_size) and the same along y with j.
Solid cells have their top surface at z = 0. Voids are holes `void_depth` deep with a floor
plane at z = -void_depth (so ray casts into a hole hit the floor). Everything outside the grid
is void too: the robot can walk off the edge and fall.

Three kinds:
- 'flat': one solid square of `flat_size` (no holes), robot at its centre.
- 'strip': the evaluation terrain (thesis 4.3), a narrow strip along +x with a solid start
  platform; the robot spawns on the platform facing +x and walks along the strip.
- 'curriculum': the training terrain, one square tile of the thesis' 4 x 4 m sub-terrains at
  difficulty `level`: void density level / (n_levels - 1) * max_void_density, a solid platform
  at its centre and a solid border around it. Each simulated robot lives in its own MuJoCo
  world, so a robot needs only its own tile; leaving the tile is the terrain_out_of_bounds
  time-out (as the thesis' evaluation code's per-sub-terrain check). One tile keeps the model
  small (a row of 10 tiles is ~1300 boxes and doubles the step cost).

For MuJoCo the solid cells are merged greedily into few rectangles (`boxes()`), each a box
from z = -void_depth to z = 0; many small boxes (or a heightfield) would simulate slower.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.params import check_ranges, param
import numpy as np

TERRAIN_KINDS: tuple[str, ...] = ('flat', 'strip', 'curriculum')
MAX_VOID_DENSITY = 0.4  # the thesis' hardest terrain (its grid and its curriculum)
# The strip goes beyond it for the extended evaluation (gaitnet_sim.protocol.EXTENDED).
MAX_STRIP_VOID_DENSITY = 0.6


@dataclass
class TerrainConfig:
    """Which terrain to build. Defaults are the thesis' values where it has them."""

    kind: str = param('strip', "'flat' | 'strip' | 'curriculum'.", choices=TERRAIN_KINDS)
    void_density: float = param(
        0.0,
        "Fraction of the void-eligible cells that are holes, in [0, 0.6] (strip only; the "
        "thesis' grid ends at 0.4).",
        lo=0.0, hi=MAX_STRIP_VOID_DENSITY)
    cell_size: float = param(
        0.125,
        "Side of one grid square, m (the thesis' code: 12.5 cm squares).", lo=0.0, lo_open=True)
    void_depth: float = param(
        0.5,
        'Depth of the holes, m; the hole floor is at z = -void_depth.', lo=0.0, lo_open=True)
    platform_length: float = param(
        1.0,
        'Side of the solid platform the robot spawns on, m (thesis: a 1 m platform).',
        lo=0.0, lo_open=True, constraint='strip: < strip_length; curriculum: <= tile_size')
    strip_length: float = param(
        6.0,
        'Strip length along +x including the platform, m: 20 s at 0.2 m/s is 4 m of walking.',
        lo=0.0, lo_open=True)
    strip_width: float = param(
        1.0,
        'Strip width along y, m (8 cells: a narrow strip, about 3 robot widths).',
        lo=0.0, lo_open=True)
    level: int = param(
        0,
        'Curriculum: difficulty level of the tile, in [0, n_levels - 1].',
        lo=0, constraint='< n_levels')
    n_levels: int = param(10, 'Curriculum: number of difficulty levels.', lo=2)
    tile_size: float = param(
        4.0,
        'Curriculum: side of the square tile, m (thesis: 4 x 4 m sub-terrains).',
        lo=0.0, lo_open=True)
    border_width: float = param(
        0.5,
        'Curriculum: solid ring around the tile, m, so feet near the tile edge have support.',
        lo=0.0)
    max_void_density: float = param(
        MAX_VOID_DENSITY,
        'Curriculum: void density of the last level (level k: k / (n_levels - 1) * this).',
        lo=0.0, hi=MAX_VOID_DENSITY)
    flat_size: float = param(20.0, 'Flat: side of the solid square, m.', lo=0.0, lo_open=True)
    seed: int = param(
        0,
        'Seed of the hole layout; same config and seed give the same terrain.', lo=0)

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        check_ranges(self, 'terrain ')
        if not self.level < self.n_levels:
            raise ValueError(f'level = {self.level} is outside [0, {self.n_levels - 1}]')
        if self.kind == 'strip' and self.platform_length >= self.strip_length:
            raise ValueError('platform_length must be shorter than strip_length')
        if self.kind == 'curriculum' and self.platform_length > self.tile_size:
            raise ValueError('platform_length must not exceed tile_size')

    def level_density(self, level: int) -> float:
        """Void density of curriculum level `level`."""
        return level / (self.n_levels - 1) * self.max_void_density

    def density(self) -> float:
        """The void density this config asks for (the level's density for the curriculum)."""
        if self.kind == 'curriculum':
            return self.level_density(self.level)
        return 0.0 if self.kind == 'flat' else self.void_density


@dataclass(frozen=True)
class Box:
    """One merged rectangle of solid cells: centre and half sizes of a MuJoCo box, m."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]


@dataclass(frozen=True)
class SpawnPose:
    """Where the robot starts: world x, y (m) and yaw (rad) on a solid platform."""

    x: float
    y: float
    yaw: float


def _cells(length: float, cell_size: float) -> int:
    n = int(round(length / cell_size))
    if n < 1 or abs(n * cell_size - length) > 1e-9:
        raise ValueError(f'{length} m is not a whole number of {cell_size} m cells')
    return n


class Terrain:
    """A built terrain: the solid grid, its platform and its geometry queries.

    Attributes: solid (nx, ny) bool, True = a solid square; eligible (nx, ny) bool, cells
    that may be holes (not the platform or the border); origin (2,) world xy of the grid
    corner (cell (0, 0) starts there), m; cell_size, void_depth (m); shape (nx, ny).
    """

    def __init__(self, cfg: TerrainConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        self.cell_size = cfg.cell_size
        self.void_depth = cfg.void_depth
        rng = np.random.default_rng(cfg.seed)
        if cfg.kind == 'flat':
            n = _cells(cfg.flat_size, cfg.cell_size)
            self.solid = np.ones((n, n), dtype=bool)
            self.eligible = np.zeros((n, n), dtype=bool)
            self.origin = np.array([-cfg.flat_size / 2, -cfg.flat_size / 2])
            self.task_bounds = (-cfg.flat_size / 2, cfg.flat_size / 2,
                                -cfg.flat_size / 2, cfg.flat_size / 2)
            self.platform_center = (0.0, 0.0)
        elif cfg.kind == 'strip':
            nx = _cells(cfg.strip_length, cfg.cell_size)
            ny = _cells(cfg.strip_width, cfg.cell_size)
            n_platform = _cells(cfg.platform_length, cfg.cell_size)
            self.origin = np.array([0.0, -cfg.strip_width / 2])
            self.eligible = np.ones((nx, ny), dtype=bool)
            self.eligible[:n_platform] = False
            self.solid = self._punch(self.eligible, cfg.void_density, rng)
            self.task_bounds = (0.0, cfg.strip_length, -cfg.strip_width / 2,
                                cfg.strip_width / 2)
            self.platform_center = (cfg.platform_length / 2, 0.0)
        else:
            n_tile = _cells(cfg.tile_size, cfg.cell_size)
            n_platform = _cells(cfg.platform_length, cfg.cell_size)
            n_border = _cells(cfg.border_width, cfg.cell_size) if cfg.border_width > 0 else 0
            n = n_tile + 2 * n_border
            lo = n_border + (n_tile - n_platform) // 2
            self.eligible = np.zeros((n, n), dtype=bool)
            self.eligible[n_border:n_border + n_tile, n_border:n_border + n_tile] = True
            self.eligible[lo:lo + n_platform, lo:lo + n_platform] = False
            self.solid = self._punch(self.eligible, cfg.level_density(cfg.level), rng)
            half = cfg.tile_size / 2 + n_border * cfg.cell_size
            self.origin = np.array([-half, -half])
            self.task_bounds = (-cfg.tile_size / 2, cfg.tile_size / 2,
                                -cfg.tile_size / 2, cfg.tile_size / 2)
            # The platform sits on whole cells, so its centre is exactly solid.
            centre = -half + (lo + n_platform / 2) * cfg.cell_size
            self.platform_center = (centre, centre)
        self.shape = self.solid.shape

    @staticmethod
    def _punch(eligible: np.ndarray, density: float, rng: np.random.Generator) -> np.ndarray:
        """Solid grid with exactly round(density * eligible cells) holes among `eligible`."""
        solid = np.ones(eligible.shape, dtype=bool)
        candidates = np.flatnonzero(eligible)
        n_void = int(round(density * candidates.size))
        voids = rng.choice(candidates, size=n_void, replace=False)
        solid.flat[voids] = False
        return solid

    # Geometry queries -------------------------------------------------------------------

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the task area in world, m: the flat square, the
        strip, or the curriculum tile without its border. terrain_out_of_bounds uses it."""
        return tuple(float(v) for v in self.task_bounds)

    @property
    def grid_bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the whole grid (border included), m."""
        x0, y0 = self.origin
        return (float(x0), float(x0 + self.shape[0] * self.cell_size),
                float(y0), float(y0 + self.shape[1] * self.cell_size))

    def cell_index(self, x: np.ndarray | float, y: np.ndarray | float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grid indices (i, j) of world points and whether they fall inside the grid."""
        i = np.floor((np.asarray(x) - self.origin[0]) / self.cell_size).astype(np.int64)
        j = np.floor((np.asarray(y) - self.origin[1]) / self.cell_size).astype(np.int64)
        inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        return i, j, inside

    def is_void(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """True where (x, y) has no support: a hole or outside the terrain."""
        i, j, inside = self.cell_index(x, y)
        solid = np.zeros(np.shape(inside), dtype=bool)
        solid[inside] = self.solid[i[inside], j[inside]]
        return ~solid

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Surface height (world z, m): 0 on solid cells, -void_depth over a void."""
        return np.where(self.is_void(x, y), -self.void_depth, 0.0)

    def out_of_bounds(self, x: float, y: float, buffer: float = 0.0) -> bool:
        """True if a base at (x, y) has left the task area shrunk by `buffer` m.

        The strip checks x only: walking off its side is falling into the void (a failure
        the other terms catch), not a time-out; walking past its end is.
        """
        x0, x1, y0, y1 = self.task_bounds
        if not x0 + buffer <= x <= x1 - buffer:
            return True
        return self.cfg.kind != 'strip' and not y0 + buffer <= y <= y1 - buffer

    def cell_center(self, i: int, j: int) -> tuple[float, float]:
        """World (x, y) of the centre of cell (i, j), m."""
        return (float(self.origin[0] + (i + 0.5) * self.cell_size),
                float(self.origin[1] + (j + 0.5) * self.cell_size))

    def void_fraction(self) -> float:
        """Measured fraction of holes among the void-eligible cells (platform and border
        excluded); 0 for a terrain with no eligible cells (flat)."""
        n = int(self.eligible.sum())
        return float((~self.solid & self.eligible).sum() / n) if n else 0.0

    def spawn_pose(self) -> SpawnPose:
        """Robot start at the platform centre, facing +x (along the strip)."""
        x, y = self.platform_center
        return SpawnPose(float(x), float(y), 0.0)

    # MuJoCo geometry ----------------------------------------------------------------------

    def rectangles(self) -> list[tuple[int, int, int, int]]:
        """Greedy merge of the solid cells into (i0, j0, ni, nj) rectangles covering them.

        Scan cells in row-major order; from each uncovered solid cell grow the rectangle
        along j as far as the row stays solid, then along i while the whole span stays solid.
        """
        todo = self.solid.copy()
        nx, ny = self.shape
        rects = []
        for i0 in range(nx):
            j0 = 0
            while j0 < ny:
                if not todo[i0, j0]:
                    j0 += 1
                    continue
                j1 = j0
                while j1 < ny and todo[i0, j1]:
                    j1 += 1
                i1 = i0 + 1
                while i1 < nx and todo[i1, j0:j1].all():
                    i1 += 1
                todo[i0:i1, j0:j1] = False
                rects.append((i0, j0, i1 - i0, j1 - j0))
                j0 = j1
        return rects

    def boxes(self) -> list[Box]:
        """The solid cells as MuJoCo boxes: tops at z = 0, bottoms on the void floor."""
        cs, depth = self.cell_size, self.void_depth
        out = []
        for i0, j0, ni, nj in self.rectangles():
            cx = self.origin[0] + (i0 + ni / 2) * cs
            cy = self.origin[1] + (j0 + nj / 2) * cs
            out.append(Box((float(cx), float(cy), -depth / 2),
                           (ni * cs / 2, nj * cs / 2, depth / 2)))
        return out
