"""Helpers for tests over real DDS: a spinning node, waiting for graph conditions."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher


@contextmanager
def spinning_node(name: str) -> Iterator[Node]:
    """A node spun by its own executor thread; torn down in order on exit."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown()
        thread.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=context)


def wait_for(condition: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(0.02)


def publish_acked(pub: Publisher, msg: object, timeout: float, what: str) -> None:
    """Publish on a reliable publisher and wait until every matched subscription has it.

    DDS matches the two ends of a topic separately: this publisher can count a subscription
    (get_subscription_count) before that subscription has matched it, and a message sent in
    between arrives only after the next discovery heartbeat (seconds under load). The
    acknowledgement comes from the subscription's side, so it closes that gap.
    """
    pub.publish(msg)
    if not pub.wait_for_all_acked(Duration(seconds=timeout)):
        raise AssertionError(f'timed out after {timeout} s waiting for {what}')
