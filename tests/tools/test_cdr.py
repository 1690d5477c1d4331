"""gaitnet_common.cdr against rclpy.serialization: the nodes' raw 1 kHz bytes are the standard
encoding in both directions (padding bytes aside, which Fast CDR leaves unset)."""

from __future__ import annotations

from gaitnet_common import cdr, ros_io
from gaitnet_common.guard import check_frame_stamp, check_state
from gaitnet_common.types import JointCommand, RobotState
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

FRAMES = ['odom', '', 'a', 'ab', 'abc', 'base_link', 'x' * 13, 'ödom']
STATE_FIELDS = ('base_pos', 'base_quat', 'base_lin_vel', 'base_ang_vel', 'gravity_base', 'q',
                'qd', 'tau', 'foot_pos_base', 'foot_contact')
COMMAND_FIELDS = ('q', 'qd', 'kp', 'kd', 'tau')


def _state(rng: np.random.Generator) -> RobotState:
    quat = rng.normal(size=4)
    return RobotState(
        tick=int(rng.integers(0, 2**40)), time=float(rng.uniform(0, 1e4)),
        base_pos=rng.normal(size=3), base_quat=quat / np.linalg.norm(quat),
        base_lin_vel=rng.normal(size=3), base_ang_vel=rng.normal(size=3),
        gravity_base=rng.normal(size=3), q=rng.normal(size=12), qd=rng.normal(size=12),
        tau=rng.normal(size=12), foot_pos_base=rng.normal(size=(4, 3)),
        foot_contact=rng.random(4) > 0.5)


def _assert_same_state(a: RobotState, b: RobotState) -> None:
    assert a.tick == b.tick
    assert a.time == pytest.approx(b.time, abs=1e-9)
    for f in STATE_FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize('frame', FRAMES)
