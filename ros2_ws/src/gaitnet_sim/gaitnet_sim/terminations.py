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
import math

from gaitnet_common.constants import FOOT_RADIUS
from gaitnet_common.params import check_ranges, param
import numpy as np

TIME_OUT = 'time_out'
BAD_ORIENTATION = 'bad_orientation'
ROOT_HEIGHT = 'root_height_below_minimum'
OUT_OF_BOUNDS = 'terrain_out_of_bounds'
FOOT_IN_VOID = 'foot_in_void'
PHYSICS_UNSTABLE = 'physics_unstable'
TIME_OUT_REASONS: tuple[str, ...] = (TIME_OUT, OUT_OF_BOUNDS)


TERMS: tuple[str, ...] = (TIME_OUT, BAD_ORIENTATION, ROOT_HEIGHT, OUT_OF_BOUNDS, FOOT_IN_VOID)


@dataclass
class TerminationConfig:
    """Termination thresholds (the thesis names the terms, not the values: chosen here)."""

    max_tilt: float = param(
        1.0,
        'bad_orientation: angle between base z and world z above which the robot has fallen, rad '
        "(57 deg; well past the controller's own 0.5 rad roll/pitch safety stop).",
        lo=0.0, hi=math.pi, lo_open=True)
    min_base_height: float = param(
        0.12,
        'root_height_below_minimum: base z below this, m (standing ~0.28 m, belly ~0.07 m; every '
        'solid surface is at z = 0, so world z is the height above the surface).', lo=0.0)
    foot_void_margin: float = param(
        0.02,
        'foot_in_void: a foot centre below z = -(foot radius + this), m, is inside a hole: a foot'
        ' on a solid top never sinks more than a few mm.', lo=0.0)
    out_of_bounds_buffer: float = param(
        0.0,
        "terrain_out_of_bounds: fire this far inside the terrain's task area, m.", lo=0.0)
    enabled: tuple[str, ...] = param(
        (TIME_OUT, BAD_ORIENTATION, ROOT_HEIGHT, OUT_OF_BOUNDS, FOOT_IN_VOID),
        'Which terms are checked.', choices=TERMS)

    def validate(self) -> None:
        unknown = set(self.enabled) - set(TERMS)
        if unknown:
            raise ValueError(f'unknown termination terms {sorted(unknown)}; '
                             f'known: {sorted(TERMS)}')
        check_ranges(self)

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


# Codes of check_batch, in the order the terms are tested (failures first); 0 = running.
_CODES: tuple[Termination, ...] = (
    RUNNING,
    Termination(terminated=True, reason=PHYSICS_UNSTABLE),
    Termination(terminated=True, reason=FOOT_IN_VOID),
    Termination(terminated=True, reason=BAD_ORIENTATION),
    Termination(terminated=True, reason=ROOT_HEIGHT),
    Termination(time_out=True, reason=OUT_OF_BOUNDS),
    Termination(time_out=True, reason=TIME_OUT),
)


def check_batch(cfg: TerminationConfig, elapsed: np.ndarray, base_pos: np.ndarray,
                gravity_base: np.ndarray, foot_z: np.ndarray, out_of_bounds: np.ndarray,
                unstable: np.ndarray) -> np.ndarray:
    """The enabled terms of N robots at once: (N,) codes into `termination_of` (0 running).

    elapsed (N,) bool: the episode duration has passed; base_pos (N, 3) world;
    gravity_base (N, 3) unit gravity in the base frame; foot_z (N, 4) world z of the foot
    centres; out_of_bounds (N,) bool: base left the task area; unstable (N,) bool: MuJoCo
    reported a bad qpos/qvel/qacc since the reset (always checked). When several terms
    fire, the first in _CODES order (failures before time-outs) is reported.
    """
    on = cfg.enabled
    tests = (
        np.asarray(unstable, dtype=bool),
        (FOOT_IN_VOID in on) & np.any(np.asarray(foot_z) < cfg.foot_void_z, axis=-1),
        # Base z axis in world vs world z: cos(angle) = -gravity_base_z.
        (BAD_ORIENTATION in on) & (-np.asarray(gravity_base)[:, 2] < np.cos(cfg.max_tilt)),
        (ROOT_HEIGHT in on) & (np.asarray(base_pos)[:, 2] < cfg.min_base_height),
        (OUT_OF_BOUNDS in on) & np.asarray(out_of_bounds, dtype=bool),
        (TIME_OUT in on) & np.asarray(elapsed, dtype=bool),
    )
    codes = np.zeros(len(tests[0]), dtype=np.int8)
    for code in range(len(tests), 0, -1):  # the first term that fires wins
        codes[tests[code - 1]] = code
    return codes


def termination_of(code: int) -> Termination:
    """The Termination of a check_batch code."""
    return _CODES[int(code)]


def check(cfg: TerminationConfig, elapsed: bool, base_pos: np.ndarray,
          gravity_base: np.ndarray, foot_z: np.ndarray, out_of_bounds: bool,
          unstable: bool = False) -> Termination:
    """Evaluate the enabled terms of one robot, failures first (check_batch with N = 1).

    elapsed: the episode duration has passed; gravity_base: unit gravity in the base frame;
    foot_z: (4,) world z of the foot centres; out_of_bounds: base left the task area;
    unstable: MuJoCo reported a bad qpos/qvel/qacc since the reset (always checked).
    """
    code = check_batch(cfg, np.array([elapsed]), np.asarray(base_pos)[None],
                       np.asarray(gravity_base)[None], np.asarray(foot_z)[None],
                       np.array([out_of_bounds]), np.array([unstable]))[0]
    return _CODES[code]
