"""The recorder reads /clock raw for its sim time base: a Clock sets it to the nanosecond, and
bytes that are not a Clock are recorded as received but leave the time base alone."""

from __future__ import annotations

from pathlib import Path

from gaitnet_common import cdr
from gaitnet_tools.bag_format import BagReader, BagWriter
from gaitnet_tools.bag_record import Recorder
import rclpy


def test_clock_sets_the_time_base_and_a_bad_clock_is_kept_but_ignored(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('clock_recorder', context=context, start_parameter_services=False)
    try:
        recorder = Recorder(node, writer, ['/clock'], use_sim_time=True)
        recorder.recorded.add('/clock')
        recorder.on_message('/clock', b'\x00\x01\x00\x00\x05', 0)  # cut short: never raises
        assert recorder.sim_ns is None
        recorder.on_message('/clock', cdr.encode_clock(2.000000001), 0)
        assert recorder.sim_ns == 2_000_000_001
        recorder.on_message('/clock', b'\x00\x00\x00\x00' + bytes(8), 0)  # big-endian
        assert recorder.sim_ns == 2_000_000_001
        assert recorder.error is None
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    writer.close()
    assert BagReader(tmp_path / 'bag').message_count == 3
