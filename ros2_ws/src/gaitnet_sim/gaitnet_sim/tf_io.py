"""gaitnet_sim.frames transforms -> tf2_msgs/TFMessage (what /tf and /tf_static carry)."""

from __future__ import annotations

from collections.abc import Iterable

from gaitnet_common import ros_io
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
