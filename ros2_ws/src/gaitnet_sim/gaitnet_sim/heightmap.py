"""Per-leg terrain height patches measured with MuJoCo ray casts (the thesis' height scanner).

Each leg's patch is `rows x cols` cells of `resolution` m centred on the leg's nominal foot
position (constants.NOMINAL_FOOT_XY) in the yaw-aligned base frame. Cell (r, c) of leg l lies
at centre_l + R(yaw) ((r - (rows-1)/2) res, (c - (cols-1)/2) res): rows along the yaw-aligned
x axis, columns along y (the convention of types.HeightMap and msg/HeightMap.msg).

All rays of one scan leave a single point high above the robot (mujoco.mj_multiRay casts from
one point) towards each cell at z = 0. From that height a ray into a hole drifts sideways by
under 0.1 mm before it reaches the hole floor, so it hits the floor (height -void_depth,
valid False) unless the cell lies within that distance of a wall.

mj_multiRay costs about 7 ns per ray and geom, so the rays are not cast in the simulation
model: the scanner keeps small terrain-only MuJoCo models, one per `region_size` square of
the terrain, each holding the terrain boxes within reach of a scan whose base is in that
square (built on first use, then cached). The robot is never in them, so it never occludes.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.constants import NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_common.types import HeightMap
import mujoco
import numpy as np

from gaitnet_sim.terrain import Terrain


@dataclass
class HeightmapConfig:
    """Height scanner layout (the thesis' code: 25 x 25 cells at 0.015 m per leg)."""

    rows: int = 25
    """Cells along the yaw-aligned base x axis."""
    cols: int = 25
    """Cells along the yaw-aligned base y axis."""
    resolution: float = 0.015
    """Cell pitch, m (a 0.36 m square patch per leg)."""
    source_height: float = 1000.0
    """Height of the common ray origin above the base, m; higher = more vertical rays."""

    def validate(self) -> None:
        if self.rows < 1 or self.cols < 1:
            raise ValueError(f'heightmap needs >= 1x1 cells, got {self.rows}x{self.cols}')
        if not self.resolution > 0.0:
            raise ValueError(f'heightmap resolution {self.resolution} must be > 0')
        if not self.source_height > 1.0:
            raise ValueError(f'heightmap source_height {self.source_height} must be > 1 m')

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
        boxes = terrain.boxes()
        self._box_center = np.array([b.center for b in boxes]).reshape(-1, 3)
        self._box_half = np.array([b.half_size for b in boxes]).reshape(-1, 3)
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
            c, h = self._box_center[:, :2], self._box_half[:, :2]
            near = np.all((c + h >= lo) & (c - h <= hi), axis=1)
            spec = mujoco.MjSpec()
            for center, half in zip(self._box_center[near], self._box_half[near]):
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
        # Unnormalised directions: dist is then in units of the vector, hit = source + dist*vec.
        self.vec[:, 0:2] = xy - source[:2]
        self.vec[:, 2] = -source[2]
        model, data = self._region(float(base_pos[0]), float(base_pos[1]))
        mujoco.mj_multiRay(model, data, source, self.vec.reshape(-1), None, True, -1,
                           self.geomid, self.dist, None, self.n, mujoco.mjMAXVAL)
        hit = self.geomid >= 0
        depth = self.terrain.void_depth
        z = np.where(hit, source[2] + self.dist * self.vec[:, 2], -depth)
        shape = (NUM_LEGS, cfg.rows, cfg.cols)
        heights = z.astype(np.float32).reshape(shape)
        valid = (hit & (z > -depth / 2)).reshape(shape)
        centers = base_pos[:2] + self.nominal @ rot.T
        return HeightMap(heights=heights, valid=valid, centers=centers, yaw=float(yaw),
                         resolution=cfg.resolution, tick=tick)
