"""Realtime sim + controller: a process that stops for a while holds, it does not damp.

- The sim frozen for 0.4 s (SIGSTOP, longer than the controller's 0.25 s stale timeout):
  the sim's clock stops too, so the controller holds its last command (a frozen world).
- The controller frozen for 0.2 s: the sim waits at its lag bound (5 ticks) instead of
  running on with an ever older command; no command timeout.
The robot keeps walking; the events are in both nodes' /diagnostics.
"""

from __future__ import annotations

import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_msgs.msg import ControllerStatus
from nav_msgs.msg import Odometry
from nodes import ros2_run, wait_log
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for


def test_stopped_processes_hold_and_do_not_damp(tmp_path) -> None:
    sim_log, ctrl_log = tmp_path / 'sim.log', tmp_path / 'controller.log'
    statuses: list[ControllerStatus] = []
    odom: list[Odometry] = []
    diag: dict[str, dict[str, str]] = {}
    updates: list[tuple[str, float]] = []

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            diag[st.name] = {kv.key: kv.value for kv in st.values}
            updates.append((st.name, time.monotonic()))

    def fresh_diag() -> dict[str, dict[str, str]]:
        """Both nodes' diagnostics, each published at least twice after now."""
        t = time.monotonic()

        def fresh() -> bool:
            names = [n for n, u in list(updates) if u > t]
            return names.count('gaitnet_sim') >= 2 and names.count('gaitnet_control') >= 2

        wait_for(fresh, 60, 'newer diagnostics')
        return {k: dict(v) for k, v in diag.items()}

    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with spinning_node('hold_probe') as node:
        node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                 statuses.append, reliable)
        node.create_subscription(Odometry, 'odom', odom.append, 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
        with ros2_run('gaitnet_sim', 'sim', {'mode': 'realtime', 'terrain.kind': 'flat',
                                             'diagnostics_rate': 5.0}, sim_log) as sim, \
                ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'},
                         ctrl_log) as ctrl:
            wait_log(ctrl_log, 'controller ready', 60)
            wait_for(lambda: any(s.mode == s.MODE_WALK for s in statuses), 90, 'WALK mode')
            before = fresh_diag()
            os.kill(sim.pid, signal.SIGSTOP)
            time.sleep(0.4)
            os.kill(sim.pid, signal.SIGCONT)
            t_odom = len(odom)
            wait_for(lambda: len(odom) > t_odom + 25, 60, '0.5 s of sim time after the freeze')
            after_sim = fresh_diag()
            os.kill(ctrl.pid, signal.SIGSTOP)
            time.sleep(0.2)
            os.kill(ctrl.pid, signal.SIGCONT)
            t_odom = len(odom)
            wait_for(lambda: len(odom) > t_odom + 25, 60, '0.5 s of sim time after the stop')
            after_ctrl = fresh_diag()
            z = odom[-1].pose.pose.position.z
            mode = statuses[-1].mode
    c0, c1 = before['gaitnet_control'], after_sim['gaitnet_control']
    s1, s2 = after_sim['gaitnet_sim'], after_ctrl['gaitnet_sim']
    c2 = after_ctrl['gaitnet_control']
    summary = (f'controller holds {c0["hold_events"]} -> {c1["hold_events"]} -> '
               f'{c2["hold_events"]}, damping {c2["damp_events"]}; sim lag waits '
               f'{s1["hold_events"]} -> {s2["hold_events"]} ({s1["lag_wait_s"]} -> '
               f'{s2["lag_wait_s"]} s), command timeouts {s2["command_timeouts"]}, z {z:.3f}')
    print(summary)
    assert c2['damp_events'] == '0' and 'damping mode' not in ctrl_log.read_text(), summary
    assert int(c1['hold_events']) > int(c0['hold_events']), summary  # the frozen sim: held
    assert int(c1.get('events_hold_wall', '0')) >= 1, summary
    # The stopped controller: the sim waited for it, about as long as it was stopped.
    assert int(s2['hold_events']) > int(s1['hold_events']), summary
    assert float(s2['lag_wait_s']) - float(s1['lag_wait_s']) >= 0.15, summary
    assert int(s2['lag_releases']) == 0, summary
    assert s2['command_timeouts'] == '0', summary
    assert mode == ControllerStatus.MODE_WALK and z > 0.22, summary
