"""Episode terminations with the thesis' names (Appendix A.2).

time_out and terrain_out_of_bounds are time-outs: the episode ends without a failure (no
is_terminated penalty; in the evaluation a time-out counts as survival). The other three are
failures. When several fire on the same tick, a failure is reported before a time-out.

One more failure, not in the thesis: physics_unstable, when MuJoCo met a NaN/huge qpos, qvel
or qacc. MuJoCo then resets the data to the model's qpos0 by itself, which would otherwise
look like a robot teleported to the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.constants import FOOT_RADIUS
import numpy as np

TIME_OUT = 'time_out'
BAD_ORIENTATION = 'bad_orientation'
ROOT_HEIGHT = 'root_height_below_minimum'
OUT_OF_BOUNDS = 'terrain_out_of_bounds'
FOOT_IN_VOID = 'foot_in_void'
PHYSICS_UNSTABLE = 'physics_unstable'
TIME_OUT_REASONS: tuple[str, ...] = (TIME_OUT, OUT_OF_BOUNDS)


@dataclass
class TerminationConfig:
    """Termination thresholds (the thesis names the terms, not the values: chosen here)."""

    max_tilt: float = 1.0
    """bad_orientation: angle between base z and world z above which the robot has fallen,
    rad (57 deg; well past the controller's own 0.5 rad roll/pitch safety stop)."""
    min_base_height: float = 0.12
    """root_height_below_minimum: base z below this, m (standing ~0.28 m, belly ~0.07 m;
    every solid surface is at z = 0, so world z is the height above the surface)."""
    foot_void_margin: float = 0.02
    """foot_in_void: a foot centre below z = -(foot radius + this), m, is inside a hole: a
    foot on a solid top never sinks more than a few mm."""
    out_of_bounds_buffer: float = 0.0
    """terrain_out_of_bounds: fire this far inside the terrain's task area, m."""
    enabled: tuple[str, ...] = (TIME_OUT, BAD_ORIENTATION, ROOT_HEIGHT, OUT_OF_BOUNDS,
                                FOOT_IN_VOID)
    """Which terms are checked."""

    def validate(self) -> None:
        known = {TIME_OUT, BAD_ORIENTATION, ROOT_HEIGHT, OUT_OF_BOUNDS, FOOT_IN_VOID}
        unknown = set(self.enabled) - known
        if unknown:
            raise ValueError(f'unknown termination terms {sorted(unknown)}; '
                             f'known: {sorted(known)}')
        if not 0.0 < self.max_tilt <= np.pi:
            raise ValueError(f'max_tilt = {self.max_tilt} rad must be in (0, pi]')
        if self.foot_void_margin < 0.0:
            raise ValueError(f'foot_void_margin = {self.foot_void_margin} must be >= 0')

    @property
    def foot_void_z(self) -> float:
        """World z below which a foot centre is in a void, m."""
        return -(FOOT_RADIUS + self.foot_void_margin)


@dataclass(frozen=True)
class Termination:
    """Whether the episode ended at this tick and why.

    terminated: a failure (bad_orientation, root_height_below_minimum, foot_in_void).
    time_out: ended without failure (time_out, terrain_out_of_bounds).
    reason: the term's name, None while running.
    """

    terminated: bool = False
    time_out: bool = False
    reason: str | None = None

    @property
    def done(self) -> bool:
        return self.terminated or self.time_out


RUNNING = Termination()


def check(cfg: TerminationConfig, elapsed: bool, base_pos: np.ndarray,
          gravity_base: np.ndarray, foot_z: np.ndarray, out_of_bounds: bool,
          unstable: bool = False) -> Termination:
    """Evaluate the enabled terms, failures first.

    elapsed: the episode duration has passed; gravity_base: unit gravity in the base frame;
    foot_z: (4,) world z of the foot centres; out_of_bounds: base left the task area;
    unstable: MuJoCo reported a bad qpos/qvel/qacc since the reset (always checked).
    """
    if unstable:
        return Termination(terminated=True, reason=PHYSICS_UNSTABLE)
    on = cfg.enabled
    if FOOT_IN_VOID in on and bool(np.any(foot_z < cfg.foot_void_z)):
        return Termination(terminated=True, reason=FOOT_IN_VOID)
    # Base z axis in world vs world z: cos(angle) = -gravity_base_z.
    if BAD_ORIENTATION in on and float(-gravity_base[2]) < np.cos(cfg.max_tilt):
        return Termination(terminated=True, reason=BAD_ORIENTATION)
    if ROOT_HEIGHT in on and float(base_pos[2]) < cfg.min_base_height:
        return Termination(terminated=True, reason=ROOT_HEIGHT)
    if OUT_OF_BOUNDS in on and out_of_bounds:
        return Termination(time_out=True, reason=OUT_OF_BOUNDS)
    if TIME_OUT in on and elapsed:
        return Termination(time_out=True, reason=TIME_OUT)
    return RUNNING
