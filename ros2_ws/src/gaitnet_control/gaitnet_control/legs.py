"""Leg state machine: which legs swing, where to, for how long; validates footstep actions.

A leg is either in stance or in one swing. A swing starts from a valid FootstepAction and
ends on its timer, or earlier when the foot reports contact after `early_contact_phase` of
the swing (a foot that meets the ground late in its descent is not pushed further down).
At touchdown the foot's world position is recorded against the pinned target, for the
landing-error statistics.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

from gaitnet_common.constants import LEG_NAMES, NO_ACTION, NUM_LEGS
from gaitnet_common.types import FootstepAction
import numpy as np


@dataclass
class LegConfig:
    """Rules a footstep action must satisfy, and how swings end."""

    max_offset: float = 0.25  # m, largest |dx| and |dy| from the nominal foot position
    min_duration: float = 0.1  # s, shortest swing
    max_duration: float = 0.3  # s, longest swing
    max_swing_legs: int = 2  # legs allowed in swing at once
    min_stance_legs: int = 2  # legs that must stay in stance
    early_contact_phase: float = 0.6  # contact after this swing fraction ends it (>1: never)
    history: int = 4096  # touchdowns kept for the landing-error statistics


@dataclass
class Swing:
    """One leg's swing in progress (world frame)."""

    leg: int
    duration: float  # s
    start_pos: np.ndarray  # (3,) foot position at lift-off, m
    target: np.ndarray  # (3,) pinned touchdown target (foot sphere centre), m
    elapsed: float = 0.0  # s since lift-off

    @property
    def phase(self) -> float:
        return min(self.elapsed / self.duration, 1.0)

    @property
    def remaining(self) -> float:
        return max(self.duration - self.elapsed, 0.0)


@dataclass
class Touchdown:
    """Where a swing ended compared to where it was sent."""

    leg: int
    time: float  # s, state time of touchdown
    target: np.ndarray  # (3,) world, m
    position: np.ndarray  # (3,) measured foot position at touchdown, world, m
    early: bool  # ended by contact before its timer

    @property
    def error_xy(self) -> float:
        return float(np.linalg.norm(self.position[:2] - self.target[:2]))


class LegStateMachine:
    """Swing/stance state of the four legs."""

    def __init__(self, cfg: LegConfig) -> None:
        self.cfg = cfg
        self.swings: list[Swing | None] = [None] * NUM_LEGS
        self.accepted = 0
        self.rejected = 0
        self.last_reject_reason = ''
        self.touchdowns: deque[Touchdown] = deque(maxlen=cfg.history)

    def reset(self) -> None:
        """All legs to stance (counters and landing history are kept)."""
        self.swings = [None] * NUM_LEGS

    def in_swing(self) -> np.ndarray:
        return np.array([s is not None for s in self.swings])

    def remaining(self) -> np.ndarray:
        return np.array([0.0 if s is None else s.remaining for s in self.swings])

    def check(self, action: FootstepAction, walking: bool,
              pending: tuple[int, ...] = ()) -> str | None:
        """None if `action` may start now, else the reason it is rejected.

        `pending` lists legs of actions already accepted but not yet started.
        """
        cfg = self.cfg
        leg = action.leg
        if isinstance(leg, bool) or not isinstance(leg, (int, np.integer)):
            return f'leg must be an integer, got {leg!r}'
        if leg != NO_ACTION and not 0 <= leg < NUM_LEGS:
            return f'leg {leg} out of range (-1 = none, 0..3 = FL, FR, RL, RR)'
        values = (action.dx, action.dy, action.duration)
        if not all(isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v)
                   for v in values):
            return 'dx, dy and duration must be finite numbers'
        if abs(action.dx) > cfg.max_offset or abs(action.dy) > cfg.max_offset:
            return (f'offset ({action.dx:.3f}, {action.dy:.3f}) m exceeds '
                    f'{cfg.max_offset:.3f} m')
        # 1e-6 s of slack: a duration of exactly 0.3 s arrives as float32 0.30000001.
        if not cfg.min_duration - 1e-6 <= action.duration <= cfg.max_duration + 1e-6:
            return (f'duration {action.duration:.3f} s outside '
                    f'[{cfg.min_duration}, {cfg.max_duration}] s')
        if not walking:
            return 'controller is not in WALK mode'
        if self.swings[leg] is not None or leg in pending:
            return f'leg {LEG_NAMES[leg]} is already in swing'
        busy = int(self.in_swing().sum()) + len(pending)
        if busy >= cfg.max_swing_legs:
            return f'{busy} legs already in swing (max {cfg.max_swing_legs})'
        if NUM_LEGS - busy - 1 < cfg.min_stance_legs:
            return f'fewer than {cfg.min_stance_legs} legs would remain in stance'
        return None

    def record(self, reason: str | None) -> None:
        """Count an accepted (reason None) or rejected action."""
        if reason is None:
            self.accepted += 1
        else:
            self.rejected += 1
            self.last_reject_reason = reason

    def start(self, leg: int, duration: float, start_pos: np.ndarray,
              target: np.ndarray) -> None:
        self.swings[leg] = Swing(leg, float(duration), np.array(start_pos, dtype=float),
                                 np.array(target, dtype=float))

    def advance(self, dt: float, contact: np.ndarray, foot_pos: np.ndarray,
                now: float) -> list[Touchdown]:
        """Advance swing timers by dt; end finished swings and return their touchdowns."""
        ended = []
        for leg, swing in enumerate(self.swings):
            if swing is None:
                continue
            swing.elapsed += dt
            timer_done = swing.elapsed >= swing.duration - 1e-9
            early = (not timer_done and bool(contact[leg])
                     and swing.phase >= self.cfg.early_contact_phase)
            if timer_done or early:
                td = Touchdown(leg, now, swing.target.copy(), foot_pos[leg].copy(), early)
                self.touchdowns.append(td)
                ended.append(td)
                self.swings[leg] = None
        return ended

    def landing_errors(self) -> np.ndarray:
        """Horizontal landing errors of the recorded touchdowns, m."""
        return np.array([td.error_xy for td in self.touchdowns])
