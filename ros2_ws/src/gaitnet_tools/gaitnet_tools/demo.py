"""`make demo`: the whole graph walking the Go1 over void terrain, recorded and summarised.

Starts the MCAP recorder (`ros2 bag record -a`) and the graph (sim + controller + planner,
separate processes, lockstep by default), commands a forward speed on /cmd_vel, watches the
run, then stops everything, renders a GIF of the run and prints a summary whose last line
is the same summary as one JSON object.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from gaitnet_common.constants import NUM_JOINTS
from gaitnet_planner.registry import DEFAULT_POLICY, POLICY_NAMES
import numpy as np

from gaitnet_tools.bringup import Graph, GraphConfig, Stopped, signals_stop
from gaitnet_tools.command_node import CommandNode


@dataclass
class DemoArgs:
    policy: str
    void_density: float
    speed: float
    duration: float
    seed: int
    mode: str
    out: Path
    render: bool


def parse_args(argv: list[str]) -> DemoArgs:
    p = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    # The default is the registry's (gaitnet_planner.registry.DEFAULT_POLICY).
    p.add_argument('--policy', choices=POLICY_NAMES, default=DEFAULT_POLICY,
                   help=f'planner policy (default {DEFAULT_POLICY})')
    p.add_argument('--void-density', type=float, default=0.2)
    p.add_argument('--speed', type=float, default=0.15,
                   help="forward command, m/s (0.15: above the planner's overlap_min_speed, "
                        'so two legs are in swing at times)')
    p.add_argument('--duration', type=float, default=20.0, help='s of sim time')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--out', type=Path, default=None, help='bag folder (default bags/demo_*)')
    p.add_argument('--no-render', action='store_true')
    a = p.parse_args(argv)
    from gaitnet_sim.terrain import MAX_STRIP_VOID_DENSITY
    if not 0.0 <= a.void_density <= MAX_STRIP_VOID_DENSITY:
        p.error(f'--void-density must be in [0, {MAX_STRIP_VOID_DENSITY}]')
    if a.duration <= 0:
        p.error('--duration must be positive')
    root = Path(os.environ.get('GAITNET_ROOT', '.'))
    out = a.out or root / 'bags' / f'demo_{time.strftime("%Y%m%d_%H%M%S")}'
    if out.exists():
        p.error(f'{out} exists: choose another --out')
    return DemoArgs(a.policy, a.void_density, a.speed, a.duration, a.seed, a.mode, out,
                    not a.no_render)


SAMPLE_TICKS = 40  # ticks between the samples of the GIF (25 Hz)


class Monitor(CommandNode):
    """A node in the demo process: publishes /cmd_vel, collects what the summary needs."""

    def __init__(self, speed: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from gaitnet_msgs.msg import ControllerStatus
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        super().__init__('demo_monitor', speed, 0.05)
        self.samples: list[np.ndarray] = []  # qpos every SAMPLE_TICKS ticks
        self.first_walk_x: float | None = None
        self.first_walk_t: float | None = None
        self.last_x = 0.0
        self.last_t = 0.0
        self.status = None
        self.diag: dict[str, dict[str, str]] = {}
        self.joints: tuple[int, np.ndarray] | None = None  # (tick, q) of the newest state
        # (sim time, wall time) of the second and the newest /odom: the real-time factor is
        # taken over the stepping only (the first /odom, of tick 0, goes out before the
        # sim's first wait for a command), not the nodes' start-up
        self.odom_seen = 0
        self.first_seen: tuple[float, float] | None = None
        self.last_seen: tuple[float, float] | None = None
        # The sim's 50 Hz /joint_states and /odom (one pair per tick, joints first), not the
        # 1 kHz robot_state: a reader more on robot_state costs the sim's every tick.
        self.node.create_subscription(JointState, '/joint_states', self.on_joints, 100)
        self.node.create_subscription(Odometry, '/odom', self.on_odom, 100)
        self.node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                      self.on_status, 10)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 10)
        self.spin()

    @staticmethod
    def _tick(stamp) -> int:
        return round((stamp.sec + stamp.nanosec * 1e-9) * 1000.0)

    def on_joints(self, m) -> None:
        if len(m.position) == NUM_JOINTS:
            self.joints = self._tick(m.header.stamp), np.asarray(m.position, dtype=float)

    def on_odom(self, m) -> None:
        tick = self._tick(m.header.stamp)
        if self.joints is None or self.joints[0] != tick:
            return  # no joint state of this tick (not the sim's, or lost)
        p, q = m.pose.pose.position, m.pose.pose.orientation
        self.last_x = float(p.x)
        self.last_t = tick / 1000.0
        self.last_seen = (self.last_t, time.monotonic())
        self.odom_seen += 1
        if self.odom_seen == 2:
            self.first_seen = self.last_seen
        if tick % SAMPLE_TICKS == 0:
            self.samples.append(np.concatenate([[p.x, p.y, p.z], [q.w, q.x, q.y, q.z],
                                                self.joints[1]]))

    def on_status(self, m) -> None:
        self.status = m
        if m.mode == m.MODE_WALK and self.first_walk_x is None and self.samples:
            self.first_walk_x = self.last_x
            self.first_walk_t = self.last_t

    def on_diag(self, m) -> None:
        for s in m.status:
            self.diag[s.name] = {kv.key: kv.value for kv in s.values}


def real_time_factor(mon: Monitor) -> float | None:
    """Sim time over wall time between the second and the last /odom the monitor saw: the
    graph stepping, without the nodes' start-up (None: fewer than three seen)."""
    if mon.first_seen is None or mon.last_seen is None:
        return None
    (t0, w0), (t1, w1) = mon.first_seen, mon.last_seen
    return round((t1 - t0) / (w1 - w0), 3) if w1 > w0 else None


