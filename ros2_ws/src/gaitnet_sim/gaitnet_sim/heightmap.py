"""Per-leg terrain height patches: the thesis' height scanner, cast as rays.

Each leg's patch is `rows x cols` cells of `resolution` m centred on the leg's nominal foot
position (constants.NOMINAL_FOOT_XY) in the yaw-aligned base frame. Cell (r, c) of leg l lies
at centre_l + R(yaw) ((r - (rows-1)/2) res, (c - (cols-1)/2) res): rows along the yaw-aligned
x axis, columns along y (the convention of types.HeightMap and msg/HeightMap.msg).

All rays of one scan leave a single point S high above the robot towards each cell at z = 0.
A ray over a solid square hits its top (height 0). A ray into a hole goes on down, drifting
sideways by depth * |cell - S| / S_z (under 1 mm from 1000 m up), and hits the hole floor
(-void_depth, valid False) unless it meets a wall of a neighbouring solid square first (then
the height of that point on the wall). The robot is never in the scene, so it never occludes.

Two ways to cast them (HeightmapConfig.method), tested to agree:
- 'grid' (default): the rays traced through the terrain's own solid/void grid in closed form
  (top, or the first wall crossing, or the floor), for all cells at once in numpy.
- 'rays': MuJoCo's mj_multiRay (one origin, all directions) against terrain-only MuJoCo
  models, one per `region_size` square of the terrain, each holding the terrain boxes within
  reach of a scan whose base is in that square (built on first use, then cached).
  mj_multiRay costs about 7 ns per ray and geom.
The two agree to 1e-9 m: on a top MuJoCo's ray distance is 1 within rounding, where 'grid'
gives 0 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.constants import NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_common.params import check_ranges, param
from gaitnet_common.types import HeightMap
import mujoco
import numpy as np

from gaitnet_sim.terrain import Terrain

METHODS = ('grid', 'rays')  # HeightmapConfig.method


@dataclass
class HeightmapConfig:
    """Height scanner layout (the thesis' code: 25 x 25 cells at 0.015 m per leg)."""

    rows: int = param(25, 'Cells along the yaw-aligned base x axis.', lo=1)
    cols: int = param(25, 'Cells along the yaw-aligned base y axis.', lo=1)
    resolution: float = param(
        0.015,
        'Cell pitch, m (a 0.36 m square patch per leg).', lo=0.0, lo_open=True)
    source_height: float = param(
        1000.0,
        'Height of the common ray origin above the base, m; higher = more vertical rays.',
        lo=1.0, lo_open=True)
    method: str = param(
        'grid',
        "How the rays are cast: 'grid' (traced through the terrain grid) or 'rays' (MuJoCo).",
        choices=METHODS)

    def validate(self) -> None:
        check_ranges(self, 'heightmap ')

    def cell_offsets(self) -> np.ndarray:
        """(rows, cols, 2) offsets of the cells from the patch centre, yaw-aligned frame, m."""
        dx = (np.arange(self.rows) - (self.rows - 1) / 2) * self.resolution
        dy = (np.arange(self.cols) - (self.cols - 1) / 2) * self.resolution
        return np.stack(np.meshgrid(dx, dy, indexing='ij'), axis=-1)


class HeightScanner:
    """Casts the per-leg patches over one terrain; models and buffers are built once."""

    def __init__(self, cfg: HeightmapConfig, terrain: Terrain, region_size: float = 1.0) -> None:
        cfg.validate()
        self.cfg = cfg
        self.terrain = terrain
        self.region_size = region_size
        self.nominal = np.array(NOMINAL_FOOT_XY)  # (4, 2)
        # Yaw-aligned (x, y) of every cell of every leg: (4 * rows * cols, 2).
        local = self.nominal[:, None, None, :] + cfg.cell_offsets()[None]
        self.local = local.reshape(-1, 2)
        self.n = self.local.shape[0]
        # Farthest a cell can be from the base, whatever the yaw, plus a cell of margin.
        self.reach = float(np.linalg.norm(self.local, axis=1).max()) + terrain.cell_size
        self._boxes: tuple[np.ndarray, np.ndarray] | None = None  # 'rays': centres, halves
        self._regions: dict[tuple[int, int], tuple[mujoco.MjModel, mujoco.MjData]] = {}
        self.vec = np.zeros((self.n, 3))
        self.geomid = np.zeros(self.n, dtype=np.int32)
        self.dist = np.zeros(self.n)

    def _region(self, x: float, y: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The terrain-only model for a base at (x, y): boxes within reach of the region."""
        key = (int(np.floor(x / self.region_size)), int(np.floor(y / self.region_size)))
        if key not in self._regions:
            lo = np.array(key, dtype=float) * self.region_size - self.reach
            hi = lo + self.region_size + 2 * self.reach
            if self._boxes is None:
                boxes = self.terrain.boxes()
                self._boxes = (np.array([b.center for b in boxes]).reshape(-1, 3),
                               np.array([b.half_size for b in boxes]).reshape(-1, 3))
            box_center, box_half = self._boxes
            c, h = box_center[:, :2], box_half[:, :2]
            near = np.all((c + h >= lo) & (c - h <= hi), axis=1)
            spec = mujoco.MjSpec()
            for center, half in zip(box_center[near], box_half[near]):
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=center.tolist(),
                                        size=half.tolist())
            # Size 0: an unbounded plane for ray casts (a sized plane ends at its edges).
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
                                    pos=[0.0, 0.0, -self.terrain.void_depth])
            model = spec.compile()
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)  # geom poses for the ray casts
            self._regions[key] = (model, data)
        return self._regions[key]

    def scan(self, base_pos: np.ndarray, yaw: float, tick: int = 0) -> HeightMap:
        """Measure the patches for a base at world `base_pos` with heading `yaw`."""
        cfg = self.cfg
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s], [s, c]])
        xy = base_pos[:2] + self.local @ rot.T  # world xy of each cell
        source = np.array([base_pos[0], base_pos[1], base_pos[2] + cfg.source_height])
        depth = self.terrain.void_depth
        if cfg.method == 'grid':
            z = self._trace(xy, source)
        else:
            z = self._cast(xy, source, base_pos)
        shape = (NUM_LEGS, cfg.rows, cfg.cols)
        heights = z.astype(np.float32).reshape(shape)
        valid = (z > -depth / 2).reshape(shape)
        centers = base_pos[:2] + self.nominal @ rot.T
        return HeightMap(heights=heights, valid=valid, centers=centers, yaw=float(yaw),
                         resolution=cfg.resolution, tick=tick)

    def _cast(self, xy: np.ndarray, source: np.ndarray, base_pos: np.ndarray) -> np.ndarray:
        """Heights of the rays from `source` to the cells `xy` (at z = 0), by MuJoCo."""
        # Unnormalised directions: dist is then in units of the vector, hit = source + dist*vec.
        self.vec[:, 0:2] = xy - source[:2]
        self.vec[:, 2] = -source[2]
        model, data = self._region(float(base_pos[0]), float(base_pos[1]))
        mujoco.mj_multiRay(model, data, source, self.vec.reshape(-1), None, True, -1,
                           self.geomid, self.dist, None, self.n, mujoco.mjMAXVAL)
        hit = self.geomid >= 0
        return np.where(hit, source[2] + self.dist * self.vec[:, 2], -self.terrain.void_depth)

    def _trace(self, xy: np.ndarray, source: np.ndarray) -> np.ndarray:
        """Heights of the same rays traced through the terrain grid.

        Below z = 0 a ray is at xy + s d (d = xy - source xy) when it is at z = -s S_z; it
        reaches the floor at s_end = depth / S_z. Between, it crosses grid lines: at the
        first crossing into a solid square it hits that square's wall, at z = -s S_z.
        """
        terrain = self.terrain
        cs, depth, sz = terrain.cell_size, terrain.void_depth, source[2]
        z = np.zeros(xy.shape[0])
        # The cells under the points (as Terrain.cell_index).
        qx, qy = (xy[:, 0] - terrain.origin[0]) / cs, (xy[:, 1] - terrain.origin[1]) / cs
        fx, fy = np.floor(qx), np.floor(qy)
        i, j = fx.astype(np.int64), fy.astype(np.int64)
        solid = self._solid(i, j)
        # A box's top is closed: a point on a grid line (or corner) is on the top of every
        # square that has that edge, so the squares below the line count too.
        on_x, on_y = qx == fx, qy == fy
        e = np.flatnonzero(on_x | on_y)
        if e.size:
            i_lo, j_lo = i - on_x, j - on_y
            solid[e] |= (self._solid(i_lo[e], j[e]) | self._solid(i[e], j_lo[e])
                         | self._solid(i_lo[e], j_lo[e]))
        falling = np.flatnonzero(~solid)  # rays that go on below z = 0
        z[falling] = -depth
        if falling.size == 0:
            return z
        d = xy[falling] - source[:2]
        p = xy[falling]
        ci, cj = i[falling], j[falling]
        s_end = depth / sz
        step_i, step_j = np.sign(d[:, 0]).astype(np.int64), np.sign(d[:, 1]).astype(np.int64)
        with np.errstate(divide='ignore', invalid='ignore'):
            # s of the next x and y grid line along the ray, and the s between two lines.
            x_line = terrain.origin[0] + (ci + (step_i > 0)) * cs
            y_line = terrain.origin[1] + (cj + (step_j > 0)) * cs
            s_x = np.where(step_i != 0, (x_line - p[:, 0]) / d[:, 0], np.inf)
            s_y = np.where(step_j != 0, (y_line - p[:, 1]) / d[:, 1], np.inf)
            ds_x = np.where(step_i != 0, cs / np.abs(d[:, 0]), np.inf)
            ds_y = np.where(step_j != 0, cs / np.abs(d[:, 1]), np.inf)
        # A ray that runs along a grid line (d = 0 across it) touches the squares on both
        # sides: the one below the line is checked too.
        grazing = False
        if e.size:
            graze_i = (step_i == 0) & on_x[falling]
            graze_j = (step_j == 0) & on_y[falling]
            grazing = bool(graze_i.any() or graze_j.any())
        live = np.ones(falling.size, dtype=bool)
        while True:
            live &= np.minimum(s_x, s_y) < s_end
            if not live.any():
                return z
            k = np.flatnonzero(live)
            across_x = s_x[k] <= s_y[k]
            s_cross = np.where(across_x, s_x[k], s_y[k])
            ci[k] += np.where(across_x, step_i[k], 0)
            cj[k] += np.where(across_x, 0, step_j[k])
            s_x[k] += np.where(across_x, ds_x[k], 0.0)
            s_y[k] += np.where(across_x, 0.0, ds_y[k])
            hit = self._solid(ci[k], cj[k])
            if grazing:
                hit |= (self._solid(ci[k] - graze_i[k], cj[k])
                        | self._solid(ci[k], cj[k] - graze_j[k]))
            z[falling[k[hit]]] = -s_cross[hit] * sz
            live[k[hit]] = False

    def _solid(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether grid cells (i, j) are solid (False outside the grid)."""
        nx, ny = self.terrain.shape
        ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        out = np.zeros(i.shape, dtype=bool)
        out[ok] = self.terrain.solid[i[ok], j[ok]]
        return out
