"""A scripted footstep planner: fixed leg sequences, Raibert-style footholds, void avoidance.

Called at the planner rate with (state, command u, controller status), it returns one
FootstepAction per call (or a no-action) like the learned planner does. Patterns:

- 'crawl': one leg at a time in the order RL, FL, RR, FR; the next leg starts when no leg
  is in swing.
- 'diagonal': diagonal pairs (FL + RR, then FR + RL); the second leg of a pair starts one
  planner tick after the first, so two legs swing at once; the next pair starts when both
  are down.
- 'free': no fixed sequence (acyclic). When no leg is in swing, the stance leg whose foot
  lags its next foothold the most steps (legs whose lift-off would leave the base more than
  `free_min_margin` outside the triangle of the other three feet wait, unless every leg
  would); while one leg is in swing past `free_overlap_phase` of its swing, its diagonal
  partner may lift off too when it is the leg that lags most, so two legs are in swing at
  times. Swing durations shorten with the commanded speed (`free_duration_slope`).

Footholds: the foot is placed where its nominal position will be at mid-stance, given the
commanded linear and yaw velocity (so turning in place rotates footholds about the body
centre), plus a Raibert feedback term on the velocity error. When a void query is given,
the target moves to the nearest point whose foot disc (foot radius + margin) is all solid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

from gaitnet_common.constants import FL, FOOT_RADIUS, FR, NOMINAL_FOOT_XY, PLANNER_DT, RL, RR
from gaitnet_common.geometry import heightmap_cells, mat_to_rpy, quat_to_mat, support_margins
from gaitnet_common.types import FootstepAction, HeightMap, RobotState
import numpy as np

PATTERNS: dict[str, tuple[tuple[int, ...], ...]] = {
    'crawl': ((RL,), (FL,), (RR,), (FR,)),
    'diagonal': ((FL, RR), (FR, RL)),
    'free': ((FL,), (FR,), (RL,), (RR,)),  # no sequence: only its cycle time (4 swings) is used
}

VoidQuery = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (x, y) world -> bool arrays


@dataclass
class ScriptedConfig:
    """Parameters of the scripted planner."""

    pattern: str = 'crawl'  # 'crawl' or 'diagonal'
    swing_duration: float = 0.24  # s
    planner_dt: float = PLANNER_DT  # s between calls
    raibert_gain: float = 0.05  # s, foothold shift per m/s of velocity error
    max_offset: float = 0.2  # m, clamp of |dx| and |dy|
    foot_margin: float = 0.01  # m, clearance from a void edge beyond the foot radius
    search_radius: float = 0.12  # m, how far a foothold may move off a void
    search_step: float = 0.01  # m, grid pitch of that search
    # 'free' pattern only:
    free_min_margin: float = -0.03  # m, static support margin a lift-off needs (see above)
    free_overlap_phase: float = 0.5  # share of a swing after which its diagonal partner may lift
    free_overlap_lag: float = 0.02  # m, lag the partner needs to lift off early
    free_duration_slope: float = 0.2  # s per m/s: duration = swing_duration - slope * |v_cmd|
    free_min_duration: float = 0.18  # s


def heightmap_void_query(hm: HeightMap) -> VoidQuery:
    """A void query from a HeightMap: True where the nearest cell is invalid or off-patch."""
    def is_void(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r, k, inside = heightmap_cells(hm, x, y)
        legs = np.broadcast_to(np.arange(r.shape[0]).reshape((-1,) + (1,) * (r.ndim - 1)),
                               r.shape)
        ok = np.zeros(r.shape, dtype=bool)
        ok[inside] = hm.valid[legs[inside], r[inside], k[inside]]
        return ~ok.any(axis=0)

    return is_void


class ScriptedPlanner:
    """Emits FootstepActions from a fixed pattern; one instance per robot."""

    def __init__(self, cfg: ScriptedConfig | None = None,
                 is_void: VoidQuery | None = None) -> None:
        self.cfg = cfg or ScriptedConfig()
        if self.cfg.pattern not in PATTERNS:
            raise ValueError(f'unknown pattern {self.cfg.pattern!r}; use one of {list(PATTERNS)}')
        self.groups = PATTERNS[self.cfg.pattern]
        self.is_void = is_void
        self._group = 0
        self._member = 0
        self._lift = np.full(4, math.nan)  # 'free': planner time of each leg's lift-off
        self._duration = np.zeros(4)  # 'free': commanded duration of that swing
        # Search offsets sorted by distance, nearest first.
        n = int(round(self.cfg.search_radius / self.cfg.search_step))
        g = np.arange(-n, n + 1) * self.cfg.search_step
        ox, oy = np.meshgrid(g, g, indexing='ij')
        d = np.hypot(ox, oy).ravel()
        keep = d <= self.cfg.search_radius + 1e-9
        order = np.argsort(d[keep], kind='stable')
        self._offsets = np.stack([ox.ravel()[keep], oy.ravel()[keep]], axis=1)[order]
        ang = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
        self._ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)

    def reset(self) -> None:
        self._group = 0
        self._member = 0
        self._lift[:] = math.nan
        self._duration[:] = 0.0

    def cycle_time(self) -> float:
        """Time of one full pattern cycle, s (swings rounded up to planner ticks)."""
        ticks = math.ceil(self.cfg.swing_duration / self.cfg.planner_dt - 1e-9)
        group_time = (ticks + max(len(g) for g in self.groups) - 1) * self.cfg.planner_dt
        return len(self.groups) * group_time

    def __call__(self, state: RobotState, u: np.ndarray, status: object) -> FootstepAction:
        if getattr(status, 'mode', 'WALK') != 'WALK':
            self.reset()
            return FootstepAction()
        in_swing = np.asarray(status.in_swing, dtype=bool)
        if self.cfg.pattern == 'free':
            return self._free_step(state, np.asarray(u, dtype=float), in_swing)
        group = self.groups[self._group]
        if self._member == 0 and in_swing.any():
            return FootstepAction()
        leg = group[self._member]
        if in_swing[leg]:
            return FootstepAction()
        self._member += 1
        if self._member >= len(group):
            self._member = 0
            self._group = (self._group + 1) % len(self.groups)
        dx, dy = self.foothold(state, np.asarray(u, dtype=float), leg)
        return FootstepAction(leg=leg, dx=dx, dy=dy, duration=self.cfg.swing_duration)

    def _free_step(self, state: RobotState, u: np.ndarray,
                   in_swing: np.ndarray) -> FootstepAction:
        """The 'free' pattern: the leg that lags its foothold most, see the module docstring."""
        cfg = self.cfg
        now = float(state.time)
        self._lift[~in_swing] = math.nan
        swinging = np.flatnonzero(in_swing)
        if swinging.size >= 2:
            return FootstepAction()
        targets = {leg: self.foothold(state, u, leg) for leg in range(4) if not in_swing[leg]}
        feet = np.asarray(state.foot_pos_base, dtype=float)[:, :2]
        lag = {leg: float(np.hypot(*(np.array(NOMINAL_FOOT_XY[leg]) + t - feet[leg])))
               for leg, t in targets.items()}
        duration = max(cfg.free_min_duration,
                       cfg.swing_duration - cfg.free_duration_slope * float(np.hypot(*u[:2])))
        if swinging.size == 1:
            s = int(swinging[0])
            partner = 3 - s  # FL <-> RR, FR <-> RL
            lifted = self._lift[s]
            phase = (now - lifted) / self._duration[s] if math.isfinite(lifted) else 0.0
            if (phase < cfg.free_overlap_phase or max(lag, key=lag.get) != partner
                    or lag[partner] < cfg.free_overlap_lag):
                return FootstepAction()
            leg = partner
        else:
            rot = quat_to_mat(state.base_quat)
            world = state.base_pos[:2] + (rot[:2, :2] @ feet.T).T
            margins = support_margins(state.base_pos[:2], world)
            ok = [leg for leg in lag if margins[leg] >= cfg.free_min_margin]
            if ok:
                leg = max(ok, key=lag.get)
            else:
                leg = int(np.argmax(margins))
        self._lift[leg] = now
        self._duration[leg] = duration
        dx, dy = targets[leg]
        return FootstepAction(leg=leg, dx=dx, dy=dy, duration=duration)

    def foothold(self, state: RobotState, u: np.ndarray, leg: int) -> tuple[float, float]:
        """(dx, dy) from the nominal foot, yaw-aligned base frame."""
        cfg = self.cfg
        rot = quat_to_mat(state.base_quat)
        yaw = mat_to_rpy(rot)[2]
        c, s = math.cos(yaw), math.sin(yaw)
        v_world = rot @ state.base_lin_vel
        v_yaw = np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]])
        stance = self.cycle_time() - cfg.swing_duration
        lead = cfg.swing_duration + 0.5 * stance  # s from lift-off to mid-stance
        nominal = np.array(NOMINAL_FOOT_XY[leg])
        dpsi = u[2] * lead
        cp, sp = math.cos(dpsi), math.sin(dpsi)
        rotated = np.array([cp * nominal[0] - sp * nominal[1], sp * nominal[0] + cp * nominal[1]])
        target = u[:2] * lead + rotated + cfg.raibert_gain * (v_yaw - u[:2])
        offset = np.clip(target - nominal, -cfg.max_offset, cfg.max_offset)
        if self.is_void is not None:
            base = state.base_pos[:2]
            world = base + np.array([[c, -s], [s, c]]) @ (nominal + offset)
            world = self._nearest_solid(world)
            local = np.array([[c, s], [-s, c]]) @ (world - base) - nominal
            offset = np.clip(local, -cfg.max_offset, cfg.max_offset)
        return float(offset[0]), float(offset[1])

    def _nearest_solid(self, xy: np.ndarray) -> np.ndarray:
        """Nearest point to xy whose foot disc is clear of voids (xy itself if none found)."""
        radius = FOOT_RADIUS + self.cfg.foot_margin
        cand = xy + self._offsets  # (K, 2)
        pts = cand[:, None, :] + radius * self._ring[None]  # (K, 8, 2)
        px = np.concatenate([cand[:, None, 0], pts[..., 0]], axis=1)
        py = np.concatenate([cand[:, None, 1], pts[..., 1]], axis=1)
        void = np.asarray(self.is_void(px, py), dtype=bool).any(axis=1)
        free = np.flatnonzero(~void)
        return cand[free[0]] if free.size else xy

