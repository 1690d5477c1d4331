"""The node graph as processes: real-time factor, controller overruns, latencies.

Runs sim + controller + planner (scripted policy, so no checkpoint is needed) through the
bring-up in realtime for GRAPH_SECONDS of sim time and in lockstep for a shorter run, and
reads the nodes' own /diagnostics. Set GAITNET_BENCH_GRAPH_S to change the realtime length
(the issue asks for 60 s).
"""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
import threading
import time

from bench.harness import Measurement, Results


def _run(mode: str, seconds: float, policy: str) -> dict[str, dict[str, str]]:
    from diagnostic_msgs.msg import DiagnosticArray
    from gaitnet_tools.bringup import Graph, GraphConfig
    from geometry_msgs.msg import Twist
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    diag: dict[str, dict[str, str]] = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_graph', context=ctx)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diag.update(
        {s.name: {kv.key: kv.value for kv in s.values} for s in m.status}), 10)
    pub = node.create_publisher(Twist, 'cmd_vel', 10)
    twist = Twist()
    twist.linear.x = 0.1
    node.create_timer(0.05, lambda: pub.publish(twist))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    logs = Path(tempfile.mkdtemp(prefix=f'bench_graph_{mode}_'))
    graph = Graph(GraphConfig(mode=mode, terrain='flat', void_density=0.0, duration=seconds,
                              policy=policy, log_dir=logs))
    t0 = time.monotonic()
    try:
        graph.start()
        graph.wait(timeout=seconds * 20 + 120)
        time.sleep(1.5)  # the last 1 Hz diagnostics
    finally:
        graph.stop()
        ex.shutdown()
        spin.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    diag['wall'] = {'seconds': f'{time.monotonic() - t0:.1f}'}
    return diag


def _num(d: dict[str, dict[str, str]], name: str, key: str) -> float:
    try:
        return float(d.get(name, {}).get(key, 'nan'))
    except ValueError:
        return float('nan')


def run(results: Results) -> None:
    seconds = float(os.environ.get('GAITNET_BENCH_GRAPH_S', '60'))
    for mode, length in (('realtime', seconds), ('lockstep', min(seconds, 10.0))):
        d = _run(mode, length, 'scripted')
        rtf = _num(d, 'gaitnet_sim', 'real_time_factor')
        results.add(Measurement(
            f'graph {mode}: sim real-time factor', 'x', 1, rtf, rtf, rtf, rtf,
            {'sim_s': length, 'overruns': d.get('gaitnet_control', {}).get('overruns', '?')}))
        for key in ('tick_ms_p50', 'tick_ms_p99', 'mpc_solve_ms_p50', 'mpc_solve_ms_p99'):
            v = _num(d, 'gaitnet_control', key)
            results.add(Measurement(f'graph {mode}: controller {key}', 'ms', 1, v, v, v, v))
        for key in ('latency_ms_p50', 'latency_ms_p99'):
            v = _num(d, 'gaitnet_planner', key)
            results.add(Measurement(f'graph {mode}: planner {key}', 'ms', 1, v, v, v, v))
