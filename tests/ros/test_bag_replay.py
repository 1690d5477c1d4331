"""`ros2 bag play` of a recorded robot_state onto a live realtime graph (sim + controller):
every replayed state is rejected by its tick and counted, the player is reported as a second
publisher on /gaitnet/robot_state, and the robot stays up."""

from __future__ import annotations

import shutil
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from gaitnet_msgs.msg import RobotState
from gaitnet_tools.bag_format import BagReader, BagWriter, qos_to_dict
from nav_msgs.msg import Odometry
from nodes import ros2_run, wait_log
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosutil import spinning_node, wait_for

# wall seconds of the live stream recorded (and replayed): several publisher-count checks
# worth, and longer than the controller's 1 s diagnostics period
RECORD_S = 3.0


def rejected_states(d: dict[str, str]) -> int:
    return sum(int(v) for k, v in d.items() if k.startswith('rejected_robot_state'))


def test_bag_play_of_robot_state_onto_a_live_graph_is_ignored_and_warned(tmp_path) -> None:
    sim_log, ctrl_log = tmp_path / 'sim.log', tmp_path / 'controller.log'
    raws: list[tuple[bytes, int]] = []
    recording = {'on': False}
    z: list[float] = []
    diag: dict[str, dict[str, str]] = {}
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_state(raw: bytes) -> None:
        if recording['on']:
            raws.append((raw, time.time_ns()))

    def on_diag(m: DiagnosticArray) -> None:
        diag.update({s.name: {kv.key: kv.value for kv in s.values} for s in m.status})

    with spinning_node('replay_probe') as node:
        node.create_subscription(RobotState, 'gaitnet/robot_state', on_state, reliable,
                                 raw=True)
        node.create_subscription(Odometry, 'odom', lambda m: z.append(m.pose.pose.position.z),
                                 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
        with ros2_run('gaitnet_sim', 'sim', {'mode': 'realtime', 'terrain.kind': 'flat'},
                      sim_log), \
                ros2_run('gaitnet_control', 'controller', {'mode': 'realtime'},
                         ctrl_log) as ctrl:
            wait_log(ctrl_log, 'controller ready', 60)
            # STAND, or WALK right after it (no planner: no steps, it stands); /diagnostics
            # comes at 1 Hz and may not catch a short STAND phase.
            wait_for(lambda: diag.get('gaitnet_control', {}).get('mode') in ('STAND', 'WALK'),
                     90, 'the controller standing')
            recording['on'] = True
            time.sleep(RECORD_S)
            recording['on'] = False
            folder = tmp_path / 'live_states'
            writer = BagWriter(folder)
            # The player offers the recorded QoS, keep-last with the recorded depth. The sim's
            # 10 would let the player's writer drop its oldest unacknowledged states once the
            # controller's lane falls ~10 ms behind (a slow machine, the live stream beside the
            # replay), and those never reach the controller to be counted: the bag offers a
            # second's worth (as a `ros2 bag record` of a deeper publisher would).
            writer.add_topic('/gaitnet/robot_state', 'gaitnet_msgs/msg/RobotState',
                             [qos_to_dict(QoSProfile(depth=1000,
                                                     reliability=ReliabilityPolicy.RELIABLE))])
            for raw, t in raws:
                writer.write('/gaitnet/robot_state', raw, t)
            writer.close()
            played = BagReader(folder).message_count
            assert played == len(raws) > 20, (played, len(raws))
            first_tick = deserialize_message(raws[0][0], RobotState).tick
            # the live stream moves on past the recording before the replay starts
            time.sleep(1.5)
            before = dict(diag['gaitnet_control'])
            n_z = len(z)
            exe = shutil.which('ros2')
            assert exe is not None
            run = subprocess.run([exe, 'bag', 'play', str(folder), '--wait-for-subscribers',
                                  '20'], capture_output=True, text=True, timeout=120)
            assert run.returncode == 0, run.stderr
            t_end = time.monotonic()
            # Every replayed state the controller received is rejected; the first may be
            # lost to discovery (a volatile writer's message sent before this reader matched
            # it from its side), hence the one message of slack.
            try:
                wait_for(lambda: rejected_states(diag['gaitnet_control'])
                         >= rejected_states(before) + played - 1, 20,
                         f'{played} replayed states counted as rejected')
            except AssertionError as exc:
                raise AssertionError(f'{exc}: rejected before {rejected_states(before)}, now '
                                     f'{rejected_states(diag["gaitnet_control"])}; before '
                                     f'{before}, now {diag["gaitnet_control"]}; '
                                     f'player: {run.stdout[-500:]} {run.stderr[-500:]}') from exc
            wait_for(lambda: time.monotonic() > t_end + 1.0, 5, 'one more second')
            after = dict(diag['gaitnet_control'])
            heights = z[n_z:]  # before the nodes stop (the sim outlives the controller)
            assert ctrl.poll() is None
    log = ctrl_log.read_text()
    assert 'detected second_publisher' in log and '/gaitnet/robot_state' in log
    assert int(after['second_publisher_events_robot_state']) >= 1
    assert int(after['rejected_robot_state_out_of_order']) \
        + int(after.get('rejected_robot_state_duplicate', '0')) \
        - int(before.get('rejected_robot_state_out_of_order', '0')) \
        - int(before.get('rejected_robot_state_duplicate', '0')) >= played - 1
    assert after['mode'] in ('STAND', 'WALK'), after['mode']
    assert after['damp_events'] == before['damp_events']
    assert min(heights) > 0.2
    assert log.count('rejected robot_state_out_of_order') < 20  # rate-limited
    print(f'replayed {played} states (ticks from {first_tick}): '
          f'{rejected_states(after) - rejected_states(before)} rejections counted')