def test_state_both_ways(frame: str) -> None:
    rng = np.random.default_rng(len(frame))
    for _ in range(20):
        s = _state(rng)
        msg = ros_io.state_to_msg(s)
        msg.header.frame_id = frame
        ref = serialize_message(msg)
        mine = cdr.StateEncoder(frame).encode(s)
        assert len(mine) == len(ref)
        header, decoded = cdr.decode_state(ref)
        assert header.frame_id == frame
        assert (header.sec, header.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
        _assert_same_state(decoded, s)
        assert cdr.state_tick(ref) == s.tick
        back = deserialize_message(mine, RobotStateMsg)
        assert back.header.frame_id == frame
        _assert_same_state(ros_io.msg_to_state(back), s)


def test_state_encoder_returns_fresh_bytes() -> None:
    rng = np.random.default_rng(1)
    enc = cdr.StateEncoder()
    a, b = _state(rng), _state(rng)
    first = enc.encode(a)
    enc.encode(b)
    _assert_same_state(cdr.decode_state(first)[1], a)


@pytest.mark.parametrize('n', [12, 0, 1, 13])
@pytest.mark.parametrize('frame', ['', 'odom', 'abc'])
def test_command_both_ways(n: int, frame: str) -> None:
    rng = np.random.default_rng(n)
    c = JointCommand(**{f: rng.normal(size=n) for f in COMMAND_FIELDS})
    msg = JointCommandMsg()
    msg.header.stamp = ros_io.stamp(12.345)
    msg.header.frame_id = frame
    msg.tick = 2**33 + 5
    msg.position, msg.velocity, msg.kp, msg.kd, msg.effort = (
        getattr(c, f).tolist() for f in COMMAND_FIELDS)
    ref = serialize_message(msg)
    mine = cdr.encode_command(c, msg.tick, 12.345, frame)
    # rclpy sizes an empty sequence as if its values were aligned; Fast CDR writes the count
    # alone, so the serialised buffer ends in unused bytes then
    assert len(mine) == len(ref) if n else len(mine) <= len(ref)
    header, tick, arrays = cdr.decode_command(ref)
    assert (header.frame_id, tick) == (frame, msg.tick)
    for a, f in zip(arrays, COMMAND_FIELDS):
        np.testing.assert_array_equal(a, getattr(c, f))
    back = deserialize_message(mine, JointCommandMsg)
    assert (back.tick, back.header.frame_id) == (msg.tick, frame)
    assert back.header.stamp == msg.header.stamp
    for name, f in zip(('position', 'velocity', 'kp', 'kd', 'effort'), COMMAND_FIELDS):
        np.testing.assert_array_equal(getattr(back, name), getattr(c, f))


def test_clock() -> None:
    msg = Clock()
    msg.clock = ros_io.stamp(3.5)
    assert cdr.encode_clock(3.5) == serialize_message(msg)
    assert cdr.decode_clock(serialize_message(msg)) == 3.5


@pytest.mark.parametrize('cut', [0, 3, 15, 20, 100, 551])
def test_truncated_bytes_are_refused(cut: int) -> None:
    full = cdr.encode_state(_state(np.random.default_rng(0)))
    with pytest.raises(cdr.CdrError):
        cdr.decode_state(full[:cut])
    cmd = cdr.encode_command(JointCommand(), 1, 0.0)
    if cut < len(cmd):
        with pytest.raises(cdr.CdrError):
            cdr.decode_command(cmd[:cut])


def test_bad_headers_are_refused() -> None:
    full = bytearray(cdr.encode_state(_state(np.random.default_rng(0))))
    big_endian = bytes(b'\x00\x00' + full[2:])
    with pytest.raises(cdr.CdrError, match='little-endian'):
        cdr.decode_state(big_endian)
    huge_frame = bytes(full[:12] + (10**6).to_bytes(4, 'little') + full[16:])
    with pytest.raises(cdr.CdrError, match='frame_id'):
        cdr.decode_state(huge_frame)
    no_nul = bytes(full[:20] + b'x' + full[21:])  # 'odom' + its nul at 16..20
    with pytest.raises(cdr.CdrError, match='frame_id'):
        cdr.decode_state(no_nul)
    count = bytearray(cdr.encode_command(JointCommand(), 1, 0.0))
    count[28:32] = (10**6).to_bytes(4, 'little')  # frame '': tick at 20, position's count at 28
    with pytest.raises(cdr.CdrError, match='position'):
        cdr.decode_command(bytes(count))


def test_clock_ns_and_bad_clocks() -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 7, 123_456_789
    assert cdr.decode_clock_ns(serialize_message(msg)) == 7_123_456_789
    with pytest.raises(cdr.CdrError, match='too short'):
        cdr.decode_clock_ns(b'\x00\x01\x00\x00\x07')
    with pytest.raises(cdr.CdrError, match='little-endian'):
        cdr.decode_clock_ns(b'\x00\x00\x00\x00' + bytes(8))


@pytest.mark.parametrize('field', ['base_pos', 'base_quat', 'qd', 'foot_pos_base'])
def test_raw_and_message_decoders_agree_on_bad_values(field: str) -> None:
    """decode_state_checked (the nodes' raw path) and msg_to_state name the same field."""
    s = _state(np.random.default_rng(3))
    getattr(s, field).reshape(-1)[1] = np.nan
    want = f'{dict(ros_io._STATE_FIELDS)[field]} contains NaN or inf'
    assert ros_io.state_value_problem(s) == want
    with pytest.raises(ros_io.MessageError, match=want) as raw:
        ros_io.decode_state_checked(cdr.encode_state(s))
    assert raw.value.tick == s.tick
    with pytest.raises(ros_io.MessageError, match=want):
        ros_io.msg_to_state(ros_io.state_to_msg(s))


def test_decoders_refuse_a_non_unit_quaternion() -> None:
    s = _state(np.random.default_rng(4))
    s.base_quat = s.base_quat * 2.0
    with pytest.raises(ros_io.MessageError, match='unit quaternion'):
        ros_io.decode_state_checked(cdr.encode_state(s))
    with pytest.raises(ros_io.MessageError, match='unit quaternion'):
        ros_io.msg_to_state(ros_io.state_to_msg(s))


def test_command_decoders_agree() -> None:
    c = JointCommand(**{f: np.zeros(12) for f in COMMAND_FIELDS})
    c.kd[4] = np.inf
    with pytest.raises(ros_io.MessageError, match='tick 9: kd contains NaN or inf'):
        ros_io.decode_command_checked(cdr.encode_command(c, 9, 0.0))
    with pytest.raises(ros_io.MessageError, match='kd contains NaN or inf'):
        ros_io.msg_to_command(ros_io.command_to_msg(c, 9, 0.0))
    short = JointCommand(**{f: np.zeros(12) for f in COMMAND_FIELDS})
    short.q = np.zeros(11)
    with pytest.raises(ros_io.MessageError, match='position has 11 values, expected 12'):
        ros_io.decode_command_checked(cdr.encode_command(short, 2, 0.0))


def _checked_by_field(data: bytes) -> str:
    """decode_state_checked's verdict by the checks one by one ('' = accepted)."""
    header, s = cdr.decode_state(data)
    return (check_frame_stamp(header.frame_id, header.sec, header.nanosec, ('odom',))
            or ros_io.state_value_problem(s) or check_state(s))


def _command_by_field(c: JointCommand) -> str:
    """decode_command_checked's verdict by the checks one by one ('' = accepted)."""
    try:
        for name, core in cdr.COMMAND_FIELDS:
            ros_io._finite(name, getattr(c, core), 12)
    except ros_io.MessageError as exc:
        return str(exc)
    return c.validate() or ''


def _assert_refused(decode, data: bytes, why: str) -> None:
    with pytest.raises(ros_io.MessageError) as err:
        decode(data)
    assert str(err.value) == why


def test_checked_decoders_fast_paths_agree_with_the_checks_one_by_one() -> None:
    """decode_state_checked and decode_command_checked take a few array calls where every
    value is fine; their verdicts (and the field they name) must be those of the checks
    one by one, also at the quaternion's and the bound's edges."""
    rng = np.random.default_rng(5)
    values = (np.nan, np.inf, -np.inf, 1e4, -1e4, 1e4 + 1e-9, 1e300, 0.0)
    for k in range(400):
        s = _state(rng)
        if k % 4 == 1:  # one bad or edge value somewhere
            field = STATE_FIELDS[int(rng.integers(0, 9))]
            arr = getattr(s, field).reshape(-1)
            arr[int(rng.integers(0, arr.size))] = values[int(rng.integers(0, len(values)))]
        elif k % 4 == 2:  # a quaternion's norm near the (0.9, 1.1) edges
            s.base_quat *= float(rng.choice([0.9, 1.1, 0.9001, 1.0999, 0.8999, 1.1001]))
        data = cdr.encode_state(s)
        expected = _checked_by_field(data)
        if expected:
            _assert_refused(ros_io.decode_state_checked, data, f'tick {s.tick}: {expected}')
        else:
            _assert_same_state(ros_io.decode_state_checked(data), s)
    for k in range(300):
        c = JointCommand(**{f: rng.normal(size=12) for f in COMMAND_FIELDS})
        c.kp, c.kd = np.abs(c.kp), np.abs(c.kd)
        if k % 3 == 1:
            arr = getattr(c, COMMAND_FIELDS[int(rng.integers(0, 5))])
            arr[int(rng.integers(0, 12))] = float(rng.choice([np.nan, np.inf, -1e-12, -0.0]))
        data = cdr.encode_command(c, k, 0.001 * k)
        expected = _command_by_field(c)
        if expected:
            _assert_refused(ros_io.decode_command_checked, data, f'tick {k}: {expected}')
        else:
            tick, got = ros_io.decode_command_checked(data)
            assert tick == k
            for f in COMMAND_FIELDS:
                np.testing.assert_array_equal(getattr(got, f), getattr(c, f))