def summarise(args: DemoArgs, mon: Monitor, wall: float, sim_exit: int) -> dict:
    sim = mon.diag.get('gaitnet_sim', {})
    ctrl = mon.diag.get('gaitnet_control', {})
    plan = mon.diag.get('gaitnet_planner', {})
    reason = sim.get('termination', '')
    walk_x = mon.first_walk_x if mon.first_walk_x is not None else mon.last_x
    walk_t = mon.first_walk_t if mon.first_walk_t is not None else mon.last_t
    distance = float(mon.last_x - (mon.samples[0][0] if mon.samples else 0.0))
    walk_time = max(mon.last_t - walk_t, 1e-9)

    def num(d: dict, k: str) -> float | None:
        try:
            return float(d[k])
        except (KeyError, ValueError):
            return None

    return {
        'survived': bool(mon.samples) and not reason and sim_exit == 0
        and mon.last_t >= args.duration - 0.05,
        'reason': reason or None,
        'policy': args.policy, 'void_density': args.void_density, 'speed_cmd': args.speed,
        'seed': args.seed, 'mode': args.mode,
        'sim_time': round(mon.last_t, 3),
        'distance_m': round(distance, 3),
        'mean_speed': round(float(mon.last_x - walk_x) / walk_time, 4),
        'steps': int(mon.status.accepted_actions) if mon.status else 0,
        'rejected_actions': int(mon.status.rejected_actions) if mon.status else 0,
        'real_time_factor': real_time_factor(mon),
        'wall_s': round(wall, 1),
        'controller_overruns': int(mon.status.overruns) if mon.status else None,
        'planner_latency_ms_p50': num(plan, 'latency_ms_p50'),
        'planner_latency_ms_p99': num(plan, 'latency_ms_p99'),
        'mpc_solve_ms_p50': num(ctrl, 'mpc_solve_ms_p50'),
        'mpc_solve_ms_p99': num(ctrl, 'mpc_solve_ms_p99'),
        'bag': str(args.out),
    }


def render(args: DemoArgs, samples: list[np.ndarray], path: Path) -> Path | None:
    from gaitnet_sim.render import render_trajectory
    from gaitnet_sim.terrain import Terrain, TerrainConfig

    if not samples:
        return None
    terrain = Terrain(TerrainConfig(kind='strip', void_density=args.void_density,
                                    seed=args.seed))
    return render_trajectory(terrain, samples[::2], 0.08, path)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    log_dir = args.out.parent / f'{args.out.name}_logs'
    cfg = GraphConfig(mode=args.mode, terrain='strip', void_density=args.void_density,
                      seed=args.seed, duration=args.duration, policy=args.policy,
                      log_dir=log_dir)
    print(f'demo: {args.policy} on a {args.void_density:.0%}-void strip at {args.speed} m/s '
          f'for {args.duration} s ({args.mode}); logs in {log_dir}', flush=True)
    recorder = subprocess.Popen(['ros2', 'bag', 'record', '-a', '-o', str(args.out)],
                                stdout=(log_dir.mkdir(parents=True, exist_ok=True) or
                                        (log_dir / 'record.log').open('w')),
                                stderr=subprocess.STDOUT)
    mon = Monitor(args.speed)
    graph = Graph(cfg)
    t0 = time.monotonic()
    sim_exit = 1
    wall = 0.0

    def stop_all() -> None:
        nonlocal wall
        wall = time.monotonic() - t0
        graph.stop()
        recorder.send_signal(signal.SIGINT)  # the bag keeps what was recorded
        try:
            recorder.wait(timeout=20)
        except subprocess.TimeoutExpired:
            recorder.kill()

    try:
        with signals_stop(stop_all):
            time.sleep(2.0)  # recorder and monitor discover the graph as it comes up
            graph.start()
            t0 = time.monotonic()
            node, code = graph.wait(timeout=args.duration * 50 + 120)
            sim_exit = code if node == 'sim' else 1
            if node != 'sim':
                print(f'demo: {node} exited with code {code}{graph.tail(node)}',
                      file=sys.stderr)
            time.sleep(0.5)  # last diagnostics
    except RuntimeError as exc:
        print(f'demo: {exc}', file=sys.stderr)
    except Stopped as exc:
        mon.close()
        print(f'demo: {exc}: stopped the graph and the recorder (bag {args.out})',
              file=sys.stderr)
        return 128 + exc.signum
    summary = summarise(args, mon, wall, sim_exit)
    mon.close()
    if args.render:
        try:
            gif = render(args, mon.samples, args.out.parent / f'{args.out.name}.gif')
            summary['video'] = str(gif) if gif else None
        except Exception as exc:  # noqa: BLE001 - rendering is best effort, say why
            print(f'demo: rendering failed: {exc}', file=sys.stderr)
            summary['video'] = None
    print('\n== demo summary ==')
    for k, v in summary.items():
        print(f'{k:>24}: {v}')
    print(json.dumps(summary))
    return 0 if summary['survived'] else 1


if __name__ == '__main__':
    sys.exit(main())
