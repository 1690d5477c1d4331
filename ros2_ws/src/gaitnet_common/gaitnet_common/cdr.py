"""The 1 kHz messages (RobotState, JointCommand, rosgraph_msgs/Clock) as raw CDR bytes.

rclpy turns every received message into Python objects (a RobotState is six nested message
objects and four arrays) and every published one back; at 1 kHz in three processes on two
cores that conversion is most of a tick. The nodes' 1 kHz path therefore publishes bytes
(`Publisher.publish(bytes)`) and takes them from `raw=True` subscriptions, converting with
numpy at fixed offsets. The bytes are the standard encoding: any other subscriber, `ros2
topic echo` and bags see ordinary messages, and every sender's messages decode here.

Encoding: a 4-byte encapsulation header (CDR, little endian), then the fields in .msg order,
each aligned to its own size (8 for uint64 and float64) relative to the end of the
encapsulation header. RobotState has fixed-size arrays only, so its layout depends on the
frame_id's length alone; JointCommand has five unbounded float64 sequences, each a uint32
count followed by its values. tests/test_cdr.py checks both directions against
rclpy.serialization for random values and frame ids.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct

import numpy as np

from gaitnet_common.constants import NUM_JOINTS, NUM_LEGS
from gaitnet_common.types import JointCommand, RobotState

ENCAPSULATION_LE = b'\x00\x01\x00\x00'  # CDR, little endian
_HEAD = struct.Struct('<iII')  # stamp.sec, stamp.nanosec, frame_id length (with its nul)
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
STATE_DOUBLES = 16 + 4 * NUM_JOINTS  # pose 7, three vectors 9; four arrays of 12
_STATE_TAIL = 8 * STATE_DOUBLES + NUM_LEGS  # the doubles, then bool[4]


class CdrError(ValueError):
    """Bytes that are not the expected message; the text says why."""


@dataclass
class Header:
    """std_msgs/Header as decoded: the frame and the stamp's two fields."""

    frame_id: str
    sec: int
    nanosec: int

    @property
    def time(self) -> float:
        return self.sec + self.nanosec * 1e-9


def _align(offset: int, n: int) -> int:
    return offset + (-offset % n)


def stamp_parts(t: float) -> tuple[int, int]:
    """Sim time in seconds -> builtin_interfaces/Time's (sec, nanosec), nanosecond exact for
    t >= 0."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def _encode_header(buf: bytearray, frame_id: str, t: float) -> int:
    """Write the encapsulation and a Header into `buf`; returns the payload offset after it."""
    frame = frame_id.encode() + b'\x00'
    sec, nanosec = stamp_parts(t)
    buf[0:4] = ENCAPSULATION_LE
    buf[4:16] = _HEAD.pack(sec, nanosec, len(frame))
    buf[16:16 + len(frame)] = frame
    return 12 + len(frame)


def _decode_header(data: bytes | memoryview) -> tuple[Header, int]:
    if len(data) < 16:
        raise CdrError(f'{len(data)} bytes: too short for a header')
    if bytes(data[0:2]) != ENCAPSULATION_LE[0:2]:
        raise CdrError(f'encapsulation {bytes(data[0:4]).hex()}: only little-endian CDR is '
                       'read')
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    if n < 1 or 16 + n > len(data) or data[15 + n] != 0:
        raise CdrError(f'frame_id of {n} bytes does not fit in {len(data)}')
    try:
        frame = bytes(data[16:15 + n]).decode()
    except UnicodeDecodeError as exc:
        raise CdrError(f'frame_id is not UTF-8: {exc}') from None
    return Header(frame, sec, nanosec), 12 + n


# ------------------------------------------------------------------------------ RobotState
def _state_offsets(payload_after_header: int) -> tuple[int, int, int]:
    """(tick offset, doubles offset, total size) in the buffer (encapsulation included)."""
    tick = _align(payload_after_header, 8)
    return 4 + tick, 4 + tick + 8, 4 + tick + 8 + _STATE_TAIL


class StateEncoder:
    """Encodes RobotStates of one frame into one reused buffer: `encode` returns new bytes
    each call (the publisher may keep them), built without any message object."""

    def __init__(self, frame_id: str = 'odom') -> None:
        self.frame_id = frame_id
        probe = bytearray(64 + len(frame_id.encode()))
        end = _encode_header(probe, frame_id, 0.0)
        self._tick_at, self._doubles_at, size = _state_offsets(end)
        self._buf = bytearray(size)
        self._doubles = np.frombuffer(self._buf, dtype='<f8', count=STATE_DOUBLES,
                                      offset=self._doubles_at)
        self._contact = np.frombuffer(self._buf, dtype=np.uint8, count=NUM_LEGS,
                                      offset=self._doubles_at + 8 * STATE_DOUBLES)

    def encode(self, s: RobotState) -> bytes:
        buf, d = self._buf, self._doubles
        _encode_header(buf, self.frame_id, s.time)
        _U64.pack_into(buf, self._tick_at, int(s.tick))
        d[0:3] = s.base_pos
        # geometry_msgs/Quaternion is x, y, z, w; the core's base_quat is w, x, y, z
        d[3:6] = s.base_quat[1:4]
        d[6] = s.base_quat[0]
        d[7:10] = s.base_lin_vel
        d[10:13] = s.base_ang_vel
        d[13:16] = s.gravity_base
        d[16:28] = s.q
        d[28:40] = s.qd
        d[40:52] = s.tau
        d[52:64] = np.reshape(s.foot_pos_base, -1)
        self._contact[:] = np.asarray(s.foot_contact, dtype=bool)
        return bytes(buf)


def encode_state(s: RobotState, frame_id: str = 'odom') -> bytes:
    return StateEncoder(frame_id).encode(s)


def state_tick(data: bytes) -> int:
    """The tick of an encoded RobotState, read without decoding the rest."""
    _, end = _decode_header(data)
    tick_at, _, size = _state_offsets(end)
    if len(data) < size:
        raise CdrError(f'{len(data)} bytes: a RobotState with this frame_id has {size}')
    return _U64.unpack_from(data, tick_at)[0]


def decode_state(data: bytes) -> tuple[Header, RobotState]:
    """An encoded RobotState -> (its header, the core state). The values are not checked
    (ros_io.decode_state_checked does that); raises CdrError on bytes of the wrong shape."""
    header, s, _ = decode_state_values(data)
    return header, s


def decode_state_values(data: bytes) -> tuple[Header, RobotState, np.ndarray]:
    """decode_state, and the STATE_DOUBLES float values in the message's order, of which the
    state's arrays (all but base_quat, reordered w first) are views."""
    header, end = _decode_header(data)
    tick_at, doubles_at, size = _state_offsets(end)
    if len(data) < size:
        raise CdrError(f'{len(data)} bytes: a RobotState with this frame_id has {size}')
    d = np.frombuffer(data, dtype='<f8', count=STATE_DOUBLES, offset=doubles_at).copy()
    contact = np.frombuffer(data, dtype=np.uint8, count=NUM_LEGS,
                            offset=doubles_at + 8 * STATE_DOUBLES) != 0
    quat = np.empty(4)
    quat[0] = d[6]
    quat[1:4] = d[3:6]
    s = RobotState(tick=_U64.unpack_from(data, tick_at)[0], time=header.time,
                   base_pos=d[0:3], base_quat=quat, base_lin_vel=d[7:10],
                   base_ang_vel=d[10:13], gravity_base=d[13:16], q=d[16:28], qd=d[28:40],
                   tau=d[40:52], foot_pos_base=d[52:64].reshape(NUM_LEGS, 3),
                   foot_contact=contact)
    return header, s, d


