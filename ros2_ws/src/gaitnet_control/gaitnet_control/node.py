"""`ros2 run gaitnet_control controller`: convex MPC + PD as a ROS 2 node.

A thin shell over gaitnet_control.controller.Controller. Every /gaitnet/robot_state
message is one control tick: the core computes the JointCommand for that state, which is
published with the state's `tick` (the sim's lockstep waits on it). Footstep actions and
/cmd_vel take effect at the next tick. Every `status_period_ticks` ticks (default: every
planner tick) a ControllerStatus for exactly that tick is published.

Lockstep: the state that follows a planner tick p is held until the HeightMap of tick p
(and, with `wait_for_planner: true`, the planner's FootstepAction for tick p) has arrived,
so both take effect at tick p + 1 exactly as in the in-process loop. The sim must publish
its height map every `planner_period_ticks` ticks (its default heightmap_rate). A
steady-clock watchdog (realtime only) switches to damping when states stop for longer than
the stale timeout.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaitnet_common import ros_io
from gaitnet_common.rosutil import declare_config, run_node
from gaitnet_common.types import HeightMap
from gaitnet_msgs.msg import ControllerStatus as ControllerStatusMsg
from gaitnet_msgs.msg import FootstepAction as FootstepActionMsg
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
from geometry_msgs.msg import Twist
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from gaitnet_control.controller import Controller, ControllerConfig

MODE_IDS = {'STANDUP': ControllerStatusMsg.MODE_STANDUP, 'STAND': ControllerStatusMsg.MODE_STAND,
            'WALK': ControllerStatusMsg.MODE_WALK, 'DAMPING': ControllerStatusMsg.MODE_DAMPING}


@dataclass
class ControllerNodeConfig:
    """Parameters of the controller node (ROS parameters of the same names)."""

    mode: str = 'realtime'  # 'realtime' | 'lockstep' (must match the sim)
    wait_for_planner: bool = False  # lockstep only: hold ticks until the planner's action
    planner_period_ticks: int = 40  # control ticks per planner decision (1 kHz / 25 Hz)
    status_period_ticks: int = 40  # control ticks per ControllerStatus
    watchdog_rate: float = 200.0  # Hz (steady clock) of the stale-state watchdog
    # The watchdog always runs in realtime; in lockstep a slow peer is not a fault, so it
    # runs only when asked (tests of the damping path).
    watchdog_in_lockstep: bool = False


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__('controller')
        self.cfg = declare_config(self, ControllerNodeConfig())
        if self.cfg.mode not in ('realtime', 'lockstep'):
            raise ValueError(f"mode must be 'realtime' or 'lockstep', got {self.cfg.mode!r}")
        # The core's ControllerConfig fields are parameters too (mpc_horizon, mu, ...).
        self.core_cfg = declare_config(self, ControllerConfig())
        self.core = Controller(self.core_cfg)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.last_state_wall: float | None = None
        self.stale = False
        self.last_tick = -1
        self.last_reply: JointCommandMsg | None = None
        self.last_status: ControllerStatusMsg | None = None
        self.held: deque[RobotStateMsg] = deque()
        self.actions: dict[int, FootstepActionMsg] = {}
        self.heightmaps: dict[int, HeightMap] = {}
        self.overruns = 0
        self.solve_ms: deque[float] = deque(maxlen=200)
        self.tick_ms: deque[float] = deque(maxlen=5000)
        self.bad_inputs = 0
        self.last_bad_input = ''

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_cmd = self.create_publisher(JointCommandMsg, 'gaitnet/joint_command', reliable)
        self.pub_status = self.create_publisher(ControllerStatusMsg,
                                                'gaitnet/controller_status', reliable)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # Realtime answers the newest state only (a queue of old states would put every
        # command behind by the queue's length when the node falls behind); lockstep
        # needs every state.
        state_depth = 1 if self.cfg.mode == 'realtime' else 100
        self.create_subscription(RobotStateMsg, 'gaitnet/robot_state', self.on_state,
                                 QoSProfile(depth=state_depth,
                                            reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(FootstepActionMsg, 'gaitnet/footstep_action', self.on_action,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(Twist, 'cmd_vel', self.on_cmd_vel, 10)
        self.create_subscription(HeightMapMsg, 'gaitnet/heightmap', self.on_heightmap, 10)
        if self.cfg.mode == 'realtime' or self.cfg.watchdog_in_lockstep:
            self.create_timer(1.0 / self.cfg.watchdog_rate, self.watchdog, clock=self.steady)
        self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
        self.get_logger().info(f'controller ready: mode {self.cfg.mode}, '
                               f'wait_for_planner {self.cfg.wait_for_planner}')

    # ---------------------------------------------------------------- inputs
    def on_cmd_vel(self, msg: Twist) -> None:
        u = np.array([msg.linear.x, msg.linear.y, msg.angular.z])
        if not self.core.set_command(u):
            self.reject_input(f'/cmd_vel {u.tolist()} is not finite')

    def on_heightmap(self, msg: HeightMapMsg) -> None:
        try:
            hm = ros_io.msg_to_heightmap(msg)
        except ros_io.MessageError as exc:
            self.reject_input(f'heightmap: {exc}')
            return
        if self.cfg.mode == 'lockstep':
            self.heightmaps[hm.tick] = hm  # applied in tick order by drain()
            self.drain()
        else:
            self.core.update_heightmap(hm)

    def on_action(self, msg: FootstepActionMsg) -> None:
        if self.cfg.mode == 'lockstep' and self.cfg.wait_for_planner:
            self.actions[int(msg.tick)] = msg
            self.drain()
            return
        self.submit(msg)

    def submit(self, msg: FootstepActionMsg) -> None:
        ok, why = self.core.submit_action(ros_io.msg_to_action(msg))
        if not ok:
            self.get_logger().warn(f'rejected footstep action (leg {msg.leg}): {why}',
                                   throttle_duration_sec=1.0)

    def reject_input(self, why: str) -> None:
        self.bad_inputs += 1
        self.last_bad_input = why
        self.get_logger().warn(f'rejected input: {why}', throttle_duration_sec=1.0)

    def on_state(self, msg: RobotStateMsg) -> None:
        self.last_state_wall = self.steady.now().nanoseconds * 1e-9
        tick = int(msg.tick)
        if tick < self.last_tick and tick == 0:  # the sim was reset
            self.core.reset()
            self.last_tick = -1
            self.actions.clear()
            self.heightmaps.clear()
            self.held.clear()
        if tick <= self.last_tick or any(int(h.tick) == tick for h in self.held):
            # A lockstep re-send (a peer may have missed something): answer with the same
            # command and status again; the core never sees a tick twice.
            if tick == self.last_tick and self.last_reply is not None:
                self.pub_cmd.publish(self.last_reply)
            if self.last_status is not None:
                self.pub_status.publish(self.last_status)
            return
        self.held.append(msg)
        self.drain()

    def drain(self) -> None:
        """Process held states in order, each once the inputs of the tick before are in.

        Lockstep keeps the in-process order exactly: after the command for a planner tick p,
        the height map of tick p is applied, then the planner's action for tick p is
        submitted (wait_for_planner), and only then is the state of tick p + 1 processed.
        """
        period = self.cfg.planner_period_ticks
        lockstep = self.cfg.mode == 'lockstep'
        while self.held:
            msg = self.held[0]
            tick = int(msg.tick)
            if lockstep and tick > 0 and (tick - 1) % period == 0:
                hm = self.heightmaps.get(tick - 1)
                if hm is None:
                    return  # wait for the height map of tick - 1
                if self.cfg.wait_for_planner:
                    action = self.actions.get(tick - 1)
                    if action is None:
                        return  # wait for the planner's decision on tick - 1
                self.core.update_heightmap(hm)
                if self.cfg.wait_for_planner:
                    self.submit(self.actions.pop(tick - 1))
                self.actions = {t: a for t, a in self.actions.items() if t >= tick}
                self.heightmaps = {t: h for t, h in self.heightmaps.items() if t >= tick}
            self.held.popleft()
            self.control_tick(msg)

    # ---------------------------------------------------------------- the tick
    def control_tick(self, msg: RobotStateMsg) -> None:
        t0 = time.perf_counter()
        tick = int(msg.tick)
        try:
            state = ros_io.msg_to_state(msg)
        except ros_io.MessageError as exc:
            self.reject_input(f'robot_state: {exc}')
            state = None
        if state is None:
            cmd = self.core.notify_stale()
        else:
            self.stale = False
            solves = self.core.mpc_solves
            cmd = self.core.step(state)
            if self.core.mpc_solves != solves:
                self.solve_ms.append(self.core.mpc_solve_ms)
        t = ros_io.stamp_to_sec(msg.header.stamp)
        reply = ros_io.command_to_msg(cmd, tick, t)
        self.pub_cmd.publish(reply)
        self.last_reply = reply
        self.last_tick = tick
        if tick % self.cfg.status_period_ticks == 0:
            self.publish_status(tick, t)
        elapsed = time.perf_counter() - t0
        self.tick_ms.append(elapsed * 1e3)
        if elapsed > self.core_cfg.control_dt:
            self.overruns += 1

    def watchdog(self) -> None:
        if self.last_state_wall is None or self.stale:
            return
        age = self.steady.now().nanoseconds * 1e-9 - self.last_state_wall
        if age > self.core_cfg.stale_timeout:
            self.stale = True
            cmd = self.core.notify_stale(age)
            self.pub_cmd.publish(ros_io.command_to_msg(cmd, self.last_tick, 0.0))
            self.get_logger().warn(f'robot_state stale for {age * 1e3:.0f} ms: damping mode')
            self.publish_status(self.last_tick, 0.0)

    # ---------------------------------------------------------------- outputs
    def publish_status(self, tick: int, t: float) -> None:
        s = self.core.status()
        m = ControllerStatusMsg()
        m.header.stamp = ros_io.stamp(t)
        m.tick = max(int(tick), 0)
        m.mode = MODE_IDS[s.mode]
        m.mode_reason = s.mode_reason
        m.in_swing = [bool(v) for v in s.in_swing]
        m.swing_remaining = [float(v) for v in s.swing_remaining]
        m.mpc_solve_ms = float(s.mpc_solve_ms)
        m.mpc_solve_ms_p99 = float(np.percentile(self.solve_ms, 99)) if self.solve_ms else 0.0
        m.accepted_actions = int(s.accepted)
        m.rejected_actions = int(s.rejected)
        m.last_reject_reason = s.last_reject_reason
        m.overruns = int(self.overruns)
        self.pub_status.publish(m)
        self.last_status = m

    def publish_diagnostics(self) -> None:
        s = self.core.status()
        ticks = np.array(self.tick_ms) if self.tick_ms else np.zeros(1)
        status = DiagnosticStatus(name='gaitnet_control', hardware_id='go1')
        status.level = DiagnosticStatus.WARN if s.mode == 'DAMPING' else DiagnosticStatus.OK
        status.message = f'{s.mode}: {s.mode_reason}'
        values = {
            'mode': s.mode, 'tick': str(self.last_tick),
            'tick_ms_p50': f'{np.percentile(ticks, 50):.3f}',
            'tick_ms_p99': f'{np.percentile(ticks, 99):.3f}',
            'mpc_solve_ms_p50': f'{np.percentile(self.solve_ms, 50):.3f}'
            if self.solve_ms else 'nan',
            'mpc_solve_ms_p99': f'{np.percentile(self.solve_ms, 99):.3f}'
            if self.solve_ms else 'nan',
            'overruns': str(self.overruns), 'accepted_actions': str(s.accepted),
            'rejected_actions': str(s.rejected), 'last_reject_reason': s.last_reject_reason,
            'rejected_inputs': str(self.bad_inputs), 'last_rejected_input': self.last_bad_input,
            'landing_error_median_m': f'{s.landing_error_median:.4f}'
            if not math.isnan(s.landing_error_median) else 'nan',
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.pub_diag.publish(DiagnosticArray(status=[status]))


def main(args: list[str] | None = None) -> None:
    raise SystemExit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
