"""Realtime sim + controller with an outside client: one-leg-at-a-time footsteps (0.3 s
apart, 0.24 s swings) and 0.1 m/s on /cmd_vel. The robot walks >= 0.5 m in 14 s of sim time
without falling or damping; the nodes' /diagnostics report what the graph did."""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_common.constants import FL, FR, RL, RR
from gaitnet_msgs.msg import ControllerStatus, FootstepAction
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from nodes import ros2_run, wait_log
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for

SIM_SECONDS = 14.0
ORDER = (RL, FL, RR, FR)
PERIOD = 0.3  # s of sim time between footstep actions
SWING = 0.24  # s
SPEED = 0.1  # m/s forward
# Footholds ahead of the nominal foot by where the body will be at mid-stance: the swing
# plus half the stance of a 4 x 0.3 s cycle at SPEED.
DX = SPEED * (SWING + (4 * PERIOD - SWING) / 2)


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Client:
    """Sends the next leg's footstep every PERIOD s of sim time once the controller walks."""

    def __init__(self, node) -> None:
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_action = node.create_publisher(FootstepAction, 'gaitnet/footstep_action',
                                                reliable)
        self.pub_vel = node.create_publisher(Twist, 'cmd_vel', 10)
        self.lock = threading.Lock()
        self.odom: list[tuple[float, float, float]] = []  # (t, x, z)
        self.statuses: list[ControllerStatus] = []
        self.diag: dict[str, dict[str, str]] = {}
        self.walk_start: tuple[float, float] | None = None  # (t, x) when WALK was first seen
        self.next_t = 0.0
        self.sent = 0
        node.create_subscription(Odometry, 'odom', self.on_odom, 10)
        node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                 self.statuses.append, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 10)

    def on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diag[st.name] = {kv.key: kv.value for kv in st.values}

    def walking(self) -> bool:
        return any(s.mode == s.MODE_WALK for s in self.statuses[-3:])

    def on_odom(self, msg: Odometry) -> None:
        t = _t(msg.header.stamp)
        p = msg.pose.pose.position
        with self.lock:
            self.odom.append((t, p.x, p.z))
        if self.walk_start is None:
            if not self.walking():
                return
            self.walk_start = (t, p.x)
            self.next_t = t
            twist = Twist()
            twist.linear.x = SPEED
            self.twist = twist
        self.pub_vel.publish(self.twist)
        if t >= self.next_t:
            leg = ORDER[self.sent % len(ORDER)]
            self.pub_action.publish(FootstepAction(leg=leg, dx=DX, dy=0.0,
                                                   swing_duration=SWING))
            self.sent += 1
            self.next_t += PERIOD


def test_outside_client_walks_the_robot_in_realtime(tmp_path) -> None:
    sim_log, ctrl_log = tmp_path / 'sim.log', tmp_path / 'controller.log'
    with spinning_node('walk_client') as node:
        client = Client(node)
        with ros2_run('gaitnet_sim', 'sim', {'mode': 'realtime', 'terrain.kind': 'flat',
                                             'diagnostics_rate': 2.0}, sim_log), \
                ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'}, ctrl_log):
            wait_log(ctrl_log, 'controller ready', 60)
            wait_for(lambda: client.walk_start is not None, 90, 'WALK mode')
            t0, x0 = client.walk_start
            start = client.odom[0][0]
            wait_for(lambda: client.odom[-1][0] >= start + SIM_SECONDS, 300,
                     f'{SIM_SECONDS} s of sim time')
            n_diag = len(client.diag)
            wait_for(lambda: len(client.diag) >= max(n_diag, 2), 10, 'both diagnostics')
            diag = dict(client.diag)
    with client.lock:
        odom = [o for o in client.odom if o[0] <= start + SIM_SECONDS]
    t1, x1, _ = odom[-1]
    lowest = min(z for t, _, z in odom if t >= t0)
    ctrl, sim = diag['gaitnet_control'], diag['gaitnet_sim']
    summary = (f'walked {x1 - x0:.2f} m in {t1 - t0:.1f} s of walking ({t1 - start:.1f} s sim '
               f'time), lowest base z {lowest:.3f} m, {client.sent} actions; sim RTF '
               f'{sim["real_time_factor"]}, command lag p99 {sim["command_lag_ticks_p99"]} '
               f'ticks, sim holds {sim["hold_events"]}; controller holds '
               f'{ctrl["hold_events"]}, damping {ctrl["damp_events"]}, rejected actions '
               f'{ctrl["rejected_actions"]} ({ctrl["last_reject_reason"]}); MPC latency p50/p99 '
               f'{ctrl["mpc_latency_ticks_p50"]}/{ctrl["mpc_latency_ticks_p99"]} ticks')
    print(summary)
    assert not any(s.mode == s.MODE_DAMPING for s in client.statuses), summary
    assert ctrl['damp_events'] == '0', summary
    assert 'damping mode' not in ctrl_log.read_text()
    assert 'termination' not in sim_log.read_text(), summary
    assert lowest > 0.2, summary
    assert x1 - x0 >= 0.5, summary
    assert int(sim['command_lag_ticks_max']) <= int(sim['max_command_lag']), summary
    # The MPC ran in the worker, and its solutions mostly came back within one MPC period
    # (25 ticks), before the next problem was due.
    assert ctrl['mpc_in_worker'] == 'true', summary
    assert 1 <= int(ctrl['mpc_latency_ticks_p50']) <= 25, summary