# ---------------------------------------------------------------------------- JointCommand
# (the .msg's field, the core JointCommand's field), in the message's order
COMMAND_FIELDS = (('position', 'q'), ('velocity', 'qd'), ('kp', 'kp'), ('kd', 'kd'),
                  ('effort', 'tau'))


def encode_command(c: JointCommand, tick: int, t: float, frame_id: str = '') -> bytes:
    """A JointCommand message with `tick` and the stamp `t` (s), as bytes."""
    arrays = [np.asarray(getattr(c, f), dtype='<f8').reshape(-1) for _, f in COMMAND_FIELDS]
    frame = frame_id.encode() + b'\x00'
    end = 12 + len(frame)
    tick_at = _align(end, 8)
    offset = tick_at + 8
    layout = []
    for a in arrays:
        count_at = _align(offset, 4)
        values_at = _align(count_at + 4, 8) if a.size else count_at + 4
        layout.append((count_at, values_at))
        offset = values_at + 8 * a.size
    buf = bytearray(4 + offset)
    _encode_header(buf, frame_id, t)
    _U64.pack_into(buf, 4 + tick_at, int(tick))
    for a, (count_at, values_at) in zip(arrays, layout):
        _U32.pack_into(buf, 4 + count_at, a.size)
        buf[4 + values_at:4 + values_at + 8 * a.size] = a.tobytes()
    return bytes(buf)


def decode_command(data: bytes) -> tuple[Header, int, list[np.ndarray]]:
    """An encoded JointCommand -> (header, tick, [position, velocity, kp, kd, effort]) as
    float64 arrays of whatever length they were sent with; raises CdrError on bytes of the
    wrong shape."""
    header, end = _decode_header(data)
    tick_at = 4 + _align(end, 8)
    if len(data) < tick_at + 8:
        raise CdrError(f'{len(data)} bytes: too short for a JointCommand')
    tick = _U64.unpack_from(data, tick_at)[0]
    offset = tick_at + 8 - 4  # payload offsets from here on
    arrays = []
    for name, _ in COMMAND_FIELDS:
        count_at = _align(offset, 4)
        if len(data) < 4 + count_at + 4:
            raise CdrError(f'{len(data)} bytes: {name} is cut off')
        n = _U32.unpack_from(data, 4 + count_at)[0]
        values_at = _align(count_at + 4, 8) if n else count_at + 4  # as Fast CDR writes
        if n > NUM_JOINTS * 64 or len(data) < 4 + values_at + 8 * n:
            raise CdrError(f'{name}: {n} values do not fit in {len(data)} bytes')
        arrays.append(np.frombuffer(data, dtype='<f8', count=n, offset=4 + values_at).copy())
        offset = values_at + 8 * n
    return header, tick, arrays


# ---------------------------------------------------------------------- rosgraph_msgs/Clock
def encode_clock(t: float) -> bytes:
    """rosgraph_msgs/Clock for sim time t (s)."""
    sec, nanosec = stamp_parts(t)
    return ENCAPSULATION_LE + struct.pack('<iI', sec, nanosec)


def decode_clock_ns(data: bytes) -> int:
    """An encoded rosgraph_msgs/Clock -> its time in integer nanoseconds."""
    if len(data) < 12:
        raise CdrError(f'{len(data)} bytes: too short for a Clock')
    if bytes(data[0:2]) != ENCAPSULATION_LE[0:2]:
        raise CdrError(f'encapsulation {bytes(data[0:4]).hex()}: only little-endian CDR is '
                       'read')
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def decode_clock(data: bytes) -> float:
    """An encoded rosgraph_msgs/Clock -> its time in seconds."""
    return decode_clock_ns(data) / 1e9
