"""Conversions between gaitnet_msgs and the core array types (gaitnet_common.types).

Every node converts through these functions, so a message means the same thing to the
sim, the controller, the planner, the bag tools and the tests. Conversions from messages
validate and raise `MessageError` with the reason on malformed or non-finite input.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from gaitnet_msgs.msg import FootstepAction as FootstepActionMsg
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
from geometry_msgs.msg import Point
import numpy as np

from gaitnet_common import cdr
from gaitnet_common.constants import NUM_JOINTS, NUM_LEGS
from gaitnet_common.guard import STATE_MAX_ABS, check_frame_stamp, check_state
from gaitnet_common.types import FootstepAction, HeightMap, JointCommand, RobotState

WORLD_FRAME = 'odom'
BASE_FRAME = 'base_link'


class MessageError(ValueError):
    """A message that cannot be used; the text says why, and `tick` is the message's tick
    where it could be read (else None)."""

    def __init__(self, why: str, tick: int | None = None) -> None:
        super().__init__(why)
        self.tick = tick


def stamp(t: float) -> Time:
    """Sim time in seconds -> builtin_interfaces/Time (nanosecond exact for t >= 0)."""
    sec, nanosec = cdr.stamp_parts(t)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_sec(s: Time) -> float:
    return s.sec + s.nanosec * 1e-9


def _finite(name: str, values: np.ndarray, n: int) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n,):
        raise MessageError(f'{name} has {a.size} values, expected {n}')
    if not np.all(np.isfinite(a)):
        raise MessageError(f'{name} contains NaN or inf')
    return a


# ------------------------------------------------------------------------------ RobotState
def state_to_msg(s: RobotState, out: RobotStateMsg | None = None) -> RobotStateMsg:
    """The state as a message: a new one, or `out` filled in place (every field written;
    a publisher that reuses one message per tick saves building its nested messages)."""
    m = RobotStateMsg() if out is None else out
    ns = int(round(s.time * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    m.header.frame_id = WORLD_FRAME
    m.tick = int(s.tick)
    p, q = m.base_pose.position, m.base_pose.orientation
    p.x, p.y, p.z = (float(v) for v in s.base_pos)
    q.w, q.x, q.y, q.z = (float(v) for v in s.base_quat)
    v, w, g = m.base_lin_vel, m.base_ang_vel, m.gravity_base
    v.x, v.y, v.z = (float(x) for x in s.base_lin_vel)
    w.x, w.y, w.z = (float(x) for x in s.base_ang_vel)
    g.x, g.y, g.z = (float(x) for x in s.gravity_base)
    m.joint_position = np.asarray(s.q, dtype=np.float64)
    m.joint_velocity = np.asarray(s.qd, dtype=np.float64)
    m.joint_effort = np.asarray(s.tau, dtype=np.float64)
    m.foot_position_base = np.asarray(s.foot_pos_base, dtype=np.float64).reshape(-1)
    m.foot_contact = [bool(c) for c in s.foot_contact]
    return m


# (core field, message field) of every float field of a state, in the message's order
_STATE_FIELDS = (('base_pos', 'base_pose.position'), ('base_quat', 'base_pose.orientation'),
                 ('base_lin_vel', 'base_lin_vel'), ('base_ang_vel', 'base_ang_vel'),
                 ('gravity_base', 'gravity_base'), ('q', 'joint_position'),
                 ('qd', 'joint_velocity'), ('tau', 'joint_effort'),
                 ('foot_pos_base', 'foot_position_base'))
_STATE_ARRAYS = (('joint_position', NUM_JOINTS), ('joint_velocity', NUM_JOINTS),
                 ('joint_effort', NUM_JOINTS), ('foot_position_base', 3 * NUM_LEGS))


def state_value_problem(s: RobotState) -> str:
    """'' if every value of the state is finite and its orientation a unit quaternion; else
    what is wrong, naming the message field. Every decoder of a robot_state checks this."""
    for field, name in _STATE_FIELDS:
        if not np.isfinite(getattr(s, field)).all():
            return f'{name} contains NaN or inf'
    norm = float(np.linalg.norm(s.base_quat))
    if not 0.9 < norm < 1.1:
        return f'base orientation is not a unit quaternion (norm {norm:.3f})'
    return ''


def msg_to_state(m: RobotStateMsg) -> RobotState:
    """A RobotState message -> the core state; raises MessageError on arrays of the wrong
    size or a state_value_problem. (Frame, stamp and the guard's bounds are checked by
    decode_state_checked, the path the nodes take.)"""
    for name, n in _STATE_ARRAYS:
        if len(getattr(m, name)) != n:
            raise MessageError(f'{name} has {len(getattr(m, name))} values, expected {n}')
    p, q = m.base_pose.position, m.base_pose.orientation
    v, w, g = m.base_lin_vel, m.base_ang_vel, m.gravity_base
    flat = np.concatenate(((p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z, w.x, w.y,
                            w.z, g.x, g.y, g.z), m.joint_position, m.joint_velocity,
                           m.joint_effort, m.foot_position_base), dtype=np.float64)
    s = RobotState(tick=int(m.tick), time=stamp_to_sec(m.header.stamp),
                   base_pos=flat[0:3], base_quat=flat[3:7], base_lin_vel=flat[7:10],
                   base_ang_vel=flat[10:13], gravity_base=flat[13:16], q=flat[16:28],
                   qd=flat[28:40], tau=flat[40:52],
                   foot_pos_base=flat[52:64].reshape(NUM_LEGS, 3),
                   foot_contact=np.array(m.foot_contact, dtype=bool))
    why = state_value_problem(s)
    if why:
        raise MessageError(why, s.tick)
    return s


def decode_state_checked(data: bytes) -> RobotState:
    """A raw (CDR) robot_state -> the core state, checked as every node checks one: frame
    `odom` and a valid stamp, state_value_problem, and the guard's bounds. Raises
    MessageError naming the tick (where it could be read) and what is wrong."""
    try:
        header, s, values = cdr.decode_state_values(data)
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None
    why = check_frame_stamp(header.frame_id, header.sec, header.nanosec, (WORLD_FRAME,))
    # The common case in two array calls: every value finite (a NaN fails the comparison)
    # and within the guard's bound, and the quaternion's norm well inside (0.9, 1.1) (its
    # values count to the bound too, which such a quaternion is far inside). Else the
    # checks one by one, which decide and name the field.
    q = values[3:7]
    if why or not (float(np.abs(values).max()) <= STATE_MAX_ABS
                   and 0.8101 < float(q @ q) < 1.2099):
        why = why or state_value_problem(s) or check_state(s)
    if why:
        raise MessageError(f'tick {s.tick}: {why}', s.tick)
    return s


# ---------------------------------------------------------------------------- JointCommand
def command_to_msg(c: JointCommand, tick: int, t: float) -> JointCommandMsg:
    m = JointCommandMsg()
    m.header.stamp = stamp(t)
    m.tick = int(tick)
    for name, core in cdr.COMMAND_FIELDS:
        setattr(m, name, np.asarray(getattr(c, core), dtype=np.float64).tolist())
    return m


# rows of a command's arrays, in COMMAND_FIELDS order, that are gains (must not be negative)
_GAIN_ROWS = [k for k, (_, core) in enumerate(cdr.COMMAND_FIELDS) if core in ('kp', 'kd')]


def _command(arrays: list) -> JointCommand:
    """The five arrays of a JointCommand message, in its order -> the core command, with
    sizes, finiteness and JointCommand.validate checked."""
    if len(arrays) == len(cdr.COMMAND_FIELDS) and all(
            isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (NUM_JOINTS,)
            for a in arrays):
        # The common case in a few array calls, with the checks of _finite and
        # JointCommand.validate (keep the two alike): finite, and the gains not negative
        # (a NaN fails both comparisons).
        values = np.stack(arrays)
        if np.isfinite(values).all() and float(values[_GAIN_ROWS].min()) >= 0.0:
            return JointCommand(**{core: np.asarray(a, dtype=np.float64)
                                   for (_, core), a in zip(cdr.COMMAND_FIELDS, arrays)})
    c = JointCommand(**{core: _finite(name, a, NUM_JOINTS)
                        for (name, core), a in zip(cdr.COMMAND_FIELDS, arrays)})
    reason = c.validate()
    if reason is not None:
        raise MessageError(reason)
    return c


def msg_to_command(m: JointCommandMsg) -> JointCommand:
    return _command([getattr(m, name) for name, _ in cdr.COMMAND_FIELDS])


def decode_command_checked(data: bytes) -> tuple[int, JointCommand]:
    """A raw (CDR) joint_command -> (its tick, the command), with msg_to_command's checks:
    raises MessageError naming the tick (where it could be read) and what is wrong."""
    try:
        _, tick, arrays = cdr.decode_command(data)
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None
    try:
        return tick, _command(arrays)
    except MessageError as exc:
        raise MessageError(f'tick {tick}: {exc}', tick) from None


# ------------------------------------------------------------------------------- HeightMap
def heightmap_to_msg(h: HeightMap, t: float) -> HeightMapMsg:
    m = HeightMapMsg()
    m.header.stamp = stamp(t)
    m.header.frame_id = WORLD_FRAME
    m.tick = int(h.tick)
    _, rows, cols = h.heights.shape
    m.rows, m.cols = rows, cols
    m.resolution = float(h.resolution)
    m.yaw = float(h.yaw)
    m.center = [Point(x=float(c[0]), y=float(c[1]), z=0.0) for c in h.centers]
    m.heights = np.asarray(h.heights, dtype=np.float32).reshape(-1)
    m.valid = np.asarray(h.valid, dtype=np.uint8).reshape(-1).tobytes()
    return m


def msg_to_heightmap(m: HeightMapMsg) -> HeightMap:
    rows, cols = int(m.rows), int(m.cols)
    n = NUM_LEGS * rows * cols
    heights = np.asarray(m.heights, dtype=np.float32)
    valid = np.frombuffer(bytes(m.valid), dtype=np.uint8) if not isinstance(m.valid, list) \
        else np.asarray(m.valid, dtype=np.uint8)
    if rows < 1 or cols < 1 or heights.size != n or valid.size != n:
        raise MessageError(f'height map of {rows}x{cols} needs {n} heights and valid flags, '
                           f'got {heights.size} and {valid.size}')
    if not np.all(np.isfinite(heights)):
        raise MessageError('heights contain NaN or inf')
    if not (np.isfinite(m.resolution) and m.resolution > 0 and np.isfinite(m.yaw)):
        raise MessageError('resolution must be positive and yaw finite')
    centers = np.array([[c.x, c.y] for c in m.center], dtype=np.float64)
    if centers.shape != (NUM_LEGS, 2) or not np.all(np.isfinite(centers)):
        raise MessageError('centers must be 4 finite points')
    return HeightMap(heights=heights.reshape(NUM_LEGS, rows, cols),
                     valid=valid.reshape(NUM_LEGS, rows, cols).astype(bool),
                     centers=centers, yaw=float(m.yaw), resolution=float(m.resolution),
                     tick=int(m.tick))


# -------------------------------------------------------------------------- FootstepAction
def action_to_msg(a: FootstepAction, tick: int, t: float,
                  target_world: tuple[float, float, float] = (0.0, 0.0, 0.0)
                  ) -> FootstepActionMsg:
    m = FootstepActionMsg()
    m.header.stamp = stamp(t)
    m.header.frame_id = WORLD_FRAME
    m.tick = int(tick)
    m.leg = int(a.leg)
    m.dx, m.dy, m.swing_duration = float(a.dx), float(a.dy), float(a.duration)
    m.target_world = Point(x=float(target_world[0]), y=float(target_world[1]),
                           z=float(target_world[2]))
    m.probability = float(a.probability)
    return m


def msg_to_action(m: FootstepActionMsg) -> FootstepAction:
    """Plain conversion: the controller's leg state machine validates (and counts) it."""
    return FootstepAction(leg=int(m.leg), dx=float(m.dx), dy=float(m.dy),
                          duration=float(m.swing_duration), probability=float(m.probability))
