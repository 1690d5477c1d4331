"""Leg state machines: which legs swing, where to, for how long; validates footstep actions.

A leg is either in stance or in one swing. A swing starts from a valid FootstepAction and
ends on its timer, or earlier when the foot reports contact after `early_contact_phase` of
the swing (a foot that meets the ground late in its descent is not pushed further down).
At touchdown the foot's world position is recorded against the pinned target, for the
landing-error statistics. LegBatch holds the legs of N robots as (N, 4) arrays;
LegStateMachine is one robot's view of it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

from gaitnet_common.constants import (
    LEG_NAMES,
    NO_ACTION,
    NUM_LEGS,
)
from gaitnet_common.types import FootstepAction
import numpy as np


@dataclass
class LegConfig:
    """Rules a footstep action must satisfy, and how swings end. The rules come from
    ControllerConfig (its leg_config()), the one place of their defaults and ranges."""

    max_offset: float  # m, largest |dx| and |dy| from the nominal foot position
    min_duration: float  # s, shortest swing
    max_duration: float  # s, longest swing
    max_swing_legs: int  # legs allowed in swing at once
    min_stance_legs: int  # legs that must stay in stance
    early_contact_phase: float  # contact after this swing fraction ends it (>1: never)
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


def check_action(cfg: LegConfig, action: FootstepAction, walking: bool, in_swing: np.ndarray,
                 pending: tuple[int, ...] = ()) -> str | None:
    """None if `action` may start now on a robot whose legs swing as `in_swing` (4,) bool,
    else the reason it is rejected. `pending` lists legs of actions already accepted but not
    yet started."""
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
    if in_swing[leg] or leg in pending:
        return f'leg {LEG_NAMES[leg]} is already in swing'
    busy = int(np.count_nonzero(in_swing)) + len(pending)
    if busy >= cfg.max_swing_legs:
        return f'{busy} legs already in swing (max {cfg.max_swing_legs})'
    if NUM_LEGS - busy - 1 < cfg.min_stance_legs:
        return f'fewer than {cfg.min_stance_legs} legs would remain in stance'
    return None


class LegBatch:
    """Swing/stance state of the four legs of N robots, as (N, 4) arrays.

    A swing of robot i, leg l is in progress while in_swing[i, l]; its start_pos, target
    (world, m), duration and elapsed (s) are valid then. swing_count[i, l] counts the swings
    started (a caller detects a new swing by its change); swing_start_time is the state time
    of the latest lift-off. Touchdowns are kept per robot (landing-error statistics).
    """

    def __init__(self, n: int, cfg: LegConfig) -> None:
        self.n = n
        self.cfg = cfg
        self.in_swing = np.zeros((n, NUM_LEGS), dtype=bool)
        self.elapsed = np.zeros((n, NUM_LEGS))
        self.duration = np.ones((n, NUM_LEGS))  # s; 1 in stance (never divides by zero)
        self.start_pos = np.zeros((n, NUM_LEGS, 3))
        self.target = np.zeros((n, NUM_LEGS, 3))
        self.swing_count = np.zeros((n, NUM_LEGS), dtype=np.int64)
        self.swing_start_time = np.zeros((n, NUM_LEGS))
        self.accepted = np.zeros(n, dtype=np.int64)
        self.rejected = np.zeros(n, dtype=np.int64)
        self.last_reject_reason = [''] * n
        self.touchdowns: list[deque[Touchdown]] = [deque(maxlen=cfg.history) for _ in range(n)]

    # Per-robot arrays a snapshot copies (row i of each).
    ROW_ARRAYS = ('in_swing', 'elapsed', 'duration', 'start_pos', 'target', 'swing_count',
                  'swing_start_time', 'accepted', 'rejected')

    def reset(self, rows: np.ndarray | slice | int) -> None:
        """Legs of `rows` to stance (counters and landing history are kept)."""
        self.in_swing[rows] = False

    def phase(self) -> np.ndarray:
        """(N, 4) swing fraction done, 0..1; 0 in stance."""
        return np.where(self.in_swing, np.minimum(self.elapsed / self.duration, 1.0), 0.0)

    def remaining(self) -> np.ndarray:
        """(N, 4) s left of each swing; 0 in stance."""
        return np.where(self.in_swing, np.maximum(self.duration - self.elapsed, 0.0), 0.0)

    def check(self, i: int, action: FootstepAction, walking: bool,
              pending: tuple[int, ...] = ()) -> str | None:
        return check_action(self.cfg, action, walking, self.in_swing[i], pending)

    def record(self, i: int, reason: str | None) -> None:
        """Count an accepted (reason None) or rejected action of robot i."""
        if reason is None:
            self.accepted[i] += 1
        else:
            self.rejected[i] += 1
            self.last_reject_reason[i] = reason

    def start(self, i: int, leg: int, duration: float, start_pos: np.ndarray,
              target: np.ndarray, now: float = 0.0) -> None:
        self.in_swing[i, leg] = True
        self.elapsed[i, leg] = 0.0
        self.duration[i, leg] = float(duration)
        self.start_pos[i, leg] = start_pos
        self.target[i, leg] = target
        self.swing_count[i, leg] += 1
        self.swing_start_time[i, leg] = now

    def advance(self, rows: np.ndarray, dt: float, contact: np.ndarray, foot_pos: np.ndarray,
                now: np.ndarray) -> tuple[np.ndarray, list[tuple[int, Touchdown]]]:
        """Advance the swing timers of robots `rows` (k,) by dt; end finished swings.

        contact (k, 4) bool, foot_pos (k, 4, 3) world, now (k,) state times. Returns (k,)
        whether a swing of that robot ended, and the touchdowns as (robot, Touchdown).
        """
        sl = slice(None) if len(rows) == self.n else rows  # a slice is cheaper
        swing = self.in_swing[sl]
        if not swing.any():
            return np.zeros(len(rows), dtype=bool), []
        elapsed = np.where(swing, self.elapsed[sl] + dt, self.elapsed[sl])
        self.elapsed[sl] = elapsed
        duration = self.duration[sl]
        timer_done = swing & (elapsed >= duration - 1e-9)
        phase = np.minimum(elapsed / duration, 1.0)
        early = swing & ~timer_done & contact & (phase >= self.cfg.early_contact_phase)
        ended = timer_done | early
        events = []
        if not ended.any():
            return np.zeros(len(rows), dtype=bool), events
        for k, leg in zip(*np.nonzero(ended), strict=True):
            i = int(rows[k])
            td = Touchdown(int(leg), float(now[k]), self.target[i, leg].copy(),
                           foot_pos[k, leg].copy(), bool(early[k, leg]))
            self.touchdowns[i].append(td)
            self.in_swing[i, leg] = False
            events.append((i, td))
        return ended.any(axis=1), events

    def landing_errors(self, i: int) -> np.ndarray:
        """Horizontal landing errors of robot i's recorded touchdowns, m."""
        return np.array([td.error_xy for td in self.touchdowns[i]])


