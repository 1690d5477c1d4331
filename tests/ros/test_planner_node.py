"""The planner node in lockstep, fed by hand over real DDS: a lost input never stalls it.

Inputs come from the real sim core (flat ground, standing robot) at ticks 0, 40 and 80. The
state of tick 0 (gaitnet/planner_state) is never sent, as when a replay's first messages go
missing: tick 0 gets no decision, and ticks 40 and 80 are decided as soon as their inputs are in.
"""

from __future__ import annotations

import time

from gaitnet_common import ros_io
from gaitnet_msgs.msg import ControllerStatus, FootstepAction, HeightMap, RobotState
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
from nodes import ros2_run, wait_log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosutil import publish_acked, spinning_node, wait_for
from std_msgs.msg import UInt64

PERIOD = 40  # physics ticks per planner tick


def _inputs() -> dict[int, tuple[RobotState, HeightMap, ControllerStatus]]:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    sim.reset(seed=0)
    out = {}
    for tick in (0, PERIOD, 2 * PERIOD):
        while sim.tick < tick:
            sim.step(None)
        s = sim.state()
        status = ControllerStatus(tick=tick, mode=ControllerStatus.MODE_WALK,
                                  in_swing=[False] * 4)
        status.header.stamp = ros_io.stamp(s.time)
        out[tick] = (ros_io.state_to_msg(s), ros_io.heightmap_to_msg(sim.heightmap(), s.time),
                     status)
    return out


def test_lockstep_planner_skips_a_tick_whose_state_was_lost(tmp_path) -> None:
    inputs = _inputs()
    log = tmp_path / 'planner.log'
    actions: dict[int, FootstepAction] = {}
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with spinning_node('planner_probe') as node:
        node.create_subscription(FootstepAction, 'gaitnet/footstep_action',
                                 lambda m: actions.setdefault(m.tick, m), reliable)
        pubs = {name: node.create_publisher(cls, f'gaitnet/{name}', reliable)
                for name, cls in (('planner_state', RobotState), ('heightmap', HeightMap),
                                  ('controller_status', ControllerStatus))}
        with ros2_run('gaitnet_planner', 'planner', {'mode': 'lockstep', 'policy': 'scripted'},
                      log):
            wait_log(log, 'planner ready', 60)
            wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20,
                     'the planner subscribing')
            wait_for(lambda: node.count_publishers('/gaitnet/footstep_action') > 0, 20,
                     'the planner publishing actions')
            state0, hm0, status0 = inputs[0]
            publish_acked(pubs['heightmap'], hm0, 20, 'heightmap 0')
            publish_acked(pubs['controller_status'], status0, 20, 'status 0')
            # tick 0's state is lost: the planner must wait for it, not decide blind
            tick = PERIOD
            state, hm, status = inputs[tick]
            publish_acked(pubs['planner_state'], state, 20, f'state {tick}')
            publish_acked(pubs['controller_status'], status, 20, f'status {tick}')
            time.sleep(0.5)  # time for a wrong decision to arrive
            assert not actions, f'decided before tick {tick} was complete: {actions}'
            publish_acked(pubs['heightmap'], hm, 20, f'heightmap {tick}')
            wait_for(lambda: tick in actions, 20, f'the decision of tick {tick}')
            tick = 2 * PERIOD
            state, hm, status = inputs[tick]
            for name, msg in (('heightmap', hm), ('planner_state', state),
                              ('controller_status', status)):
                publish_acked(pubs[name], msg, 20, f'{name} {tick}')
            wait_for(lambda: tick in actions, 20, f'the decision of tick {tick}')
            # a late state of tick 0 decides nothing: that tick is over
            publish_acked(pubs['planner_state'], state0, 20, 'the late state 0')
            time.sleep(0.5)
        text = log.read_text()
    assert sorted(actions) == [PERIOD, 2 * PERIOD], sorted(actions)
    assert 'tick 0: its planner_state never came before tick 40 was complete' in text, text


def test_realtime_height_maps_before_any_state_and_after_an_episode_change(tmp_path) -> None:
    """Realtime: a planner started mid-run answers height maps before any state (a
    no-action: no state yet); after an episode change a height map far beyond tick 0 (a stray
    one of the old episode) is rejected, and the new episode's maps wait for their states:
    a map is decided when the state of its tick comes, or when the next map comes."""
    inputs = _inputs()
    _, hm, _ = inputs[0]
    log = tmp_path / 'planner.log'
    actions: dict[int, FootstepAction] = {}
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    with spinning_node('planner_realtime_probe') as node:
        node.create_subscription(FootstepAction, 'gaitnet/footstep_action',
                                 lambda m: actions.setdefault(m.tick, m), reliable)
        maps = node.create_publisher(HeightMap, 'gaitnet/heightmap', reliable)
        states = node.create_publisher(RobotState, 'gaitnet/planner_state', reliable)
        episodes = node.create_publisher(UInt64, 'gaitnet/episode', latched)
        with ros2_run('gaitnet_planner', 'planner', {'mode': 'realtime', 'policy': 'scripted'},
                      log):
            wait_log(log, 'planner ready', 60)
            wait_for(lambda: maps.get_subscription_count() > 0
                     and episodes.get_subscription_count() > 0, 20, 'the planner subscribing')
            wait_for(lambda: node.count_publishers('/gaitnet/footstep_action') > 0, 20,
                     'the planner publishing actions')
            publish_acked(episodes, UInt64(data=7), 20, 'episode 7')
            hm.tick = 5000
            publish_acked(maps, hm, 20, 'heightmap 5000')
            wait_for(lambda: 5000 in actions, 20, 'the answer to heightmap 5000')
            publish_acked(episodes, UInt64(data=8), 20, 'episode 8')
            wait_log(log, 'sim episode 8: planner reset', 20)
            hm.tick = 5040
            publish_acked(maps, hm, 20, 'the stray heightmap 5040')
            wait_log(log, 'rejected heightmap_far_future', 20)
            wait_for(lambda: states.get_subscription_count() > 0, 20, 'planner_state matched')
            state, hm, _ = inputs[PERIOD]
            publish_acked(maps, hm, 20, f'heightmap {PERIOD} of episode 8')
            time.sleep(0.5)  # time for a decision without its state to arrive
            assert PERIOD not in actions, 'decided on a height map before any state of it'
            publish_acked(states, state, 20, f'planner_state {PERIOD}')
            wait_for(lambda: PERIOD in actions, 20, f'the answer to heightmap {PERIOD}')
            # a map whose state is late: answered (on the latest state) when the next comes
            for tick in (2 * PERIOD, 3 * PERIOD):
                hm.tick = tick
                publish_acked(maps, hm, 20, f'heightmap {tick}')
            wait_for(lambda: 2 * PERIOD in actions, 20, f'the answer to heightmap {2 * PERIOD}')
            time.sleep(0.5)
    assert 5040 not in actions
    assert 3 * PERIOD not in actions, 'the newest map waits for its state'
