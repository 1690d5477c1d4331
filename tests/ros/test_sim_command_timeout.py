"""The sim's command timeout over real DDS: SIGKILL of the controller in realtime leaves no
torque on the motors; the sim switches to joint damping within 50 ms of sim time."""

from __future__ import annotations

import signal

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_msgs.msg import JointCommand, RobotState
from nodes import ros2_run, wait_log
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosutil import spinning_node, wait_for

KD = 1.0  # SimConfig.default_kd


def is_damping(prev: RobotState, cur: RobotState) -> bool:
    """cur's effort (the torque of the step from prev's tick) is -kd * prev's qd exactly."""
    return bool(np.allclose(cur.joint_effort, -KD * np.asarray(prev.joint_velocity),
                            atol=1e-9, rtol=0.0))


def test_controller_sigkill_gives_damping_within_50_ms_of_sim_time(tmp_path) -> None:
    sim_log, ctrl_log = tmp_path / 'sim.log', tmp_path / 'controller.log'
    states: list[RobotState] = []
    commands: list[JointCommand] = []
    diags: list[DiagnosticArray] = []
    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    sim_params = {'mode': 'realtime', 'terrain.kind': 'flat', 'command_timeout': 0.04,
                  'diagnostics_rate': 20.0}

    def sim_diag() -> dict[str, str]:
        for d in reversed(diags):
            for st in d.status:
                if st.name == 'gaitnet_sim':
                    return {kv.key: kv.value for kv in st.values}
        return {}

    with spinning_node('timeout_probe') as node:
        node.create_subscription(RobotState, 'gaitnet/robot_state', states.append, deep)
        node.create_subscription(JointCommand, 'gaitnet/joint_command', commands.append, deep)
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        with ros2_run('gaitnet_sim', 'sim', sim_params, sim_log), \
                ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'},
                         ctrl_log) as ctrl:
            wait_log(ctrl_log, 'controller ready', 60)
            wait_for(lambda: bool(states) and states[-1].tick > 1500, 60, '1.5 s of control')
            wait_for(lambda: 'command_timeouts' in sim_diag(), 10, 'sim diagnostics')
            before = int(sim_diag()['command_timeouts'])  # a loaded machine may stall
            # The sim is at this tick or later when the controller dies.
            kill_tick = states[-1].tick
            ctrl.send_signal(signal.SIGKILL)
            ctrl.wait(timeout=10)
            wait_for(lambda: states[-1].tick > kill_tick + 300, 30,
                     '0.3 s of sim time after the kill')
            wait_for(lambda: sim_diag().get('command_timed_out') == 'true', 10,
                     'the timeout in /diagnostics')
            n_diag = len(diags)
            wait_for(lambda: len(diags) > n_diag + 2, 10, 'newer diagnostics')
            diag = sim_diag()
            assert diag['command_timed_out'] == 'true'
            end_tick = states[-1].tick
            # One event; a command delivered late after it (the machine under load) may
            # revive the hold once more, and its expiry counts as a second event.
            events = int(diag['command_timeouts']) - before
            assert events >= 1
            accepted = int(diag['last_command_tick'])  # the dead controller's last command
    by_tick = {s.tick: s for s in states}
    damped = [k for k in range(accepted + 1, end_tick + 1)
              if k - 1 in by_tick and k in by_tick and is_damping(by_tick[k - 1], by_tick[k])]
    assert damped, (kill_tick, accepted, end_tick)
    first = damped[0]
    # The last command was in force for exactly command_timeout (40 ms) of sim time: the
    # step of tick accepted + 40 applies damping (state accepted + 41 shows its torque).
    assert first == accepted + 41, (kill_tick, accepted, first)
    assert accepted > 1000, 'the last command came from the live controller'
    later = [k for k in range(first + 1, min(first + 200, end_tick))
             if k - 1 in by_tick and k in by_tick]
    assert later and all(is_damping(by_tick[k - 1], by_tick[k]) for k in later)
    assert sim_log.read_text().count('no valid JointCommand') == before + events  # per event
    print(f'kill at sim tick >= {kill_tick}, last command applied at tick {accepted}, '
          f'damping from tick {first}: {first - kill_tick} ms after the kill (upper bound)')
