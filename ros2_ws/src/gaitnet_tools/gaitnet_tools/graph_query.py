"""A short-lived node of the ros2 subset's graph queries (topic, node, service and param
sub-commands): discovery, topic types and spinning."""

from __future__ import annotations

import os
import time

DISCOVERY_S = 1.0  # how long graph queries wait for discovery


class GraphQuery:
    """A short-lived node for graph queries and subscriptions."""

    def __init__(self, name: str, use_sim_time: bool = False) -> None:
        import rclpy
        from rclpy.parameter import Parameter

        rclpy.init()
        overrides = [Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)]
        self.node = rclpy.create_node(f'_ros2cli_{name}_{os.getpid()}',
                                      parameter_overrides=overrides,
                                      start_parameter_services=False)
        self.rclpy = rclpy

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            remaining = max(0.0, end - time.monotonic())
            self.rclpy.spin_once(self.node, timeout_sec=min(0.05, remaining))

    def topics(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def discover(self, minimum: float = DISCOVERY_S, maximum: float = 4 * DISCOVERY_S) -> None:
        """Spin until the graph stops changing (0.5 s without news), within [min, max] s."""
        start = time.monotonic()
        seen, changed = self.graph_snapshot(), start
        while time.monotonic() - start < maximum:
            self.spin(0.1)
            now = self.graph_snapshot()
            if now != seen:
                seen, changed = now, time.monotonic()
            elif (time.monotonic() - start >= minimum and time.monotonic() - changed >= 0.5
                  and any(now)):  # an empty graph may just not be discovered yet
                return

    def graph_snapshot(self) -> tuple:
        own = {'/parameter_events', '/rosout'}
        topics = tuple(sorted(t for t, _ in self.node.get_topic_names_and_types()
                              if t not in own))
        nodes = tuple(sorted(n for n in self.node.get_node_names()
                             if n != self.node.get_name()))
        return topics, nodes

    def wait_for_topic_type(self, topic: str, timeout: float) -> str | None:
        end = time.monotonic() + timeout
        while True:
            types = self.topics().get(topic)
            if types:
                return types[0]
            if time.monotonic() > end:
                return None
            self.spin(0.1)

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown()
