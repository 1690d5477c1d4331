"""A node inside a tool's own process that commands a forward speed on /cmd_vel.

The demo's monitor and `evaluate.py --via-ros`'s probe both need one: its own rclpy context
(so it coexists with anything else in the process), a Twist re-published on a timer (late
subscribers get it too), and an executor spinning in a daemon thread. Subclasses add their
subscriptions in __init__ and then call spin().
"""

from __future__ import annotations

import threading


class CommandNode:
    """Own context + node, /cmd_vel Twist (linear.x = speed) every `period` s."""

    def __init__(self, name: str, speed: float, period: float) -> None:
        from geometry_msgs.msg import Twist
        import rclpy

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        # No parameter services: six fewer entities in the wait set rclpy rebuilds on every
        # wake (the monitor takes robot_state at 1 kHz)
        self.node = rclpy.create_node(name, context=self.context,
                                      start_parameter_services=False)
        self.twist = Twist()
        self.twist.linear.x = float(speed)
        self.pub = self.node.create_publisher(Twist, 'cmd_vel', 10)
        self.node.create_timer(period, lambda: self.pub.publish(self.twist))
        self.executor = None
        self.thread: threading.Thread | None = None

    def spin(self) -> None:
        """Start the executor thread (after the subclass created its subscriptions)."""
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def subscribers(self) -> int:
        """Subscriptions matched to /cmd_vel."""
        return self.pub.get_subscription_count()

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown()
        if self.thread is not None:
            self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


__all__ = ['CommandNode']
