"""Input guards of the node shells: counted, rate-limited rejection of bad messages, the
bounds a height map and a velocity command must meet, and read-only ROS parameters.

`InputGuard` (whose `wrap` guards a subscription callback) and the checks are ROS-free
(unit-tested without rclpy); `refuse_parameter_changes` is the small rclpy glue the nodes
use.
"""

from __future__ import annotations

from collections.abc import Callable
import math
import time
from typing import Any

import numpy as np

from gaitnet_common.types import HeightMap, RobotState

# |v_x|, |v_y| (m/s), |w_z| (rad/s): the thesis' command ranges (A.3, UniformVelocityCommand),
# the default limits of /cmd_vel in the controller and the planner.
THESIS_COMMAND_LIMITS: tuple[float, float, float] = (0.2, 0.2, 0.4)
# Height-map resolution accepted by the nodes, m per cell (the sim scans at 0.015 m).
HEIGHTMAP_RESOLUTION_RANGE: tuple[float, float] = (1e-3, 0.1)
# Largest |height| of a height-map cell, m (voids read -0.5 m; the terrain is within 1 m).
HEIGHTMAP_MAX_ABS_HEIGHT = 10.0


class InputGuard:
    """Counts rejected inputs per cause; logs one line per cause per `period` seconds.

    warn: the logging function (a node's `get_logger().warn`); clock: seconds, monotonic;
    verb: the log line's first word.
    """

    def __init__(self, warn: Callable[[str], Any], period: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, verb: str = 'rejected') -> None:
        self.warn = warn
        self.verb = verb
        self.period = period
        self.clock = clock
        self.counts: dict[str, int] = {}
        self.last_reason = ''
        self._logged_at: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def reject(self, cause: str, reason: str) -> None:
        """Count one rejection of `cause` (e.g. 'heightmap'); log it unless one was logged
        for this cause less than `period` ago (those are counted and summarised)."""
        self.counts[cause] = self.counts.get(cause, 0) + 1
        self.last_reason = f'{cause}: {reason}'
        now = self.clock()
        last = self._logged_at.get(cause)
        if last is not None and now - last < self.period:
            self._suppressed[cause] = self._suppressed.get(cause, 0) + 1
            return
        more = self._suppressed.pop(cause, 0)
        self._logged_at[cause] = now
        self.warn(f'{self.verb} {cause}: {reason}'
                  + (f' (and {more} more since the last line)' if more else ''))

    def call(self, cause: str, fn: Callable[[Any], Any], msg: Any) -> Any:
        """fn(msg); an exception from it is a rejection of `cause`, never raised."""
        try:
            return fn(msg)
        except Exception as exc:  # noqa: BLE001 - any bad message, by design
            # Where it was raised, so that a bug in the node (not the message) shows too.
            tb = exc.__traceback__
            while tb is not None and tb.tb_next is not None:
                tb = tb.tb_next
            where = (f' at {tb.tb_frame.f_code.co_filename.rsplit("/", 1)[-1]}:{tb.tb_lineno}'
                     if tb is not None else '')
            self.reject(cause, f'{type(exc).__name__}: {exc}{where}')
            return None

    def wrap(self, cause: str, fn: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """A subscription callback that calls fn and rejects what it raises."""
        return lambda msg: self.call(cause, fn, msg)


def check_heightmap(hm: HeightMap, rows: int, cols: int,
                    resolution: tuple[float, float] = HEIGHTMAP_RESOLUTION_RANGE) -> str:
    """'' if the map has the declared grid and bounds, else why not."""
    if hm.heights.shape[1:] != (rows, cols):
        return (f'grid {hm.heights.shape[1]}x{hm.heights.shape[2]}, expected {rows}x{cols} '
                '(heightmap.rows/cols)')
    if not resolution[0] <= hm.resolution <= resolution[1]:
        return (f'resolution {hm.resolution:g} m outside [{resolution[0]:g}, '
                f'{resolution[1]:g}] m')
    if not np.all(np.abs(hm.heights) <= HEIGHTMAP_MAX_ABS_HEIGHT):
        return f'a height beyond +-{HEIGHTMAP_MAX_ABS_HEIGHT:g} m'
    if not np.all(np.abs(hm.centers) <= 1e4) or not abs(hm.yaw) <= 1e3:
        return 'centers beyond 10 km or yaw beyond 1000 rad'
    return ''


# Ticks an input may run ahead of the newest accepted one (the controller's max_tick_jump
# default; the planner's fixed bound)
MAX_TICK_JUMP = 1000
# Far-future ticks in a row, each at most the jump after the one before, after which a stream
# is taken to have moved on and is followed (the controller's resync_after default)
RESYNC_AFTER = 50
# Largest |value| of a robot_state field (m, m/s, rad, rad/s, N m): beyond it, not a robot.
STATE_MAX_ABS = 1e4


def check_state(s: RobotState) -> str:
    """'' if a (finite) robot state's values are within STATE_MAX_ABS, else which is not."""
    for name in ('base_pos', 'base_lin_vel', 'base_ang_vel', 'gravity_base', 'q', 'qd', 'tau',
                 'foot_pos_base'):
        if not np.all(np.abs(getattr(s, name)) <= STATE_MAX_ABS):
            return f'{name} beyond +-{STATE_MAX_ABS:g}'
    return ''


def check_header(header: Any, frames: tuple[str, ...]) -> str:
    """'' if a message header has one of `frames` and a valid stamp (sec >= 0, nanosec <
    1e9), else why not."""
    return check_frame_stamp(header.frame_id, header.stamp.sec, header.stamp.nanosec, frames)


def check_frame_stamp(frame_id: str, sec: int, nanosec: int, frames: tuple[str, ...]) -> str:
    """check_header on a header's three fields (as decoded from raw bytes)."""
    if frame_id not in frames:
        return f'frame_id {frame_id[:40]!r}, expected {" or ".join(map(repr, frames))}'
    if sec < 0 or nanosec >= 1_000_000_000:
        return f'invalid stamp ({sec} s, {nanosec} ns)'
    return ''


class TickOrder:
    """Tick sanity of one input stream: each tick after the last accepted one (or equal,
    with `allow_equal`) and at most `max_jump` ahead of it (or of a reference tick given to
    `check`, e.g. the newest robot state). After `resync_after` far-future rejections in a
    row whose ticks follow each other (each at most `max_jump` after the one before) the
    stream itself is taken to have moved on (this node stalled) and is followed. A stream
    that went back is never followed: a new episode resets the order instead; what goes
    back without one is a replay or a forgery. The first tick is taken as it comes only
    where the stream's start is unknown (a node joining a running graph); `reset(start=0)`
    (a new episode: the sim starts it at tick 0) bounds it by `start` + `max_jump`, so that
    a stray first message cannot capture the stream."""

    def __init__(self, max_jump: int, allow_equal: bool = False,
                 resync_after: int = RESYNC_AFTER) -> None:
        self.max_jump = max_jump
        self.allow_equal = allow_equal
        self.resync_after = resync_after
        self.last = -1
        self.start = -1  # the tick the stream starts from (-1: unknown)
        self.streak = 0
        self.rejected = -1  # the last far-future tick rejected

    def check(self, tick: int, ref: int = -1) -> str:
        """'' (accepted: remembered) or the rejection kind: 'duplicate', 'out_of_order',
        'far_future'."""
        base = max(self.last, ref, self.start)
        if tick == self.last and self.allow_equal:
            kind = ''
        elif tick <= self.last:
            kind = 'duplicate' if tick == self.last else 'out_of_order'
        elif base >= 0 and tick > base + self.max_jump:
            kind = 'far_future'
        else:
            kind = ''
        if kind:
            follows = kind == 'far_future' and 0 < tick - self.rejected <= self.max_jump
            self.streak = self.streak + 1 if follows else int(kind == 'far_future')
            self.rejected = tick if kind == 'far_future' else self.rejected
            if self.streak < self.resync_after:
                return kind
        self.streak = 0
        self.rejected = -1
        self.last = tick
        return ''

    def reset(self, start: int = -1) -> None:
        """Forget the stream; `start`: the tick it starts from again (-1: unknown)."""
        self.last = -1
        self.start = start
        self.streak = 0
        self.rejected = -1


# |v_x|, |v_y| (m/s) or |w_z| (rad/s) beyond this is not a command anyone meant (a Go1
# tops out near 3.5 m/s): /cmd_vel is rejected, not clamped to the limits at full speed.
CMD_VEL_IMPLAUSIBLE = 10.0


def cmd_vel_problem(u: np.ndarray) -> str:
    """'' for a usable (v_x, v_y, w_z) command (clamp it to the limits next); else why it is
    rejected: a non-finite component, or one beyond CMD_VEL_IMPLAUSIBLE."""
    u = np.asarray(u, dtype=np.float64)
    if not np.all(np.isfinite(u)):
        return f'{u.tolist()} is not finite'
    if np.any(np.abs(u) > CMD_VEL_IMPLAUSIBLE):
        return (f'{u.tolist()} has a component beyond {CMD_VEL_IMPLAUSIBLE:g} m/s or rad/s '
                '(not a velocity command)')
    return ''


def clamp_command(u: np.ndarray, limits: tuple[float, ...]) -> tuple[np.ndarray, bool]:
    """u clamped to +-limits per component, and whether it had to be; u must be finite."""
    lim = np.asarray(limits, dtype=np.float64)
    out = np.clip(np.asarray(u, dtype=np.float64), -lim, lim)
    return out, bool(np.any(out != u))


def check_limits(limits: tuple[float, ...], name: str) -> None:
    """ValueError unless `limits` are three finite numbers >= 0."""
    if len(limits) != 3 or not all(math.isfinite(v) and v >= 0 for v in limits):
        raise ValueError(f'{name} must be 3 finite numbers >= 0 (|v_x| m/s, |v_y| m/s, '
                         f'|w_z| rad/s), got {list(limits)}')


def check_positive(cfg: object, names: tuple[str, ...]) -> None:
    """ValueError naming the first of `names` on `cfg` that is not a finite number > 0."""
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not (isinstance(value, (int, float))
                                           and math.isfinite(value) and value > 0):
            raise ValueError(f'parameter {name} must be a finite number > 0, got {value!r}')


# ----------------------------------------------------------------------------- rclpy glue


def refuse_parameter_changes(node: Any, allowed: tuple[str, ...] = ('use_sim_time',)) -> None:
    """Make the node's parameters read-only after start: `ros2 param set` gets a failure
    with the reason instead of a success that changes nothing."""
    from rcl_interfaces.msg import SetParametersResult

    def on_set(params: list[Any]) -> SetParametersResult:
        fixed = [p.name for p in params if p.name not in allowed]
        if fixed:
            return SetParametersResult(
                successful=False,
                reason=f'{", ".join(fixed)}: read-only while the node runs (set it at start: '
                       '--ros-args -p name:=value)')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


class PublisherWatch:
    """Warns (at most once per `period` s) and counts when a subscription has more than one
    publisher: a second source on a stream that must have one (a replay, a forged or a
    second sim/controller). `check()` counts now (a graph query; a node's periodic
    diagnostics call it); `poll()`, cheap enough for every message, checks at most every
    `interval` s, so that a second publisher of less than a diagnostics period is seen."""

    def __init__(self, subscription: Any, name: str, warn: Callable[[str], Any],
                 period: float = 10.0, interval: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.subscription = subscription
        self.name = name  # the diagnostics keys' suffix, e.g. 'robot_state'
        self.topic = subscription.topic_name
        self.log = InputGuard(warn, period=period, verb='detected', clock=clock)
        self.interval = interval
        self.clock = clock
        self.checked_at = -math.inf
        self.publishers = 0
        self.events = 0  # times the count went from <= 1 to > 1

    def poll(self) -> int:
        """check() if the last was `interval` s ago or more, else the last count."""
        if self.clock() - self.checked_at >= self.interval:
            return self.check()
        return self.publishers

    def check(self) -> int:
        self.checked_at = self.clock()
        n = int(self.subscription.get_publisher_count())
        if n > 1:
            if self.publishers <= 1:
                self.events += 1
            self.log.reject('second_publisher', f'{n} publishers on {self.topic}; one is '
                            'expected (a bag replay or another node?): messages from the '
                            'others are rejected only by their ticks')
        self.publishers = n
        return n

    def values(self) -> dict[str, str]:
        return {f'publishers_{self.name}': str(self.publishers),
                f'second_publisher_events_{self.name}': str(self.events)}
