"""Soak: the realtime graph (sim + controller + planner, the default policy) walking the void
strip at 0.1 m/s, one /gaitnet/reset per episode (on a termination or after
GAITNET_BENCH_SOAK_EPISODE_S s of sim time, each with the next terrain seed), for
GAITNET_BENCH_SOAK_S s of wall time (default 3600). Reports node crashes, episodes, and each
node's resident memory (VmRSS) growth from the first 5 min (or the first quarter of a shorter
run) to the end.

Environment: GAITNET_BENCH_SOAK_S (wall s, default 3600), GAITNET_BENCH_SOAK_EPISODE_S (sim s
per episode, default 20), GAITNET_BENCH_SOAK_POLICY (default: the registry's default).
"""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
import threading
import time

from bench.harness import Measurement, Results

SAMPLE_S = 10.0  # wall s between memory samples


def rss_mib(pid: int) -> float:
    """Resident memory of a process, MiB (nan when it is gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def run(results: Results) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from gaitnet_msgs.srv import ResetSim
    from gaitnet_planner.registry import DEFAULT_POLICY
    from gaitnet_tools.bringup import Graph, GraphConfig
    from geometry_msgs.msg import Twist
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    seconds = float(os.environ.get('GAITNET_BENCH_SOAK_S', '3600'))
    episode_s = float(os.environ.get('GAITNET_BENCH_SOAK_EPISODE_S', '20'))
    policy = os.environ.get('GAITNET_BENCH_SOAK_POLICY', DEFAULT_POLICY)
    baseline_at = min(300.0, seconds / 4)
    sim_diag: dict[str, str] = {}
    lock = threading.Lock()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_soak', context=ctx)

    def on_diag(m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name == 'gaitnet_sim':
                with lock:
                    sim_diag.clear()
                    sim_diag.update({kv.key: kv.value for kv in s.values})

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    pub = node.create_publisher(Twist, 'cmd_vel', 10)
    twist = Twist()
    twist.linear.x = 0.1
    node.create_timer(0.05, lambda: pub.publish(twist))
    reset = node.create_client(ResetSim, 'gaitnet/reset')
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    logs = Path(tempfile.mkdtemp(prefix='bench_soak_'))
    graph = Graph(GraphConfig(mode='realtime', terrain='strip', void_density=0.2, duration=0.0,
                              policy=policy, log_dir=logs))
    samples: dict[str, list[tuple[float, float]]] = {}
    crashed: dict[str, int] = {}
    episodes, terminations, failed_resets = 0, 0, 0
    t0 = time.monotonic()
    try:
        graph.start()
        next_sample = time.monotonic()
        while time.monotonic() - t0 < seconds:
            crashed = {n: p.returncode for n, p in graph.procs.items() if p.poll() is not None}
            if crashed:
                break
            now = time.monotonic()
            if now >= next_sample:
                for name, proc in graph.procs.items():
                    samples.setdefault(name, []).append((now - t0, rss_mib(proc.pid)))
                next_sample += SAMPLE_S
            with lock:
                sim_time = float(sim_diag.get('sim_time', '0') or 0)
                termination = sim_diag.get('termination', '')
            if termination or sim_time >= episode_s:
                terminations += bool(termination)
                episodes += 1
                future = reset.call_async(ResetSim.Request(
                    seed=episodes, void_density=-1.0, terrain_kind='', level=0))
                end = time.monotonic() + 20.0
                while not future.done() and time.monotonic() < end:
                    time.sleep(0.05)
                if not (future.done() and future.result().success):
                    failed_resets += 1
                with lock:
                    sim_diag.clear()  # the next diagnostics are the new episode's
            time.sleep(0.5)
    finally:
        graph.stop()
        ex.shutdown()
        spin.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    wall = time.monotonic() - t0
    extra = {'wall_s': round(wall, 1), 'episodes': episodes, 'terminations': terminations,
             'failed_resets': failed_resets, 'crashed': crashed, 'policy': policy,
             'logs': str(logs)}
    v = float(len(crashed))
    results.add(Measurement('soak: crashed nodes', 'count', 1, v, v, v, v, extra))
    for name, series in samples.items():
        base = [m for t, m in series if t >= baseline_at]
        if not base:
            continue
        growth = (base[-1] - base[0]) / base[0] * 100.0
        results.add(Measurement(f'soak: {name} RSS growth after {baseline_at:.0f} s', '%', 1,
                                growth, growth, growth, growth,
                                {'rss_mib_at_baseline': round(base[0], 1),
                                 'rss_mib_end': round(base[-1], 1),
                                 'rss_mib_max': round(max(m for _, m in series), 1)}))
