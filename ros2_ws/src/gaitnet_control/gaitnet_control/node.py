"""`ros2 run gaitnet_control controller`: convex MPC + PD as a ROS 2 node.

A thin shell over gaitnet_control.controller.Controller. Every /gaitnet/robot_state
message is one control tick: the core computes the JointCommand for that state, which is
published with the state's `tick` (the sim's lockstep waits on it). Footstep actions and
/cmd_vel take effect at the next tick. Every `status_period_ticks` ticks (default: every
planner tick) a ControllerStatus for exactly that tick is published.

Lockstep: the state that follows a planner tick p is held until the HeightMap of tick p
(and, with `wait_for_planner: true`, the planner's FootstepAction for tick p) has arrived,
so both take effect at tick p + 1 exactly as in the in-process loop. The sim must publish
its height map every `planner_period_ticks` ticks (its default heightmap_rate). The MPC is
solved inline in the tick (deterministic).

Realtime: with `mpc_worker` (default) the MPC runs in a worker thread: a tick hands the
core's due problem to the worker and applies the newest finished solution at the start of a
later tick; no tick waits for a solve. A steady-clock watchdog (realtime only) tells the
core when states stop: it holds the last command first and damps after the stale timeout
(ControllerConfig.hold_timeout / stale_timeout). Where the stream comes from a sim
(`sim_clock_topic`, default /clock), the age in sim time decides: a frozen sim is a frozen
world, so a descheduled sim holds rather than damps (up to `stale_wall_timeout`). The
newest /clock is taken by the watchdog itself (a subscription on a second node that no
executor spins: no 1 kHz callback).

Input sanity: a robot_state must have frame `odom`, a valid stamp and finite, bounded
values (checked first, so a malformed one takes no tick from the real stream), and is
accepted only with a tick after the last accepted one and at most `max_tick_jump` ahead of
it (after an episode change: of tick 0, where the sim starts it; only at node start is the
first tick taken as it comes); out-of-order, duplicate and far-future states are rejected
and counted, and do not refresh the watchdog (in lockstep the sim's re-sends of answered
ticks are answered again instead). After `resync_after` far-future states in a row, each
following the one before, with none accepted, realtime re-synchronises to the stream
(logged); a stream that went back is never followed. A new episode starts only when
the sim's /gaitnet/episode id changes (each /gaitnet/reset), never on a tick 0 alone.
Every callback rejects what it cannot use (counted per cause in /diagnostics, one log line
per cause per second): height maps must have the declared grid and bounds, /cmd_vel is
clamped to `cmd_vel_limits` (the thesis' A.3 ranges by default; beyond 10 m/s or rad/s it is
rejected); realtime height maps must
come in tick order. A second publisher on robot_state is warned about and counted (the
publisher count is taken at most every 0.1 s as states come, and with each diagnostics).
Parameters are checked at start and read-only afterwards.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaitnet_common import cdr, ros_io
from gaitnet_common.constants import PLANNER_PERIOD_TICKS
from gaitnet_common.guard import (
    CMD_VEL_IMPLAUSIBLE,
    MAX_TICK_JUMP,
    RESYNC_AFTER,
    THESIS_COMMAND_LIMITS,
    InputGuard,
    PublisherWatch,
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
from gaitnet_common.types import HeightMap, RobotState
from gaitnet_msgs.msg import ControllerStatus as ControllerStatusMsg
from gaitnet_msgs.msg import FootstepAction as FootstepActionMsg
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
from geometry_msgs.msg import Twist
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import UInt64

from gaitnet_control.controller import Controller, ControllerConfig, MpcRequest
from gaitnet_control.mpc import MpcResult

MODE_IDS = {'STANDUP': ControllerStatusMsg.MODE_STANDUP, 'STAND': ControllerStatusMsg.MODE_STAND,
            'WALK': ControllerStatusMsg.MODE_WALK, 'DAMPING': ControllerStatusMsg.MODE_DAMPING}


@dataclass
class ControllerNodeConfig:
    """Parameters of the controller node (ROS parameters of the same names)."""

    mode: str = param(
        'realtime',
        "'realtime' | 'lockstep' (must match the sim)", choices=('realtime', 'lockstep'))
    wait_for_planner: bool = param(False, "lockstep only: hold ticks until the planner's action")
    planner_period_ticks: int = param(
        PLANNER_PERIOD_TICKS,
        'control ticks per planner decision', lo=1)
    status_period_ticks: int = param(40, 'control ticks per ControllerStatus', lo=1)
    watchdog_rate: float = param(
        200.0,
        'Hz (steady clock) of the stale-state watchdog', lo=0.0, lo_open=True)
    watchdog_in_lockstep: bool = param(
        False,
        'run the stale-state watchdog in lockstep too (it always runs in realtime; in lockstep a '
        'slow peer is not a fault: for tests of the damping path)')
    cmd_vel_limits: tuple[float, ...] = param(
        THESIS_COMMAND_LIMITS,
        '/cmd_vel clamp: |v_x|, |v_y| m/s, |w_z| rad/s (a component beyond '
        'guard.CMD_VEL_IMPLAUSIBLE, 10, is rejected)', lo=0.0, hi=CMD_VEL_IMPLAUSIBLE,
        constraint='3 entries')
    heightmap_rows: int = param(25, "cells per leg patch along x (the sim's heightmap.rows)", lo=1)
    heightmap_cols: int = param(25, "cells per leg patch along y (the sim's heightmap.cols)", lo=1)
    max_tick_jump: int = param(
        MAX_TICK_JUMP,
        'ticks a robot_state (realtime: a height map) may be ahead of the last accepted state',
        lo=1)
    resync_after: int = param(
        RESYNC_AFTER,
        'realtime: far-future robot_states (height maps) in a row, each at most max_tick_jump '
        'after the one before, none accepted, then follow the stream again', lo=1)
    mpc_worker: bool = param(True, 'realtime: solve the MPC in a worker thread (lockstep: inline)')
    switch_interval: float = param(
        0.0002,
        "s, the interpreter's thread switch interval with the worker on (Python's 5 ms default "
        'would let a solve hold the tick thread off for up to that long); the fast lane caps '
        'it at FastLane.SWITCH_INTERVAL_S (0.5 ms) in every mode',
        lo=0.0, hi=0.005, lo_open=True)
    sim_clock_topic: str = param(
        '/clock',
        "the sim's clock topic, for the watchdog's state ages in sim time ('' = wall time "
        'only, e.g. on hardware; subscribed only where the watchdog runs)')


class MpcWorker:
    """One thread solving the controller's deferred MPC problems, newest first: a request
    replaces one not yet started; the finished result waits in one slot for the tick."""

    def __init__(self, solve) -> None:
        self._solve = solve
        self._cv = threading.Condition()
        self._request: MpcRequest | None = None
        self._result: tuple[MpcRequest, MpcResult] | None = None
        self._stop = False
        self.replaced = 0  # requests replaced before they started (the worker was busy)
        self.thread = threading.Thread(target=self._run, name='mpc_worker', daemon=True)
        self.thread.start()

    def submit(self, req: MpcRequest) -> None:
        with self._cv:
            if self._request is not None:
                self.replaced += 1
            self._request = req
            self._cv.notify()

    def take(self) -> tuple[MpcRequest, MpcResult] | None:
        """The newest finished (request, result), once; never waits for a solve."""
        with self._cv:
            out, self._result = self._result, None
        return out

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self.thread.join(timeout=2.0)

    def _run(self) -> None:
        while True:
            with self._cv:
                while self._request is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                req, self._request = self._request, None
            result = self._solve(req)
            with self._cv:
                self._result = (req, result)


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__('controller')
        self.cfg = declare_config(self, ControllerNodeConfig())
        if self.cfg.mode not in ('realtime', 'lockstep'):
            raise ValueError(f"mode must be 'realtime' or 'lockstep', got {self.cfg.mode!r}")
        check_positive(self.cfg, ('planner_period_ticks', 'status_period_ticks',
                                  'watchdog_rate', 'heightmap_rows', 'heightmap_cols',
                                  'max_tick_jump', 'resync_after', 'switch_interval'))
        if self.cfg.switch_interval > 0.005:
            raise ValueError(f'switch_interval must be in (0, 0.005] s, got '
                             f'{self.cfg.switch_interval}')
        check_limits(self.cfg.cmd_vel_limits, 'cmd_vel_limits')
        # The core's ControllerConfig fields are parameters too (mpc_horizon, mu, ...);
        # the core checks their ranges.
        self.core_cfg = declare_config(self, ControllerConfig())
        self.core = Controller(self.core_cfg)
        refuse_parameter_changes(self)
        self.guard = InputGuard(self.get_logger().warn)
        self.episode: int | None = None  # the sim's episode number last seen
        # far-future robot_states rejected in a row, each following the one before, and the
        # last of them
        self.rejected_streak = 0
        self.rejected_far_tick = -1
        self.clamped_cmd_vel = 0
        self.resent_states = 0  # lockstep re-sends of states already answered
        self.clamp_log = InputGuard(self.get_logger().warn, verb='clamped')
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.last_state_wall: float | None = None
        self.stale = False
        self.hold_logged_at = -math.inf  # time.monotonic() of the last "holding" line
        self.last_tick = -1
        # the tick the state stream starts from: unknown (-1) at start (this node may join a
        # running graph), 0 after an episode change (the sim starts each episode at tick 0)
        self.start_tick = -1
        self.last_reply: bytes | None = None  # the last JointCommand, raw
        self.last_status: ControllerStatusMsg | None = None
        self.held: deque[RobotState] = deque()  # accepted states, decoded
        self.actions: dict[int, FootstepActionMsg] = {}
        self.heightmaps: dict[int, HeightMap] = {}
        self.overruns = 0
        self.solve_ms: deque[float] = deque(maxlen=200)
        self.tick_ms: deque[float] = deque(maxlen=5000)
        # sim ticks from the state an MPC problem was built on to the first state its
        # solution acts on (worker only)
        self.mpc_latency: deque[int] = deque(maxlen=200)
        self.state_gap: deque[int] = deque(maxlen=5000)  # ticks between accepted states
        self.last_state_time = math.nan  # sim time of the last accepted state
        self.rtf_window: deque[tuple[float, float]] = deque(maxlen=11)  # (wall, sim time)
        self.worker: MpcWorker | None = None
        if self.cfg.mode == 'realtime' and self.cfg.mpc_worker:
            sys.setswitchinterval(self.cfg.switch_interval)
            self.core.set_mpc_deferred(True)
            self.worker = MpcWorker(self.core.solve_request)
        self.clock_node: Node | None = None
        self.clock_sub = None
        if self.cfg.sim_clock_topic and (self.cfg.mode == 'realtime'
                                         or self.cfg.watchdog_in_lockstep):
            # Not spun by any executor: the watchdog takes the newest /clock when it needs it.
            # Only where the watchdog runs: a reader less on the sim's 1 kHz /clock in
            # lockstep (each reader costs the sim's physics thread at every publish).
            self.clock_node = rclpy.create_node('_controller_sim_clock', context=self.context)
            self.clock_sub = self.clock_node.create_subscription(
                ClockMsg, self.cfg.sim_clock_topic, lambda _m: None,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.sim_now = math.nan  # newest sim time seen on the clock topic

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # The 1 kHz path in raw CDR (gaitnet_common.cdr): robot_state is taken as bytes and
        # decoded once, joint_command published as bytes; no message objects per tick.
        self.pub_cmd = self.create_publisher(JointCommandMsg, 'gaitnet/joint_command', reliable)
        self.pub_status = self.create_publisher(ControllerStatusMsg,
                                                'gaitnet/controller_status', reliable)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Realtime answers the newest state only (a queue of old states would put every
        # command behind by the queue's length when the node falls behind): on_state takes
        # what is queued behind a state and checks (and counts) each, but controls only the
        # newest accepted one. Lockstep needs every state.
        # robot_state comes on the fast lane (gaitnet_common.rosutil.FastLane: a thread of
        # its own that waits on this one subscription and takes the raw bytes, without the
        # executor's ~1 ms per message); every callback, on either thread, runs under
        # self.lock. The queue holds ~1 s at 1 kHz, so that a stalled lane loses no state
        # uncounted.
        self.lock = threading.RLock()
        self.fast = FastLane(self)

        def g(cause, fn):
            return under(self.lock, self.guard.wrap(cause, fn))

        self.state_sub = self.fast.subscribe(
            RobotStateMsg, 'gaitnet/robot_state', g('robot_state', self.on_state),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.skipped_states = 0  # realtime: accepted states behind a newer one, not controlled
        self.state_publishers = PublisherWatch(self.state_sub, 'robot_state',
                                               self.get_logger().warn)
        # realtime: height-map ticks in order, at most max_tick_jump ahead of the state
        self.hm_order = TickOrder(self.cfg.max_tick_jump, resync_after=self.cfg.resync_after)
        self.create_subscription(FootstepActionMsg, 'gaitnet/footstep_action',
                                 g('footstep_action', self.on_action),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(Twist, 'cmd_vel', g('cmd_vel', self.on_cmd_vel), 100)
        self.create_subscription(HeightMapMsg, 'gaitnet/heightmap',
                                 g('heightmap', self.on_heightmap), 100)
        self.create_subscription(
            UInt64, 'gaitnet/episode', g('episode', self.on_episode),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        if self.cfg.mode == 'realtime' or self.cfg.watchdog_in_lockstep:
            self.create_timer(1.0 / self.cfg.watchdog_rate, under(self.lock, self.watchdog),
                              clock=self.steady)
        self.create_timer(1.0, under(self.lock, self.publish_diagnostics), clock=self.steady)
        self.fast.start()
        self.get_logger().info(f'controller ready: mode {self.cfg.mode}, '
                               f'wait_for_planner {self.cfg.wait_for_planner}')

    # ---------------------------------------------------------------- inputs
    def on_episode(self, msg: UInt64) -> None:
        """The sim's episode number: a new one (after /gaitnet/reset) resets the core."""
        episode = int(msg.data)
        if self.episode is not None and episode != self.episode:
            self.get_logger().info(f'sim episode {episode}: controller reset')
            self.reset()
        self.episode = episode

    def destroy_node(self) -> None:
        self.fast.close()
        if self.worker is not None:
            self.worker.close()
        if self.clock_node is not None:
            self.clock_node.destroy_node()
        super().destroy_node()

    def reset(self) -> None:
        self.core.reset()  # a solve in flight belongs to the old episode: dropped
        self.last_tick = -1
        # The watchdog waits for the new episode's first state, as at start-up: the sim's
        # reset (a terrain rebuild) is not a stale stream.
        self.last_state_wall = None
        self.start_tick = 0
        self.last_reply = None
        self.actions.clear()
        self.heightmaps.clear()
        self.held.clear()
        self.rejected_streak = 0
        self.rejected_far_tick = -1
        self.hm_order.reset(start=0)

    def on_cmd_vel(self, msg: Twist) -> None:
        u = np.array([msg.linear.x, msg.linear.y, msg.angular.z])
        why = cmd_vel_problem(u)
        if why:
            self.reject_input('cmd_vel', why)
            return
        clamped, changed = clamp_command(u, self.cfg.cmd_vel_limits)
        if changed:
            self.clamped_cmd_vel += 1
            self.clamp_log.reject('cmd_vel', f'{u.tolist()} to {clamped.tolist()} '
                                  f'(cmd_vel_limits {list(self.cfg.cmd_vel_limits)})')
        if not self.core.set_command(clamped):
            self.reject_input('cmd_vel', f'{u.tolist()} refused by the controller')

    def on_heightmap(self, msg: HeightMapMsg) -> None:
        try:
            hm = ros_io.msg_to_heightmap(msg)
        except ros_io.MessageError as exc:
            self.reject_input('heightmap', str(exc))
            return
        why = (check_header(msg.header, (ros_io.WORLD_FRAME,))
               or check_heightmap(hm, self.cfg.heightmap_rows, self.cfg.heightmap_cols))
        if why:
            self.reject_input('heightmap', why)
            return
        if self.cfg.mode == 'lockstep':
            self.heightmaps[hm.tick] = hm  # applied in tick order by drain()
            self.drain()
            return
        kind = self.hm_order.check(hm.tick, self.last_tick)
        if kind:
            self.reject_input(f'heightmap_{kind}', f'tick {hm.tick} after tick '
                              f'{self.hm_order.last} (state tick {self.last_tick})')
            return
        self.core.update_heightmap(hm)

    def on_action(self, msg: FootstepActionMsg) -> None:
        if self.cfg.mode == 'lockstep' and self.cfg.wait_for_planner:
            self.actions[int(msg.tick)] = msg
            self.drain()
            return
        self.submit(msg)

    def submit(self, msg: FootstepActionMsg) -> None:
        ok, why = self.core.submit_action(ros_io.msg_to_action(msg))
        if not ok:  # counted by the core (ControllerStatus.rejected_actions)
            self.guard.reject('footstep_action', f'leg {msg.leg}: {why}')

    def reject_input(self, cause: str, why: str) -> None:
        self.guard.reject(cause, why)

    def on_state(self, data: bytes) -> None:
        self.state_publishers.poll()  # a graph query at most every 0.1 s
        msgs = [data]
        if self.cfg.mode == 'realtime':
            with self.state_sub.handle:
                while len(msgs) < 100:
                    taken = self.state_sub.handle.take_message(RobotStateMsg, True)
                    if taken is None:
                        break
                    msgs.append(taken[0])
        for m in msgs:
            self.guard.call('robot_state', self.accept_state, m)
        if len(self.held) > 1 and self.cfg.mode == 'realtime':
            self.skipped_states += len(self.held) - 1
            while len(self.held) > 1:
                self.held.popleft()
        self.drain()

    def accept_state(self, data: bytes) -> None:
        """Check one raw robot_state; an accepted one is held, decoded, for drain()."""
        # The content first: a malformed state takes no tick from the real stream.
        try:
            state = ros_io.decode_state_checked(data)
        except ros_io.MessageError as exc:
            self.reject_input('robot_state', str(exc))
            return
        tick = state.tick
        newest = max([self.last_tick, *(h.tick for h in self.held)])
        base = max(newest, self.start_tick)  # after an episode change: at least 0
        lockstep = self.cfg.mode == 'lockstep'
        far = base >= 0 and tick > base + self.cfg.max_tick_jump
        if lockstep and tick <= newest:
            # The sim's re-send while it waits (the waiting state, or the state of the last
            # planner tick): answer with the same command and status again; the core never
            # sees a tick twice. Not a fault, so not counted as a rejection.
            self.resent_states += 1
            if tick == self.last_tick and self.last_reply is not None:
                self.pub_cmd.publish(self.last_reply)
            if self.last_status is not None:
                self.pub_status.publish(self.last_status)
            return
        if tick <= newest or far:
            # Only a stream that moved on is followed again: far-future ticks that follow each
            # other (this node stalled). One that went back without a new episode is a replay
            # or a forgery, and a lone far tick among them resets the count.
            follows = far and 0 < tick - self.rejected_far_tick <= self.cfg.max_tick_jump
            self.rejected_streak = self.rejected_streak + 1 if follows else int(far)
            self.rejected_far_tick = tick if far else self.rejected_far_tick
            if lockstep or self.rejected_streak < self.cfg.resync_after:
                kind = ('duplicate' if tick == newest else 'far_future' if far
                        else 'out_of_order')
                self.reject_input(f'robot_state_{kind}',
                                  f'tick {tick} after tick {base} (another publisher or a '
                                  'replay; a new episode starts on /gaitnet/episode only)')
                return
            # Realtime, nothing accepted for a while: the stream itself moved (e.g. this
            # node stalled for longer than max_tick_jump ticks).
            self.get_logger().warn(f'{self.rejected_streak} robot_states rejected in a row: '
                                   f'following the stream again at tick {tick}')
            self.held.clear()
            self.last_tick = tick - 1
        self.rejected_streak = 0
        self.rejected_far_tick = -1
        self.last_state_wall = self.steady.now().nanoseconds * 1e-9
        self.last_state_time = state.time
        self.held.append(state)

    def drain(self) -> None:
        """Process held states in order, each once the inputs of the tick before are in.

        Lockstep keeps the in-process order exactly: after the command for a planner tick p,
        the height map of tick p is applied, then the planner's action for tick p is
        submitted (wait_for_planner), and only then is the state of tick p + 1 processed.
        """
        period = self.cfg.planner_period_ticks
        lockstep = self.cfg.mode == 'lockstep'
        while self.held:
            state = self.held[0]
            tick = state.tick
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
            self.control_tick(state)

    # ---------------------------------------------------------------- the tick
    def control_tick(self, state: RobotState) -> None:
        t0 = time.perf_counter()
        tick = state.tick
        self.stale = False
        if self.worker is not None:
            done = self.worker.take()
            if done is not None and self.core.apply_mpc_result(*done):
                self.solve_ms.append(self.core.mpc_solve_ms)
                self.mpc_latency.append(round((state.time - done[0].time)
                                              / self.core_cfg.control_dt))
            cmd = self.core.step(state)
            req = self.core.take_mpc_request()
            if req is not None:
                self.worker.submit(req)
        else:
            solves = self.core.mpc_solves
            cmd = self.core.step(state)
            if self.core.mpc_solves != solves:
                self.solve_ms.append(self.core.mpc_solve_ms)
        if self.last_tick >= 0:
            self.state_gap.append(tick - self.last_tick)
        t = state.time
        reply = cdr.encode_command(cmd, tick, t)
        self.pub_cmd.publish(reply)
        self.last_reply = reply
        self.last_tick = tick
        if tick % self.cfg.status_period_ticks == 0:
            self.publish_status(tick, t)
        elapsed = time.perf_counter() - t0
        self.tick_ms.append(elapsed * 1e3)
        if elapsed > self.core_cfg.control_dt:
            self.overruns += 1

    def sim_age(self) -> float:
        """Sim time since the last accepted state (nan: no sim clock seen)."""
        if self.clock_sub is not None:
            with self.clock_sub.handle:
                taken = self.clock_sub.handle.take_message(ClockMsg, False)
            if taken is not None:
                self.sim_now = ros_io.stamp_to_sec(taken[0].clock)
        age = self.sim_now - self.last_state_time
        # nan without a sim clock. The sim sends state k before /clock k, so the clock may
        # read one tick behind the newest state: that is age 0. Further below 0 the clock
        # went back (an episode reset): the sim age is unknown and the wall-time rules apply.
        if -1.5 * self.core_cfg.control_dt <= age < 0.0:
            return 0.0
        return age if age >= 0.0 else math.nan

    def watchdog(self) -> None:
        if self.last_state_wall is None or self.stale:
            return
        age = self.steady.now().nanoseconds * 1e-9 - self.last_state_wall
        if age <= self.core_cfg.hold_timeout:
            return
        sim_age = self.sim_age()
        holds, damps = int(self.core.batch.hold_events[0]), int(self.core.batch.damp_events[0])
        cmd = self.core.notify_stale(age, sim_age)
        sim_txt = 'unknown' if math.isnan(sim_age) else f'{sim_age * 1e3:.0f} ms'
        if self.core.batch.damp_events[0] != damps:
            self.stale = True
            tick = max(self.last_tick, 0)  # -1 before the episode's first command
            self.pub_cmd.publish(cdr.encode_command(cmd, tick, 0.0))
            self.get_logger().warn(f'robot_state stale for {age * 1e3:.0f} ms (sim time '
                                   f'{sim_txt}): damping mode ({self.core.mode_reason})')
            self.publish_status(tick, 0.0)
        elif self.core.batch.hold_events[0] != holds:
            # At most one line a second, checked here: rclpy's own throttle runs after its
            # caller lookup, which costs milliseconds per call.
            now = time.monotonic()
            if now - self.hold_logged_at >= 1.0:
                self.hold_logged_at = now
                self.get_logger().info(f'robot_state late by {age * 1e3:.0f} ms (sim time '
                                       f'{sim_txt}): holding the last command')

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
        self.state_publishers.check()
        s = self.core.status()
        ticks = np.array(self.tick_ms) if self.tick_ms else np.zeros(1)
        # Real-time factor of the state stream over the last ~10 s (sim time per wall time).
        self.rtf_window.append((self.steady.now().nanoseconds * 1e-9, self.last_state_time))
        (w0, t0), (w1, t1) = self.rtf_window[0], self.rtf_window[-1]
        rtf = (t1 - t0) / (w1 - w0) if w1 > w0 and math.isfinite(t1 - t0) else math.nan
        gaps = np.array(self.state_gap) if self.state_gap else np.ones(1)
        lat = np.array(self.mpc_latency) if self.mpc_latency else None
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
            'overruns': str(self.overruns),
            'mpc_solves': str(s.mpc_solves), 'mpc_failures': str(s.mpc_failures),
            'real_time_factor': f'{rtf:.3f}',
            # ticks between consecutive states (1 = none missed), the controller's side of
            # the command latency
            'state_gap_ticks_p50': f'{np.percentile(gaps, 50):.0f}',
            'state_gap_ticks_p99': f'{np.percentile(gaps, 99):.0f}',
            'mpc_in_worker': str(self.worker is not None).lower(),
            # sim ticks from an MPC problem's state to its solution in force (worker only)
            'mpc_latency_ticks_p50': f'{np.percentile(lat, 50):.0f}' if lat is not None
            else 'nan',
            'mpc_latency_ticks_p99': f'{np.percentile(lat, 99):.0f}' if lat is not None
            else 'nan',
            'mpc_requests_replaced': str(self.worker.replaced if self.worker else 0),
            'holding': str(s.holding).lower(),
            'hold_events': str(s.hold_events), 'damp_events': str(s.damp_events),
            **{f'events_{cause}': str(n) for cause, n in sorted(s.event_causes.items())},
            'accepted_actions': str(s.accepted),
            'rejected_actions': str(s.rejected), 'last_reject_reason': s.last_reject_reason,
            'rejected_inputs': str(self.guard.total),
            'last_rejected_input': self.guard.last_reason,
            **{f'rejected_{cause}': str(n) for cause, n in sorted(self.guard.counts.items())},
            'cmd_vel_clamped': str(self.clamped_cmd_vel),
            **self.state_publishers.values(),
            'resent_states': str(self.resent_states),
            'skipped_states': str(self.skipped_states),
            'episode': str(self.episode),
            'landing_error_median_m': f'{s.landing_error_median:.4f}'
            if not math.isnan(s.landing_error_median) else 'nan',
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.pub_diag.publish(DiagnosticArray(status=[status]))


def main(args: list[str] | None = None) -> None:
    raise SystemExit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
