"""A full disk while recording: the recorder stops writing with a logged error instead of an
exception that ends its executor thread, and the messages written before stay readable."""

from __future__ import annotations

import errno
from pathlib import Path

from gaitnet_tools.bag_format import BagReader, BagWriter
from gaitnet_tools.bag_record import Recorder, _close_after_failure
import rclpy


def test_recorder_stops_on_enospc_and_keeps_what_was_written(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    real_write, written = writer.write, []

    def write(topic: str, data: bytes, log_ns: int, publish_ns: int = 0) -> None:
        if len(written) == 5:
            raise OSError(errno.ENOSPC, 'No space left on device')
        written.append(data)
        real_write(topic, data, log_ns, publish_ns)

    writer.write = write  # type: ignore[method-assign]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('disk_full_recorder', context=context,
                             start_parameter_services=False)
    try:
        recorder = Recorder(node, writer, ['/chatter'])
        recorder.recorded.add('/chatter')
        cdr = b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00\x00'  # std_msgs/String 'hi'
        for _ in range(8):
            recorder.on_message('/chatter', cdr, 0)  # never raises
        assert recorder.error is not None and recorder.error.errno == errno.ENOSPC
        assert len(written) == 5
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    _close_after_failure(writer)
    assert BagReader(tmp_path / 'bag').message_count == 5


def test_close_after_failure_swallows_a_failing_close(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'bag')

    def close() -> dict:
        raise OSError(errno.ENOSPC, 'No space left on device')

    writer.close = close  # type: ignore[method-assign]
    _close_after_failure(writer)  # no exception: the chunks on disk are what is left
