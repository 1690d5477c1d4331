"""`ros2 run gaitnet_sim sim`: the MuJoCo Go1 as a deployment-style ROS 2 node.

A thin shell over gaitnet_sim.sim.Go1Sim. The physics loop runs in the main thread; the
rclpy executor (subscriptions, the reset service) spins in a second thread. Time modes:

- lockstep: tick k's state is published, then the loop waits for the JointCommand whose
  `tick` is k before stepping (re-publishing the state every `lockstep_republish` s of
  wall time in case a late subscriber missed it). A run is a pure function of the seed
  and the inputs, however loaded the machine is.
- realtime: physics paced to the wall clock; commands are applied when they arrive. The
  real-time factor achieved is published in /diagnostics. Lag bound (`max_command_lag`,
  default 5 ticks): the sim never steps tick k while the newest command it received answers
  a state older than k - max_command_lag; it waits for the controller instead (a hold:
  counted, RTF < 1), up to `command_lag_wait` s of wall time, after which it runs on paced
  to the wall clock until a command comes again (a dead controller then meets the command
  timeout below).

Command timeout (SimConfig.command_timeout, parameter `command_timeout`, default 0.05 s of
sim time): a held command with no new valid JointCommand for that long is replaced by
joint damping (no feed-forward) until the next valid command. Each event is logged once
and counted in /diagnostics (`command_timeouts`, `command_timed_out`). Lockstep never
steps without the command of the tick, so it times out only on invalid commands.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import secrets
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gaitnet_common import cdr, ros_io
from gaitnet_common.constants import JOINT_NAMES, PLANNER_RATE_HZ
from gaitnet_common.guard import (
    InputGuard,
    PublisherWatch,
    check_positive,
    refuse_parameter_changes,
)
from gaitnet_common.params import param
from gaitnet_common.rosutil import FastLane, declare_config
from gaitnet_common.types import JointCommand
from gaitnet_msgs.msg import HeightMap as HeightMapMsg
from gaitnet_msgs.msg import JointCommand as JointCommandMsg
from gaitnet_msgs.msg import RobotState as RobotStateMsg
from gaitnet_msgs.srv import ResetSim
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt64
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from gaitnet_sim.frames import FrameTree
from gaitnet_sim.markers import terrain_markers
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.tf_io import encode_tf, tf_message
from gaitnet_sim.urdf import robot_description

DIVIDES = 'must divide the physics rate'  # of the publishing rates


@dataclass
class SimNodeConfig:
    """Parameters of the sim node (ROS parameters of the same names, dotted for nesting)."""

    mode: str = param('realtime', "'realtime' | 'lockstep'", choices=('realtime', 'lockstep'))
    max_duration: float = param(
        0.0,
        's of sim time after which the node exits 0; 0 = forever', lo=0.0)
    state_rate: float = param(1000.0, 'Hz (sim time), publishing rate of /gaitnet/robot_state',
                              lo=0.0, lo_open=True, constraint=DIVIDES)
    heightmap_rate: float = param(PLANNER_RATE_HZ, 'Hz (sim time), publishing rate of '
                                  '/gaitnet/heightmap (the planner rate)', lo=0.0,
                                  lo_open=True, constraint=DIVIDES)
    clock_rate: float = param(1000.0, 'Hz (sim time), publishing rate of /clock', lo=0.0,
                              lo_open=True, constraint=DIVIDES)
    tools_rate: float = param(50.0, 'Hz (sim time), publishing rate of /joint_states and '
                              '/odom', lo=0.0, lo_open=True, constraint=DIVIDES)
    tf_rate: float = param(50.0, 'Hz (sim time), publishing rate of /tf (gaitnet_sim.frames; '
                           '/tf_static is latched)', lo=0.0, lo_open=True, constraint=DIVIDES)
    diagnostics_rate: float = param(1.0, 'Hz (sim time), publishing rate of /diagnostics',
                                    lo=0.0, lo_open=True, constraint=DIVIDES)
    lockstep_republish: float = param(
        0.5,
        's wall, re-send the waiting state in lockstep', lo=0.0, lo_open=True)
    exit_on_termination: bool = param(False, 'exit 0 when a termination term fires')
    realtime_wait_for_command: bool = param(True, 'realtime: start the clock at the first command')
    max_command_lag: int = param(
        5,
        "ticks, realtime: the newest command's lag bound; 0 = off", lo=0, hi=1000)
    command_lag_wait: float = param(
        0.5,
        's wall, realtime: longest wait at the lag bound', lo=0.0, lo_open=True)

    def decimation(self, rate: float, name: str, physics_dt: float) -> int:
        physics_rate = 1.0 / physics_dt
        n = physics_rate / rate
        if rate <= 0 or abs(n - round(n)) > 1e-6:
            raise ValueError(f'{name} {rate} Hz must divide the physics rate {physics_rate} Hz')
        return int(round(n))


class SimNode(Node):
    POLL_S = 0.05  # s, the longest wait on the commands before a lockstep wait looks again

    def __init__(self) -> None:
        super().__init__('sim')
        self.cfg = declare_config(self, SimNodeConfig())
        # The core's SimConfig fields are parameters too (terrain.kind, heightmap.rows, ...).
        self.sim_cfg = declare_config(self, SimConfig())
        if self.cfg.mode not in ('realtime', 'lockstep'):
            raise ValueError(f"mode must be 'realtime' or 'lockstep', got {self.cfg.mode!r}")
        check_positive(self.cfg, ('state_rate', 'heightmap_rate', 'clock_rate', 'tools_rate',
                                  'diagnostics_rate', 'lockstep_republish', 'command_lag_wait'))
        if not 0 <= self.cfg.max_command_lag <= 1000:
            raise ValueError(f'max_command_lag must be in 0..1000 ticks (0 = off), got '
                             f'{self.cfg.max_command_lag}')
        if not 0.0 <= self.cfg.max_duration < float('inf'):
            raise ValueError(f'max_duration must be finite and >= 0, got {self.cfg.max_duration}')
        refuse_parameter_changes(self)
        c, dt = self.cfg, self.sim_cfg.physics_dt
        self.every_state = c.decimation(c.state_rate, 'state_rate', dt)
        self.every_hm = c.decimation(c.heightmap_rate, 'heightmap_rate', dt)
        self.every_clock = c.decimation(c.clock_rate, 'clock_rate', dt)
        self.every_tools = c.decimation(c.tools_rate, 'tools_rate', dt)
        self.every_tf = c.decimation(c.tf_rate, 'tf_rate', dt)
        self.every_diag = c.decimation(c.diagnostics_rate, 'diagnostics_rate', dt)
        self.sim = Go1Sim(self.sim_cfg)
        self.lock = threading.Lock()
        self.command_arrived = threading.Condition(self.lock)
        self.pending: dict[int, JointCommand | None] = {}
        # realtime: the newest command not yet applied, and the tick of the state it answers
        self.last_command: tuple[JointCommand, int] | None = None
        self.timeouts_seen = 0  # command timeouts already logged
        self.command_age: deque[int] = deque(maxlen=1000)  # ticks: sim tick - command tick
        self.rejected = 0
        self.last_rejection = ''
        self.termination_reason = ''
        self.last_hm: HeightMapMsg | None = None
        self.last_hm_state: bytes | None = None  # the state of the last height-map tick
        # robot_state and /clock go out as raw CDR (gaitnet_common.cdr): no message objects
        # on the 1 kHz path
        self.state_encoder = cdr.StateEncoder(ros_io.WORLD_FRAME)
        self.wall_start = time.monotonic()
        self.rtf = 0.0
        # realtime lag bound: the state tick the newest valid command answers, the waits at
        # the bound (s wall) and whether a wait ran out (released until the next command)
        self.newest_command_tick = -1
        self.lag_waits = 0
        self.lag_wait_s = 0.0
        self.lag_releases = 0
        self.lag_released = False
        self.step_lag: deque[int] = deque(maxlen=5000)  # ticks: k - newest_command_tick
        self.tick_compute: deque[float] = deque(maxlen=5000)  # s per tick, without waits
        self.overruns = 0  # ticks whose compute exceeded physics_dt
        self.rtf_window: deque[tuple[float, float]] = deque(maxlen=11)  # (wall, sim time)

        state_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # latched (tf2's /tf_static, robot_state_publisher's robot_description): reliable,
        # transient local, depth 1
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.pub_state = self.create_publisher(RobotStateMsg, 'gaitnet/robot_state', state_qos)
        # The state of each height map's tick, sent just before the map: the planner's input
        # at the planner rate (one reader fewer on the 1 kHz robot_state, whose publish cost
        # grows with its readers on the physics thread).
        self.pub_planner_state = self.create_publisher(RobotStateMsg, 'gaitnet/planner_state',
                                                       state_qos)
        self.pub_hm = self.create_publisher(HeightMapMsg, 'gaitnet/heightmap', 10)
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', 10)
        self.pub_odom = self.create_publisher(Odometry, 'odom', 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # tf2's QoS: /tf reliable depth 100, /tf_static reliable and latched
        self.frames = FrameTree(self.sim)
        self.pub_tf = self.create_publisher(TFMessage, '/tf', 100)
        self.pub_tf_static = self.create_publisher(TFMessage, '/tf_static', latched)
        self.pub_tf_static.publish(tf_message(self.frames.static(), self.sim.time))
        # The robot as URDF, latched like robot_state_publisher's (RViz's RobotModel, Foxglove)
        self.pub_description = self.create_publisher(String, 'robot_description', latched)
        self.pub_description.publish(String(data=robot_description(self.sim)))
        self.pub_markers = self.create_publisher(MarkerArray, 'gaitnet/terrain_markers',
                                                latched)
        # The episode id (latched): random per sim process (a restarted sim is a new
        # episode too), + 1 after each /gaitnet/reset; the one signal on which the
        # controller and the planner start a new episode.
        self.episode = secrets.randbits(40) << 16
        self.pub_episode = self.create_publisher(UInt64, 'gaitnet/episode', latched)
        self.pub_episode.publish(UInt64(data=self.episode))
        self.guard = InputGuard(self.get_logger().warn)
        # joint_command (1 kHz) comes on the fast lane (gaitnet_common.rosutil.FastLane: the
        # raw bytes taken without the executor's ~1 ms per message; realtime on a thread of
        # its own, lockstep on the physics thread, see below); on_command takes self.lock, as
        # the physics loop does. A deep queue (~1 s at 1 kHz): a lane stalled for less than
        # that (a busy machine, an input flood) loses no command uncounted; what waits is
        # checked and counted, and the newest one applies.
        self.fast = FastLane(self)
        cmd_sub = self.fast.subscribe(
            JointCommandMsg, 'gaitnet/joint_command',
            self.guard.wrap('joint_command', self.on_command),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.command_publishers = PublisherWatch(cmd_sub, 'joint_command',
                                                 self.get_logger().warn)
        self.create_service(ResetSim, 'gaitnet/reset', self.on_reset)
        self.pub_markers.publish(terrain_markers(self.sim.terrain))
        # Lockstep: the physics loop has nothing to do while it waits for the command, so
        # it takes the commands itself (FastLane.poll), with no thread switch between the
        # command and the step. Realtime: the lane's own thread, while the loop paces.
        self.polled = c.mode == 'lockstep'
        if not self.polled:
            self.fast.start()
        self.get_logger().info(
            f'sim ready: mode {c.mode}, terrain {self.sim_cfg.terrain.kind} '
            f'({self.sim_cfg.terrain.void_density:.0%} voids, seed {self.sim_cfg.terrain.seed}), '
            f'physics {1.0 / self.sim_cfg.physics_dt:.0f} Hz')

    def destroy_node(self) -> None:
        self.fast.close()
        super().destroy_node()

    # ------------------------------------------------------------------ callbacks
    def on_command(self, data: bytes) -> None:
        """A raw (CDR) joint_command: decoded and checked without a message object."""
        self.command_publishers.poll()  # a graph query at most every 0.1 s
        try:
            tick, cmd = ros_io.decode_command_checked(data)
        except ros_io.MessageError as exc:
            cmd, tick = None, exc.tick
            with self.lock:
                self.rejected += 1
                self.last_rejection = str(exc)
            self.get_logger().warn(f'rejected JointCommand: {exc}; the previous command stays '
                                   'in force', throttle_duration_sec=1.0)
            if tick is None:
                return  # not even its tick could be read
        with self.command_arrived:
            if (cmd is not None and self.cfg.mode == 'realtime'
                    and tick < self.newest_command_tick):
                # Older than a command already in: a replay, a forged command or a late one;
                # the sim never steps back to it. (Lockstep keys commands by tick.)
                self.guard.reject('joint_command_out_of_order',
                                  f'tick {tick} after tick {self.newest_command_tick}')
                return
            if tick > self.sim.tick:
                # It answers a state this episode has not produced: one from before a
                # reset (or forged). Applying it would step the new episode on it.
                self.sim.stale_commands += 1
                self.get_logger().warn(f'ignored JointCommand for tick {tick}: the sim is '
                                       f'at tick {self.sim.tick} (a command from before a '
                                       'reset?)', throttle_duration_sec=1.0)
                return
            if cmd is not None:
                self.last_command = (cmd, tick)
                self.command_age.append(self.sim.tick - tick)
                self.newest_command_tick = max(self.newest_command_tick, tick)
                self.lag_released = False
            self.pending[tick] = cmd
            self.command_arrived.notify_all()

    def on_reset(self, req: ResetSim.Request, resp: ResetSim.Response) -> ResetSim.Response:
        from dataclasses import replace

        try:
            with self.lock:
                terrain = self.sim.terrain_cfg
                if req.terrain_kind:
                    terrain = replace(terrain, kind=req.terrain_kind)
                if req.void_density >= 0:
                    terrain = replace(terrain, void_density=float(req.void_density))
                if req.seed >= 0:
                    terrain = replace(terrain, seed=int(req.seed))
                terrain = replace(terrain, level=int(req.level))
                terrain.validate()
                self.sim.reset(terrain=terrain)
                self.pending.clear()
                self.last_command = None
                self.newest_command_tick = -1
                self.last_hm = self.last_hm_state = None  # no re-send of the old episode's
                self.termination_reason = ''
                self.episode += 1
                self.pub_episode.publish(UInt64(data=self.episode))  # before tick 0's state
                self.command_arrived.notify_all()  # a lockstep wait for the old tick ends
            self.pub_markers.publish(terrain_markers(self.sim.terrain))
            resp.success = True
            resp.message = (f'reset: {terrain.kind}, {terrain.void_density:.0%} voids, '
                            f'seed {terrain.seed}')
        except ValueError as exc:
            resp.success = False
            resp.message = f'reset rejected: {exc}'
        self.get_logger().info(resp.message)
        return resp

    # ------------------------------------------------------------------ publishing
    def publish_tick(self, check_step: bool = False) -> None:
        """Tick k's outputs, the state first: in lockstep the controller starts on it while
        the rest goes out. check_step: run the last step's termination and command-timeout
        checks once the state, planner_state, height map and /clock are out (before the
        tools, /tf and /diagnostics, so a diagnostics tick reports them)."""
        sim, k = self.sim, self.sim.tick
        t = sim.time
        state_due, hm_due = k % self.every_state == 0, k % self.every_hm == 0
        tools_due = k % self.every_tools == 0
        if state_due or hm_due or tools_due:  # the state is read out only when sent
            state = sim.state()
        if state_due or hm_due:
            state_bytes = self.state_encoder.encode(state)
        if state_due:
            self.pub_state.publish(state_bytes)
        if hm_due:
            self.last_hm = ros_io.heightmap_to_msg(sim.heightmap(), t)
            self.last_hm_state = state_bytes  # kept for lockstep re-sends
            self.pub_planner_state.publish(state_bytes)
            self.pub_hm.publish(self.last_hm)
        if k % self.every_clock == 0:
            self.pub_clock.publish(cdr.encode_clock(t))
        if check_step:
            self.check_termination()
            self.check_command_timeout()
        if tools_due:
            self.publish_tools(state)
        if k % self.every_tf == 0:
            self.pub_tf.publish(encode_tf(self.frames.dynamic(), t))
        if k % self.every_diag == 0:
            self.publish_diagnostics()

    def publish_tools(self, s) -> None:
        st = ros_io.stamp(s.time)
        js = JointState()
        js.header.stamp = st
        js.name = list(JOINT_NAMES)
        js.position, js.velocity, js.effort = s.q.tolist(), s.qd.tolist(), s.tau.tolist()
        self.pub_joints.publish(js)
        od = Odometry()
        od.header.stamp = st
        od.header.frame_id = ros_io.WORLD_FRAME
        od.child_frame_id = ros_io.BASE_FRAME
        p, q = od.pose.pose.position, od.pose.pose.orientation
        p.x, p.y, p.z = (float(v) for v in s.base_pos)
        q.w, q.x, q.y, q.z = (float(v) for v in s.base_quat)
        tw = od.twist.twist
        tw.linear.x, tw.linear.y, tw.linear.z = (float(v) for v in s.base_lin_vel)
        tw.angular.x, tw.angular.y, tw.angular.z = (float(v) for v in s.base_ang_vel)
        self.pub_odom.publish(od)

    def _age_ms(self, q: float) -> float:
        ages = list(self.command_age)
        return float(np.percentile(ages, q)) * self.sim_cfg.physics_dt * 1e3 if ages else 0.0

    def timing_values(self) -> dict[str, str]:
        """RTF over the last ~10 diagnostics, tick compute, overruns, command latency and
        lag in ticks, hold (lag-bound waits) and damping (command timeout) events."""
        now = time.monotonic()
        self.rtf_window.append((now, self.sim.time))
        (w0, t0), (w1, t1) = self.rtf_window[0], self.rtf_window[-1]
        recent = (t1 - t0) / (w1 - w0) if w1 > w0 and t1 >= t0 else self.rtf

        def pct(values, q: float, scale: float = 1.0, fmt: str = '.0f') -> str:
            return format(float(np.percentile(list(values), q)) * scale, fmt) if values \
                else 'nan'

        return {
            'real_time_factor_recent': f'{recent:.3f}',
            'tick_compute_ms_p50': pct(self.tick_compute, 50, 1e3, '.3f'),
            'tick_compute_ms_p99': pct(self.tick_compute, 99, 1e3, '.3f'),
            'overruns': str(self.overruns),
            # sim tick when a command arrived minus the tick of the state it answers
            'command_latency_ticks_p50': pct(self.command_age, 50),
            'command_latency_ticks_p99': pct(self.command_age, 99),
            # at each step: sim tick minus the tick the newest command answers (realtime)
            'command_lag_ticks_p50': pct(self.step_lag, 50),
            'command_lag_ticks_p99': pct(self.step_lag, 99),
            'command_lag_ticks_max': pct(self.step_lag, 100),
            'max_command_lag': str(self.cfg.max_command_lag),
            'hold_events': str(self.lag_waits),
            'events_hold_lag_bound': str(self.lag_waits),
            'lag_wait_s': f'{self.lag_wait_s:.3f}',
            'lag_releases': str(self.lag_releases),
            'damp_events': str(self.sim.command_timeouts),
            'events_damp_command_timeout': str(self.sim.command_timeouts),
        }

    def publish_diagnostics(self) -> None:
        self.command_publishers.check()
        wall = time.monotonic() - self.wall_start
        self.rtf = self.sim.time / wall if wall > 0 else 0.0
        status = DiagnosticStatus(name='gaitnet_sim', hardware_id='go1_mujoco')
        timed_out = self.sim.command_timed_out
        status.level = (DiagnosticStatus.ERROR if self.termination_reason else
                        DiagnosticStatus.WARN if timed_out else DiagnosticStatus.OK)
        status.message = self.termination_reason or ('command timeout: joint damping'
                                                     if timed_out else 'running')
        values = {'mode': self.cfg.mode, 'sim_time': f'{self.sim.time:.3f}',
                  'tick': str(self.sim.tick), 'real_time_factor': f'{self.rtf:.3f}',
                  'rejected_commands': str(self.rejected + self.guard.total),
                  'rejected_joint_command': str(self.rejected
                                                + self.guard.counts.get('joint_command', 0)),
                  **{f'rejected_{c}': str(n) for c, n in sorted(self.guard.counts.items())
                     if c != 'joint_command'},
                  **self.command_publishers.values(),
                  'last_rejection': self.last_rejection,
                  'termination': self.termination_reason,
                  'episode': str(self.episode),
                  'command_timeouts': str(self.sim.command_timeouts),
                  'last_command_tick': str(self.sim.command_tick),
                  'stale_commands': str(self.sim.stale_commands),
                  # how old the answered state is when its command arrives, ms of sim time
                  'command_age_ms_p50': f'{self._age_ms(50):.1f}',
                  'command_age_ms_max': f'{self._age_ms(100):.1f}',
                  'command_timed_out': str(timed_out).lower(),
                  **self.timing_values()}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ros_io.stamp(self.sim.time)
        self.pub_diag.publish(msg)

    # ------------------------------------------------------------------ the loop
    def run(self) -> int:
        """The physics loop; returns when max_duration is reached or on shutdown."""
        lockstep = self.cfg.mode == 'lockstep'
        dt = self.sim_cfg.physics_dt
        published = None  # (episode, tick) already published before the loop
        if not lockstep and self.cfg.realtime_wait_for_command:
            # Hold the first state until a controller answers, so the robot is not left
            # under the damping default while the graph is still discovering itself.
            with self.lock:
                self.publish_tick()
                published = (self.episode, self.sim.tick)
            if not self.wait_for_command(0):
                return 0
        self.wall_start = time.monotonic()
        t_next = time.perf_counter()
        stepped_episode = None  # the episode of the last step, until its checks ran
        while rclpy.ok(context=self.context):
            t_tick = time.perf_counter()
            with self.lock:
                episode, k = self.episode, self.sim.tick
                if published != (episode, k):
                    # The last step's checks once its state is out (in lockstep the
                    # controller works on it meanwhile); not after a reset in between.
                    self.publish_tick(check_step=stepped_episode == episode)
                published = stepped_episode = None
            compute = time.perf_counter() - t_tick
            if self.cfg.exit_on_termination and self.termination_reason:
                break
            if self.cfg.max_duration > 0 and self.sim.time >= self.cfg.max_duration - 1e-9:
                break
            if lockstep:
                if not self.wait_for_command(k, episode):
                    break
            else:
                if self.wait_for_lag(k):
                    t_next = time.perf_counter()  # slowed down: no burst to catch up
                t_next += dt
                delay = t_next - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.1:
                    t_next = time.perf_counter()  # fell far behind: do not burst to catch up
            with self.lock:
                if self.episode != episode:
                    continue  # reset while waiting: publish the new episode's tick 0
                age = 0
                if lockstep:
                    cmd = self.pending.pop(k, None)
                    self.pending = {t: c for t, c in self.pending.items() if t > k}
                else:  # each command is handed over once: the sim holds it (and times out)
                    cmd, age = self.last_command or (None, 0)
                    age = k - age if cmd is not None else 0
                    self.last_command = None
                    self.pending.clear()
                t_step = time.perf_counter()
                self.sim.step(cmd, age)
                stepped_episode = self.episode
                compute += time.perf_counter() - t_step
                if not lockstep and self.newest_command_tick >= 0:
                    self.step_lag.append(k - self.newest_command_tick)
            self.tick_compute.append(compute)
            if compute > dt:
                self.overruns += 1
        self.publish_diagnostics()
        self.get_logger().info(
            f'sim stopped at t = {self.sim.time:.3f} s (real-time factor {self.rtf:.2f})')
        return 0

    def wait_for_command(self, k: int, episode: int | None = None) -> bool:
        """Wait for the command of tick k; True when it is in (or a reset ended the wait)."""
        if self.polled:
            return self._poll_for_command(k, episode)
        with self.command_arrived:
            while k not in self.pending and (episode is None or episode == self.episode):
                if not rclpy.ok(context=self.context):
                    return False
                if not self.command_arrived.wait(timeout=self.cfg.lockstep_republish):
                    self.republish_waiting_state()
        return True

    def _poll_for_command(self, k: int, episode: int | None) -> bool:
        """wait_for_command in lockstep: this thread takes the commands (FastLane.poll) until
        the one of tick k is in, a reset ends the wait, or the node shuts down."""
        republish_at = time.monotonic() + self.cfg.lockstep_republish
        while True:
            with self.lock:
                if k in self.pending or (episode is not None and episode != self.episode):
                    return True
            now = time.monotonic()
            if now >= republish_at:
                with self.lock:
                    self.republish_waiting_state()
                republish_at = now + self.cfg.lockstep_republish
            # Short waits: a reset (the service, on the executor's thread) ends the wait
            # within POLL_S.
            if not self.fast.poll(min(republish_at - now, self.POLL_S)) \
                    or not rclpy.ok(context=self.context):
                return False

    def republish_waiting_state(self) -> None:
        """A peer that matched late may have missed them: the waiting state, and the latest
        height map with the state of its tick (what the planner decides on), again;
        receivers drop duplicates."""
        if self.last_hm is not None:
            self.pub_state.publish(self.last_hm_state)
            self.pub_planner_state.publish(self.last_hm_state)
            self.pub_hm.publish(self.last_hm)
        self.pub_state.publish(self.state_encoder.encode(self.sim.state()))

    def wait_for_lag(self, k: int) -> bool:
        """Realtime lag bound: before stepping tick k, wait until the newest command answers
        a tick >= k - max_command_lag, at most command_lag_wait s (then run on until a
        command comes again). True when it waited."""
        bound = self.cfg.max_command_lag
        if bound <= 0 or self.lag_released or self.newest_command_tick < 0:
            return False
        with self.command_arrived:
            if k - self.newest_command_tick <= bound:
                return False
            episode = self.episode
            t0 = time.monotonic()
            deadline = t0 + self.cfg.command_lag_wait
            while (k - self.newest_command_tick > bound and episode == self.episode
                   and rclpy.ok(context=self.context)):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    self.lag_released = True
                    self.lag_releases += 1
                    self.get_logger().warn(
                        f'no JointCommand for tick >= {k - bound} within '
                        f'{self.cfg.command_lag_wait:.2f} s: running on without the '
                        'controller (the command timeout applies)', throttle_duration_sec=1.0)
                    break
                self.command_arrived.wait(timeout=remaining)
            self.lag_waits += 1
            self.lag_wait_s += time.monotonic() - t0
        return True

    def check_command_timeout(self) -> None:
        if self.sim.command_timeouts != self.timeouts_seen:
            self.timeouts_seen = self.sim.command_timeouts
            self.get_logger().warn(
                f'no valid JointCommand for {self.sim_cfg.command_timeout * 1e3:.0f} ms of sim '
                f'time at t = {self.sim.time:.3f} s: joint damping until the next command '
                f'(timeout {self.timeouts_seen})')

    def check_termination(self) -> None:
        if self.termination_reason:
            return
        term = self.sim.termination()
        if term.reason and term.reason != 'time_out':
            self.termination_reason = term.reason
            self.get_logger().warn(f'termination at t = {self.sim.time:.3f} s: {term.reason}')


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = None
    executor = SingleThreadedExecutor()
    spinner: threading.Thread | None = None
    code = 0
    try:
        node = SimNode()
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        code = node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'sim: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        executor.shutdown(timeout_sec=1.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
