"""gaitnet_sim.frames transforms -> tf2_msgs/TFMessage (what /tf and /tf_static carry).

tf_message builds the message objects (the latched /tf_static, once); encode_tf writes the
same message as CDR bytes for /tf at 50 Hz, on the physics thread (the Go1's 13 moving
transforms: 56 us against 376 us for building and serialising the objects, one loaded run).
tests/sim/test_frames.py checks the bytes against rclpy.serialization.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import struct

from gaitnet_common import ros_io
from gaitnet_common.cdr import ENCAPSULATION_LE, stamp_parts
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from gaitnet_sim.frames import Transform


def tf_message(transforms: Iterable[Transform], t: float) -> TFMessage:
    """One TFMessage with every transform stamped at sim time t (s)."""
    stamp = ros_io.stamp(t)
    out = []
    for tr in transforms:
        m = TransformStamped()
        m.header.stamp = stamp
        m.header.frame_id = tr.parent
        m.child_frame_id = tr.child
        v, q = m.transform.translation, m.transform.rotation
        v.x, v.y, v.z = (float(x) for x in tr.translation)
        q.w, q.x, q.y, q.z = (float(x) for x in tr.rotation)
        out.append(m)
    return TFMessage(transforms=out)


_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_POSE = struct.Struct('<7d')


def _string(buf: bytearray, text: str) -> None:
    """A CDR string at the end of buf (payload offsets from buf[4]): aligned uint32 length
    with the nul, the bytes, the nul."""
    buf += bytes(-(len(buf) - 4) % 4)
    data = text.encode() + b'\x00'
    buf += _U32.pack(len(data))
    buf += data


def encode_tf(transforms: Sequence[Transform], t: float) -> bytes:
    """The serialised TFMessage of tf_message(transforms, t) (CDR, little endian)."""
    stamp = _STAMP.pack(*stamp_parts(t))
    buf = bytearray(ENCAPSULATION_LE)
    buf += _U32.pack(len(transforms))
    for tr in transforms:
        buf += bytes(-(len(buf) - 4) % 4)
        buf += stamp
        _string(buf, tr.parent)
        _string(buf, tr.child)
        buf += bytes(-(len(buf) - 4) % 8)
        (x, y, z), (w, qx, qy, qz) = tr.translation, tr.rotation
        buf += _POSE.pack(x, y, z, qx, qy, qz, w)
    return bytes(buf)
