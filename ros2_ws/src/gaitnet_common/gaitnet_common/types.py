"""Plain-array types exchanged between the cores (no rclpy).

The ROS shells convert these to and from gaitnet_msgs in each package's ros_io.py; the
in-process training/evaluation loops pass them directly. Units are SI throughout.
Frames: world = odom (z up); base = base_link (x forward, y left); yaw-aligned base =
base frame rotated by the base yaw only (roll/pitch removed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gaitnet_common.constants import NO_ACTION, NUM_JOINTS, NUM_LEGS


def _zeros(*shape: int) -> np.ndarray:
    return np.zeros(shape, dtype=np.float64)


@dataclass
class RobotState:
    """Ground-truth robot state at one physics tick."""

    tick: int = 0  # physics ticks since reset
    time: float = 0.0  # s, sim time
    base_pos: np.ndarray = field(default_factory=lambda: _zeros(3))  # world, m
    base_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))  # w,x,y,z
    base_lin_vel: np.ndarray = field(default_factory=lambda: _zeros(3))  # base frame, m/s
    base_ang_vel: np.ndarray = field(default_factory=lambda: _zeros(3))  # base frame, rad/s
    gravity_base: np.ndarray = field(default_factory=lambda: np.array([0.0, 0, -1]))  # unit
    q: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))  # rad
    qd: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))  # rad/s
    tau: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))  # N*m, applied
    foot_pos_base: np.ndarray = field(default_factory=lambda: _zeros(NUM_LEGS, 3))  # m
    foot_contact: np.ndarray = field(default_factory=lambda: np.zeros(NUM_LEGS, dtype=bool))

    def is_finite(self) -> bool:
        arrays = (self.base_pos, self.base_quat, self.base_lin_vel, self.base_ang_vel,
                  self.gravity_base, self.q, self.qd, self.tau, self.foot_pos_base)
        return all(bool(np.all(np.isfinite(a))) for a in arrays)


@dataclass
class JointCommand:
    """Per-joint command: tau = kp (q - q_meas) + kd (qd - qd_meas) + tau_ff, clamped."""

    q: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))
    qd: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))
    kp: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))
    kd: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))
    tau: np.ndarray = field(default_factory=lambda: _zeros(NUM_JOINTS))

    def validate(self) -> str | None:
        """Return None if usable, else the reason it must be rejected."""
        for name in ('q', 'qd', 'kp', 'kd', 'tau'):
            a = np.asarray(getattr(self, name))
            if a.shape != (NUM_JOINTS,):
                return f'{name} has shape {a.shape}, expected ({NUM_JOINTS},)'
            if not np.all(np.isfinite(a)):
                return f'{name} contains NaN or inf'
        if np.any(self.kp < 0) or np.any(self.kd < 0):
            return 'negative gain'
        return None

    @staticmethod
    def damping(kd: float = 1.0) -> JointCommand:
        """The safe default: no feed-forward, joint damping only."""
        cmd = JointCommand()
        cmd.kd[:] = kd
        return cmd


@dataclass
class HeightMap:
    """Per-leg terrain height patches centred on each leg's nominal foot position.

    heights[leg, r, c] is the terrain height (world z, m) at the cell whose offset from the
    patch centre is ((r - (rows-1)/2) * res, (c - (cols-1)/2) * res) along the yaw-aligned
    base x (rows) and y (cols) axes. valid[leg, r, c] is False over a void (no support).
    """

    heights: np.ndarray  # (4, rows, cols) float32
    valid: np.ndarray  # (4, rows, cols) bool
    centers: np.ndarray  # (4, 2) world xy of each patch centre, m
    yaw: float  # base yaw used to orient the patches, rad
    resolution: float  # m per cell
    tick: int = 0


@dataclass
class FootstepAction:
    """One decision of the planner: swing `leg` to nominal + (dx, dy) in `duration` s."""

    leg: int = NO_ACTION  # -1 none, else 0..3 (FL, FR, RL, RR)
    dx: float = 0.0  # m, yaw-aligned base frame, from the leg's nominal foot position
    dy: float = 0.0
    duration: float = 0.2  # s
    probability: float = 1.0  # policy probability of this action (for logs)

    @property
    def is_noop(self) -> bool:
        return self.leg == NO_ACTION


def as_float32(a: FootstepAction) -> FootstepAction:
    """The action as it arrives over ROS (float32 fields): the in-process loops use this so
    that both paths feed the controller identical numbers."""
    f = np.float32
    return FootstepAction(leg=int(a.leg), dx=float(f(a.dx)), dy=float(f(a.dy)),
                          duration=float(f(a.duration)), probability=float(f(a.probability)))


# ----------------------------------------------------------------------------- batches
# The batched rollout engine steps N robots at once: the same fields with a leading robot
# axis. Row i of a batch is robot i; `row(i)` and `stack()` convert to and from the
# single-robot types (the ROS nodes run the batched cores with N = 1).

_STATE_ARRAYS = ('base_pos', 'base_quat', 'base_lin_vel', 'base_ang_vel', 'gravity_base',
                 'q', 'qd', 'tau', 'foot_pos_base', 'foot_contact')
_COMMAND_ARRAYS = ('q', 'qd', 'kp', 'kd', 'tau')
# The float arrays of a state and their shapes per robot, in RobotStateBatch.values' order.
_FLOAT_SHAPES = (('base_pos', (3,)), ('base_quat', (4,)), ('base_lin_vel', (3,)),
                 ('base_ang_vel', (3,)), ('gravity_base', (3,)), ('q', (NUM_JOINTS,)),
                 ('qd', (NUM_JOINTS,)), ('tau', (NUM_JOINTS,)), ('foot_pos_base', (NUM_LEGS, 3)))
STATE_FLOATS = sum(int(np.prod(shape)) for _, shape in _FLOAT_SHAPES)
_FLOAT_NAMES = frozenset(name for name, _ in _FLOAT_SHAPES)


@dataclass
class RobotStateBatch:
    """N RobotStates as arrays: tick (N,) int, time (N,), base_pos (N, 3), ... (same units)."""

    tick: np.ndarray  # (N,) int64
    time: np.ndarray  # (N,) s
    base_pos: np.ndarray  # (N, 3)
    base_quat: np.ndarray  # (N, 4) w, x, y, z
    base_lin_vel: np.ndarray  # (N, 3) base frame
    base_ang_vel: np.ndarray  # (N, 3) base frame
    gravity_base: np.ndarray  # (N, 3)
    q: np.ndarray  # (N, 12)
    qd: np.ndarray  # (N, 12)
    tau: np.ndarray  # (N, 12)
    foot_pos_base: np.ndarray  # (N, 4, 3)
    foot_contact: np.ndarray  # (N, 4) bool
    # (N, STATE_FLOATS): every float of each state but the time, of which the float arrays
    # above are views (written in place, never rebound), so that a check over all of them
    # is one array call
    values: np.ndarray

    @staticmethod
    def empty(n: int) -> RobotStateBatch:
        values = np.zeros((n, STATE_FLOATS))
        views, at = {}, 0
        for name, shape in _FLOAT_SHAPES:
            size = int(np.prod(shape))
            views[name] = values[:, at:at + size].reshape(n, *shape)
            at += size
        views['base_quat'][:, 0] = 1.0
        views['gravity_base'][:, 2] = -1.0
        return RobotStateBatch(tick=np.zeros(n, dtype=np.int64), time=np.zeros(n), **views,
                               foot_contact=np.zeros((n, NUM_LEGS), dtype=bool),
                               values=values)

    @staticmethod
    def stack(states: list[RobotState]) -> RobotStateBatch:
        out = RobotStateBatch.empty(len(states))
        for i, s in enumerate(states):
            out.set_row(i, s)
        return out

    def __setattr__(self, name: str, value: Any) -> None:
        # The float arrays are views of `values`: rebinding one would leave `values` stale.
        if 'values' in self.__dict__ and (name in _FLOAT_NAMES or name == 'values'):
            raise AttributeError(f'RobotStateBatch.{name} is a view of values: write into it '
                                 f'(batch.{name}[...] = ...), do not rebind it')
        object.__setattr__(self, name, value)

    def copy(self) -> RobotStateBatch:
        """An independent batch with the same contents (its arrays views of its own values)."""
        out = RobotStateBatch.empty(len(self))
        out.tick[:], out.time[:], out.values[:] = self.tick, self.time, self.values
        out.foot_contact[:] = self.foot_contact
        return out

    def __deepcopy__(self, memo: dict) -> RobotStateBatch:
        return self.copy()

    def __reduce__(self) -> tuple:
        return _batch_from, (self.tick, self.time, self.values, self.foot_contact)

    def __len__(self) -> int:
        return int(self.tick.shape[0])

    def set_row(self, i: int, s: RobotState) -> None:
        self.tick[i] = s.tick
        self.time[i] = s.time
        for name in _STATE_ARRAYS:
            getattr(self, name)[i] = getattr(s, name)

    def row(self, i: int) -> RobotState:
        """Robot i as a RobotState (copies)."""
        return RobotState(tick=int(self.tick[i]), time=float(self.time[i]),
                          **{n: getattr(self, n)[i].copy() for n in _STATE_ARRAYS})


def _batch_from(tick: np.ndarray, time: np.ndarray, values: np.ndarray,
                foot_contact: np.ndarray) -> RobotStateBatch:
    """A RobotStateBatch of these contents (unpickling)."""
    out = RobotStateBatch.empty(len(tick))
    out.tick[:], out.time[:], out.values[:], out.foot_contact[:] = tick, time, values, \
        foot_contact
    return out


@dataclass
class JointCommandBatch:
    """N JointCommands as (N, 12) arrays (same law and units as JointCommand)."""

    q: np.ndarray
    qd: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray

    @staticmethod
    def zeros(n: int) -> JointCommandBatch:
        return JointCommandBatch(*(np.zeros((n, NUM_JOINTS)) for _ in _COMMAND_ARRAYS))

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def row(self, i: int) -> JointCommand:
        """Robot i as a JointCommand (copies)."""
        return JointCommand(**{n: getattr(self, n)[i].copy() for n in _COMMAND_ARRAYS})

    def set_row(self, i: int, cmd: JointCommand) -> None:
        for name in _COMMAND_ARRAYS:
            getattr(self, name)[i] = getattr(cmd, name)
