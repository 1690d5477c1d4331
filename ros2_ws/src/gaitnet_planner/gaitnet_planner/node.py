"""`ros2 run gaitnet_planner planner`: footstep cost maps + policy at the planner rate.

A thin shell over gaitnet_planner.policies. Every HeightMap (the sim publishes one per
planner tick) triggers one decision from the RobotState of the same tick, the latest
/cmd_vel and the controller's swing state; the node publishes the FootstepAction (a
no-action too), the FootstepCandidates it considered and markers for Foxglove/RViz.

The state comes from `state_topic`: by default /gaitnet/planner_state, which the sim sends at
the height-map ticks just before each map (the planner needs no 1 kHz input, and a reader
fewer on /gaitnet/robot_state lowers the sim's publishing cost at every tick);
/gaitnet/robot_state works too (a sim or a bag without planner_state).

lockstep: a decision waits until the state and the ControllerStatus of the heightmap's tick
have arrived, so it uses exactly what the in-process loop uses. It does not wait behind a
later tick whose inputs are all in: each input topic arrives in order, so the earlier tick's
missing input is lost, and that tick is skipped (counted, with a warning); at most 50 maps
(MAX_WAITING_TICKS) wait, the oldest beyond that is skipped. realtime: the latest state and
status are used; a height map newer than the latest state (or, in a new episode, before
any) waits for a state of its tick or newer, but not past the next height map (then the
latest state is used); inputs older than `stale_timeout_s` (steady clock) give a no-action
and a diagnostic.

A new episode starts on the sim's /gaitnet/episode number only. Realtime inputs must come
in tick order, at most 1000 ticks (MAX_TICK_JUMP) ahead of the newest state (after an
episode change: of tick 0, where the sim starts it; at node start the first is taken as it
comes). Every callback rejects what it cannot use (counted per cause in /diagnostics, one
log line per cause per second): height maps must have the declared grid (`heightmap_rows`
x `heightmap_cols`) and bounds, /cmd_vel is clamped to `cmd_vel_limits` (the thesis' A.3
ranges by default; beyond 10 m/s or rad/s it is rejected). Parameters are checked at start
and read-only afterwards.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaitnet_common import ros_io
from gaitnet_common.constants import COSTMAP_PITCH, NO_ACTION, NUM_LEGS, PLANNER_PERIOD_TICKS
from gaitnet_common.geometry import nominal_foot_world, yaw_of
from gaitnet_common.guard import (
    CMD_VEL_IMPLAUSIBLE,
    MAX_TICK_JUMP,
    THESIS_COMMAND_LIMITS,
    InputGuard,
    TickOrder,
    check_header,
    check_heightmap,
    check_limits,
    check_positive,
    clamp_command,
    cmd_vel_problem,
    refuse_parameter_changes,
)
from gaitnet_common.params import param
from gaitnet_common.rosutil import FastLane, declare_config, run_node, under
from gaitnet_common.types import FootstepAction, RobotState
from gaitnet_msgs.msg import ControllerStatus as ControllerStatusMsg
from gaitnet_msgs.msg import FootstepAction as FootstepActionMsg
from gaitnet_msgs.msg import FootstepCandidates as FootstepCandidatesMsg
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
from geometry_msgs.msg import Point, Twist
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, UInt64
from visualization_msgs.msg import Marker, MarkerArray

from gaitnet_planner.policies import Decision, PlannerConfig, make_policy

LEG_COLOURS = ((0.1, 0.8, 0.1), (0.1, 0.4, 1.0), (1.0, 0.6, 0.0), (0.9, 0.1, 0.1))
# Ticks kept per input while they wait for the others (lockstep): states and statuses by tick,
# and height maps waiting for both; beyond it the oldest goes (a map is skipped)
MAX_WAITING_TICKS = 50


def drop_oldest(by_tick: dict, keep: int = MAX_WAITING_TICKS) -> None:
    """Keep the `keep` newest ticks of a tick-keyed dict."""
    if len(by_tick) > keep:
        for t in sorted(by_tick)[:-keep]:
            del by_tick[t]


@dataclass
class PlannerNodeConfig:
    """Parameters of the planner node (ROS parameters of the same names)."""

    mode: str = param(
        'realtime',
        "'realtime' | 'lockstep' (must match the sim)", choices=('realtime', 'lockstep'))
    period_ticks: int = param(
        PLANNER_PERIOD_TICKS,
        'physics ticks per decision; heightmap period', lo=1)
    publish_markers: bool = param(True, '/gaitnet/planner_markers: candidates and the chosen step')
    cmd_vel_limits: tuple[float, ...] = param(
        THESIS_COMMAND_LIMITS,
        '/cmd_vel clamp: |v_x|, |v_y| m/s, |w_z| rad/s (a component beyond '
        'guard.CMD_VEL_IMPLAUSIBLE, 10, is rejected)', lo=0.0, hi=CMD_VEL_IMPLAUSIBLE,
        constraint='3 entries')
    heightmap_rows: int = param(25, "cells per leg patch along x (the sim's heightmap.rows)", lo=1)
    heightmap_cols: int = param(25, "cells per leg patch along y (the sim's heightmap.cols)", lo=1)
    state_topic: str = param(
        'gaitnet/planner_state',
        "RobotState input: the sim's planner-rate 'gaitnet/planner_state', or the 1 kHz "
        "'gaitnet/robot_state'", choices=('gaitnet/planner_state', 'gaitnet/robot_state'))


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__('planner')
        self.cfg = declare_config(self, PlannerNodeConfig())
        if self.cfg.mode not in ('realtime', 'lockstep'):
            raise ValueError(f"mode must be 'realtime' or 'lockstep', got {self.cfg.mode!r}")
        check_positive(self.cfg, ('period_ticks', 'heightmap_rows', 'heightmap_cols'))
        check_limits(self.cfg.cmd_vel_limits, 'cmd_vel_limits')
        # The policy's PlannerConfig fields are parameters too (policy, sample, top_k, ...).
        # Default policy: PlannerConfig's (gaitnet_planner.registry.DEFAULT_POLICY).
        self.planner_cfg = declare_config(self, PlannerConfig())
        self.policy = make_policy(self.planner_cfg)  # loads the checkpoints once
        refuse_parameter_changes(self)
        self.guard = InputGuard(self.get_logger().warn)
        self.clamp_log = InputGuard(self.get_logger().warn, verb='clamped')
        self.clamped_cmd_vel = 0
        self.episode: int | None = None  # the sim's episode number last seen
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        # accepted robot_states, decoded, with their arrival (steady clock, s)
        self.states: dict[int, tuple[RobotState, float]] = {}
        self.latest_state: tuple[RobotState, float] | None = None
        self.statuses: dict[int, ControllerStatusMsg] = {}
        self.latest_status: ControllerStatusMsg | None = None
        self.pending_hm: deque[HeightMapMsg] = deque()
        # realtime tick sanity per input (lockstep re-sends repeat ticks by design)
        self.state_order = TickOrder(MAX_TICK_JUMP)
        self.status_order = TickOrder(MAX_TICK_JUMP, allow_equal=True)
        self.last_decided = -1
        # the tick the inputs start from: unknown (-1) at start (this node may join a running
        # graph), 0 after an episode change (the sim starts each episode at tick 0)
        self.start_tick = -1
        self.swing_until = np.zeros(NUM_LEGS)  # realtime: sim time each sent swing ends
        self.last_action: FootstepActionMsg | None = None
        self.u = np.zeros(3)
        self.latency_ms: deque[float] = deque(maxlen=2000)
        self.decisions = 0
        self.steps = 0
        self.skipped = 0
        self.last_skip = ''
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_action = self.create_publisher(FootstepActionMsg, 'gaitnet/footstep_action',
                                                reliable)
        self.pub_cand = self.create_publisher(FootstepCandidatesMsg,
                                              'gaitnet/footstep_candidates', 10)
        self.pub_markers = self.create_publisher(
            MarkerArray, 'gaitnet/planner_markers',
            QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE))
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The state comes on the fast lane (gaitnet_common.rosutil.FastLane: a thread of its
        # own taking the raw bytes, without the executor's ~1 ms per message); every
        # callback, on either thread, runs under self.lock.
        self.lock = threading.RLock()
        self.fast = FastLane(self)

        def g(cause, fn):
            return under(self.lock, self.guard.wrap(cause, fn))

        # The state (planner rate, or 1 kHz on robot_state): a deep queue, so that a stall of
        # the planner's executor (a busy machine) loses no state uncounted. Taken as raw CDR
        # and decoded by gaitnet_common.cdr: no message objects per state. Its rejections are
        # counted under the topic's name (planner_state or robot_state).
        self.state_cause = self.cfg.state_topic.rsplit('/', 1)[-1]
        self.fast.subscribe(RobotStateMsg, self.cfg.state_topic,
                            g(self.state_cause, self.on_state),
                            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(HeightMapMsg, 'gaitnet/heightmap',
                                 g('heightmap', self.on_heightmap), reliable)
        self.create_subscription(ControllerStatusMsg, 'gaitnet/controller_status',
                                 g('controller_status', self.on_status), reliable)
        self.create_subscription(Twist, 'cmd_vel', g('cmd_vel', self.on_cmd_vel), 100)
        self.create_subscription(
            UInt64, 'gaitnet/episode', g('episode', self.on_episode),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        self.create_timer(1.0, under(self.lock, self.publish_diagnostics), clock=self.steady)
        self.fast.start()
        self.get_logger().info(f'planner ready: policy {self.policy.name}, mode {self.cfg.mode}')

    def destroy_node(self) -> None:
        self.fast.close()
        super().destroy_node()

    def now(self) -> float:
        return self.steady.now().nanoseconds * 1e-9

    # ---------------------------------------------------------------- inputs
    def on_cmd_vel(self, msg: Twist) -> None:
        u = np.array([msg.linear.x, msg.linear.y, msg.angular.z])
        why = cmd_vel_problem(u)
        if why:
            self.guard.reject('cmd_vel', f'{why}: ignored')
            return
        self.u, changed = clamp_command(u, self.cfg.cmd_vel_limits)
        if changed:
            self.clamped_cmd_vel += 1
            self.clamp_log.reject('cmd_vel', f'{u.tolist()} to {self.u.tolist()} '
                                  f'(cmd_vel_limits {list(self.cfg.cmd_vel_limits)})')

    def on_episode(self, msg: UInt64) -> None:
        """The sim's episode number: a new one (after /gaitnet/reset) starts an episode."""
        episode = int(msg.data)
        if self.episode is not None and episode != self.episode:
            self.get_logger().info(f'sim episode {episode}: planner reset')
            self.last_decided = -1
            self.swing_until[:] = 0.0
            self.pending_hm.clear()
            self.states.clear()
            self.statuses.clear()
            self.latest_state = self.latest_status = None
            self.state_order.reset(start=0)
            self.status_order.reset(start=0)
            self.start_tick = 0
            self.policy.reset()
        self.episode = episode

    def newest_tick(self) -> int:
        return self.latest_state[0].tick if self.latest_state is not None else -1

    def tick_rejected(self, cause: str, order: TickOrder, tick: int) -> bool:
        """Realtime: True (rejected, counted) unless `tick` passes `order`."""
        if self.cfg.mode != 'realtime':
            return False
        kind = order.check(tick, self.newest_tick())
        if kind:
            self.guard.reject(f'{cause}_{kind}', f'tick {tick} after tick {order.last} (state '
                              f'tick {self.newest_tick()})')
        return bool(kind)

    def on_state(self, data: bytes) -> None:
        try:
            state = ros_io.decode_state_checked(data)
        except ros_io.MessageError as exc:
            self.guard.reject(self.state_cause, str(exc))
            return
        if self.tick_rejected(self.state_cause, self.state_order, state.tick):
            return
        entry = (state, self.now())
        self.latest_state = entry
        if self.cfg.mode == 'lockstep':
            if state.tick % self.cfg.period_ticks == 0:
                self.states[state.tick] = entry
                drop_oldest(self.states)  # no height map came for the oldest
                self.try_decide()
        elif self.pending_hm:  # a height map waits for the state of its tick
            self.try_decide()

    def on_status(self, msg: ControllerStatusMsg) -> None:
        remaining = np.asarray(msg.swing_remaining, dtype=np.float64)
        why = check_header(msg.header, ('',))
        if why:
            self.guard.reject('controller_status', f'tick {msg.tick}: {why}')
            return
        if msg.mode > ControllerStatusMsg.MODE_DAMPING or not np.all(
                np.isfinite(remaining) & (remaining >= 0.0) & (remaining <= 10.0)):
            self.guard.reject('controller_status', f'tick {msg.tick}: mode {msg.mode}, '
                              f'swing_remaining {remaining.tolist()}')
            return
        if self.tick_rejected('controller_status', self.status_order, int(msg.tick)):
            return
        self.latest_status = msg
        self.statuses[int(msg.tick)] = msg
        drop_oldest(self.statuses)
        self.try_decide()

    def on_heightmap(self, msg: HeightMapMsg) -> None:
        tick = int(msg.tick)
        try:
            why = (check_header(msg.header, (ros_io.WORLD_FRAME,))
                   or check_heightmap(ros_io.msg_to_heightmap(msg), self.cfg.heightmap_rows,
                                      self.cfg.heightmap_cols))
        except ros_io.MessageError as exc:
            why = str(exc)
        if why:
            self.guard.reject('heightmap', why)
            return
        if self.cfg.mode == 'realtime':
            # -1 before any state at node start: no bound ahead yet
            newest = max(self.newest_tick(), self.start_tick)
            kind = ('duplicate' if tick == self.last_decided else 'out_of_order'
                    if tick < self.last_decided else 'far_future'
                    if 0 <= newest and newest + MAX_TICK_JUMP < tick else '')
            if kind:
                self.guard.reject(f'heightmap_{kind}', f'tick {tick} after the decision on '
                                  f'tick {self.last_decided} (state tick {self.newest_tick()})')
                return
        if tick <= self.last_decided or any(int(h.tick) == tick for h in self.pending_hm):
            # A lockstep re-send: decide nothing twice, repeat the decision in case the
            # controller missed it.
            if tick == self.last_decided and self.last_action is not None:
                self.pub_action.publish(self.last_action)
            return
        self.pending_hm.append(msg)
        if len(self.pending_hm) > MAX_WAITING_TICKS:  # lockstep: their inputs never came
            dropped = self.pending_hm.popleft()
            self.skip(f'tick {int(dropped.tick)}: {MAX_WAITING_TICKS} newer height maps wait, '
                      f'its {self.state_cause} or status never came: no decision'
                      + self.no_state_hint())
        self.try_decide()

    # ---------------------------------------------------------------- deciding
    def try_decide(self) -> None:
        while self.pending_hm:
            hm_msg = self.pending_hm[0]
            tick = int(hm_msg.tick)
            if self.cfg.mode == 'lockstep':
                state = self.states.get(tick)
                status = self.statuses.get(tick)
                if state is None or status is None:
                    complete = next((int(h.tick) for h in self.pending_hm
                                     if self.inputs_in(int(h.tick))), None)
                    if complete is None:
                        return
                    self.pending_hm.popleft()
                    missing = self.state_cause if state is None else 'status'
                    self.skip(f'tick {tick}: its {missing} never came before tick {complete} '
                              'was complete: no decision')
                    continue
            else:
                state, status = self.latest_state, self.latest_status
                behind = (state[0].tick < tick if state is not None
                          else self.start_tick == 0)  # a new episode: its states will come
                if behind and len(self.pending_hm) == 1:
                    return  # its state, sent just before it, is on its way (on_state decides)
            self.pending_hm.popleft()
            self.states = {t: s for t, s in self.states.items() if t > tick}
            self.last_decided = tick
            self.decide(hm_msg, state, status)

    def inputs_in(self, tick: int) -> bool:
        return tick in self.states and tick in self.statuses

    def decide(self, hm_msg: HeightMapMsg, state_entry: tuple[RobotState, float] | None,
               status: ControllerStatusMsg | None) -> None:
        tick = int(hm_msg.tick)
        stamp = ros_io.stamp_to_sec(hm_msg.header.stamp)
        why = self.input_problem(state_entry)
        if why is not None:
            self.skip(why)
            self.publish_action(ros_io.action_to_msg(FootstepAction(), tick, stamp))
            return
        state = state_entry[0]
        try:
            hm = ros_io.msg_to_heightmap(hm_msg)
        except ros_io.MessageError as exc:
            self.skip(f'rejected input: {exc}')
            self.publish_action(ros_io.action_to_msg(FootstepAction(), tick, stamp))
            return
        in_swing = np.array(status.in_swing, dtype=bool) if status is not None \
            else np.zeros(NUM_LEGS, dtype=bool)
        if self.cfg.mode == 'realtime':
            # The status may be up to a planner period old: a leg this node sent into swing
            # counts as swinging until its swing can have ended (lockstep needs no guess).
            in_swing |= self.swing_until > state.time
        t0 = time.perf_counter()
        decision = self.policy.decide(state, hm, self.u, in_swing)
        self.latency_ms.append((time.perf_counter() - t0) * 1e3)
        self.decisions += 1
        action = decision.action
        target = self.world_target(state, action)
        self.publish_action(ros_io.action_to_msg(action, tick, stamp, target))
        if action.leg != NO_ACTION:
            self.steps += 1
            self.swing_until[action.leg] = state.time + action.duration
        self.pub_cand.publish(self.candidates_msg(decision, tick, stamp))
        if self.cfg.publish_markers:
            self.pub_markers.publish(self.markers(decision, state, stamp, target))

    def publish_action(self, msg: FootstepActionMsg) -> None:
        self.pub_action.publish(msg)
        self.last_action = msg

    def input_problem(self, state_entry: tuple[RobotState, float] | None) -> str | None:
        if state_entry is None:
            return f'no {self.state_cause} received yet: no action' + self.no_state_hint()
        if self.cfg.mode == 'realtime':
            age = self.now() - state_entry[1]
            if age > self.planner_cfg.stale_timeout_s:
                return f'{self.state_cause} is {age:.2f} s old: no action'
        return None

    def no_state_hint(self) -> str:
        """Why no state may come: a sim (or bag) without the planner-rate topic."""
        if self.latest_state is None and self.cfg.state_topic == 'gaitnet/planner_state':
            return (' (no state on gaitnet/planner_state at all: for a sim or bag without it, '
                    'set state_topic:=gaitnet/robot_state)')
        return ''

    def skip(self, why: str) -> None:
        self.skipped += 1
        self.last_skip = why
        self.get_logger().warn(why, throttle_duration_sec=2.0)

    @staticmethod
    def world_target(state, action: FootstepAction) -> tuple[float, float, float]:
        if action.leg == NO_ACTION:
            return (0.0, 0.0, 0.0)
        x, y = nominal_foot_world(action.leg, state.base_pos, yaw_of(state.base_quat),
                                  (action.dx, action.dy))
        return (float(x), float(y), 0.0)

    # ---------------------------------------------------------------- outputs
    @staticmethod
    def candidates_msg(d: Decision, tick: int, t: float) -> FootstepCandidatesMsg:
        m = FootstepCandidatesMsg()
        m.header.stamp = ros_io.stamp(t)
        m.header.frame_id = ros_io.WORLD_FRAME
        m.tick = tick
        m.grid_size = int(d.cost_maps.shape[-1])
        m.grid_pitch = COSTMAP_PITCH
        m.cost_maps = np.asarray(d.cost_maps, dtype=np.float32).reshape(-1)
        c = d.candidates
        m.leg = np.asarray(c.legs, dtype=np.int8).tolist()
        m.dx = np.asarray(c.dx, dtype=np.float32)
        m.dy = np.asarray(c.dy, dtype=np.float32)
        m.cost = np.asarray(c.cost, dtype=np.float32)
        m.logit = np.nan_to_num(np.asarray(d.logits, dtype=np.float32), neginf=-1e9)
        m.duration = np.asarray(d.durations, dtype=np.float32)
        m.chosen = int(d.chosen)
        return m

    def markers(self, d: Decision, state, t: float, target) -> MarkerArray:
        """Candidates as spheres coloured by leg (alpha by cost), the chosen step as a cube."""
        out = MarkerArray()
        pts = Marker(ns='candidates', id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        pts.header.frame_id = ros_io.WORLD_FRAME
        pts.header.stamp = ros_io.stamp(t)
        pts.scale.x = pts.scale.y = pts.scale.z = 0.02
        pts.pose.orientation.w = 1.0
        c = d.candidates
        for i in np.flatnonzero(~c.noaction):
            leg = int(c.legs[i])
            x, y, _ = self.world_target(
                state, FootstepAction(leg=leg, dx=float(c.dx[i]), dy=float(c.dy[i])))
            pts.points.append(Point(x=x, y=y, z=0.01))
            r, g, b = LEG_COLOURS[leg]
            pts.colors.append(ColorRGBA(r=r, g=g, b=b, a=float(1.0 - 0.7 * min(c.cost[i], 1))))
        out.markers.append(pts)
        chosen = Marker(ns='chosen_step', id=0, type=Marker.CUBE)
        chosen.header = pts.header
        chosen.pose.orientation.w = 1.0
        chosen.scale.x = chosen.scale.y = 0.04
        chosen.scale.z = 0.01
        if d.action.leg == NO_ACTION:
            chosen.action = Marker.DELETE
        else:
            chosen.action = Marker.ADD
            chosen.pose.position.x, chosen.pose.position.y = target[0], target[1]
            chosen.pose.position.z = 0.01
            chosen.color.r, chosen.color.g, chosen.color.b = LEG_COLOURS[d.action.leg]
            chosen.color.a = 1.0
        out.markers.append(chosen)
        return out

    def publish_diagnostics(self) -> None:
        lat = np.array(self.latency_ms) if self.latency_ms else np.full(1, np.nan)
        status = DiagnosticStatus(name='gaitnet_planner', hardware_id='cpu')
        status.level = DiagnosticStatus.WARN if self.last_skip else DiagnosticStatus.OK
        status.message = self.last_skip or 'planning'
        values = {'policy': self.policy.name, 'decisions': str(self.decisions),
                  'steps': str(self.steps), 'skipped': str(self.skipped),
                  'rejected_inputs': str(self.guard.total),
                  'last_rejected_input': self.guard.last_reason,
                  **{f'rejected_{c}': str(n) for c, n in sorted(self.guard.counts.items())},
                  'cmd_vel_clamped': str(self.clamped_cmd_vel),
                  'episode': str(self.episode),
                  'latency_ms_p50': f'{np.percentile(lat, 50):.3f}',
                  'latency_ms_p99': f'{np.percentile(lat, 99):.3f}'}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.pub_diag.publish(DiagnosticArray(status=[status]))
        self.last_skip = ''


def main(args: list[str] | None = None) -> None:
    raise SystemExit(run_node(PlannerNode, args))


if __name__ == '__main__':
    main()