class LegStateMachine:
    """Swing/stance state of one robot's four legs: a view of row `row` of a LegBatch.

    `swings` gives one Swing object per swing in progress (the same object while it lasts,
    its `elapsed` kept current), for callers that follow swings by identity.
    """

    def __init__(self, cfg: LegConfig, batch: LegBatch | None = None, row: int = 0) -> None:
        self.cfg = cfg
        self.batch = batch if batch is not None else LegBatch(1, cfg)
        self.row = row
        self._swings: list[Swing | None] = [None] * NUM_LEGS
        self._counts = [-1] * NUM_LEGS

    @property
    def swings(self) -> list[Swing | None]:
        b, i = self.batch, self.row
        out: list[Swing | None] = [None] * NUM_LEGS
        for leg in range(NUM_LEGS):
            if not b.in_swing[i, leg]:
                continue
            swing = self._swings[leg]
            if swing is None or self._counts[leg] != b.swing_count[i, leg]:
                swing = Swing(leg, float(b.duration[i, leg]), b.start_pos[i, leg].copy(),
                              b.target[i, leg].copy())
                self._swings[leg] = swing
                self._counts[leg] = int(b.swing_count[i, leg])
            swing.elapsed = float(b.elapsed[i, leg])
            out[leg] = swing
        return out

    @property
    def touchdowns(self) -> deque[Touchdown]:
        return self.batch.touchdowns[self.row]

    @property
    def accepted(self) -> int:
        return int(self.batch.accepted[self.row])

    @property
    def rejected(self) -> int:
        return int(self.batch.rejected[self.row])

    @property
    def last_reject_reason(self) -> str:
        return self.batch.last_reject_reason[self.row]

    def reset(self) -> None:
        """All legs to stance (counters and landing history are kept)."""
        self.batch.reset(self.row)

    def in_swing(self) -> np.ndarray:
        return self.batch.in_swing[self.row].copy()

    def remaining(self) -> np.ndarray:
        b, i = self.batch, self.row
        return np.where(b.in_swing[i], np.maximum(b.duration[i] - b.elapsed[i], 0.0), 0.0)

    def check(self, action: FootstepAction, walking: bool,
              pending: tuple[int, ...] = ()) -> str | None:
        """None if `action` may start now, else the reason it is rejected.

        `pending` lists legs of actions already accepted but not yet started.
        """
        return self.batch.check(self.row, action, walking, pending)

    def record(self, reason: str | None) -> None:
        """Count an accepted (reason None) or rejected action."""
        self.batch.record(self.row, reason)

    def start(self, leg: int, duration: float, start_pos: np.ndarray, target: np.ndarray,
              now: float = 0.0) -> None:
        self.batch.start(self.row, leg, duration, start_pos, target, now)

    def advance(self, dt: float, contact: np.ndarray, foot_pos: np.ndarray,
                now: float) -> list[Touchdown]:
        """Advance swing timers by dt; end finished swings and return their touchdowns."""
        _, events = self.batch.advance(np.array([self.row]), dt,
                                       np.asarray(contact, dtype=bool)[None],
                                       np.asarray(foot_pos, dtype=float)[None],
                                       np.array([now], dtype=float))
        return [td for _, td in events]

    def landing_errors(self) -> np.ndarray:
        """Horizontal landing errors of the recorded touchdowns, m."""
        return self.batch.landing_errors(self.row)
