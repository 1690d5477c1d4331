"""The node graph as processes: real-time factor, controller overruns, latencies.

Runs sim + controller + planner (scripted policy, so no checkpoint is needed) through the
bring-up in realtime for GRAPH_SECONDS of sim time and in lockstep for a shorter run, and
reads the nodes' own /diagnostics: real-time factor, tick compute, overruns, command latency
and lag in ticks, hold and damping events with their causes, and whether the robot fell.
The robot walks at SPEED on a flat square sized so that it stays on it for the whole run.

Each realtime run ends with a verdict, the rule of issue #22: PASS when the sim reports no
termination and the controller no damping event, and either the real-time factor is
>= 0.95 or the command lag held its bound (p99 <= the sim's max_command_lag, RTF < 1
reported); with the hog, hold events must also have been reported.

Environment: GAITNET_BENCH_GRAPH_S (realtime length, s of sim time, default 60);
GAITNET_BENCH_GRAPH_HOG (s: a busy-loop process on one core for that long from the start of
the realtime run, 0 = none); GAITNET_BENCH_GRAPH_OLD=1 also runs realtime on the old path
(MPC inline, no lag bound, wall-clock staleness damping after 50 ms) in the same bench, for a
side-by-side comparison.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

from bench.harness import Measurement, Results

# The old realtime path, as node overrides: MPC in the tick, no lag bound, damping 50 ms
# after the last state on the wall clock.
SPEED = 0.1  # m/s forward on /cmd_vel
MARGIN = 3.0  # m of ground left beyond the walk on each side

OLD_PATH = {'sim': ['max_command_lag:=0'],
            'controller': ['mpc_worker:=false', "sim_clock_topic:=''", 'hold_timeout:=0.02',
                           'stale_timeout:=0.05']}


def _hog(seconds: float) -> subprocess.Popen:
    """A busy loop on one core for `seconds` of wall time."""
    return subprocess.Popen([sys.executable, '-c',
                             f'import time\nend = time.monotonic() + {seconds}\n'
                             'while time.monotonic() < end: pass'])


def _run(mode: str, seconds: float, policy: str, extra: dict[str, list[str]] | None = None,
         hog_s: float = 0.0) -> dict[str, dict[str, str]]:
    from diagnostic_msgs.msg import DiagnosticArray
    from gaitnet_tools.bringup import Graph, GraphConfig
    from geometry_msgs.msg import Twist
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    diag: dict[str, dict[str, str]] = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_graph', context=ctx)

    def on_diag(m: DiagnosticArray) -> None:
        diag.update({s.name: {kv.key: kv.value for kv in s.values} for s in m.status})
        if any(s.name == 'gaitnet_sim' for s in m.status) and 'gaitnet_control' in diag:
            # The controller as the sim last reported: once the sim has exited, the
            # controller rightly damps (no state for stale_wall_timeout), after the run.
            diag['controller_at_sim_end'] = dict(diag['gaitnet_control'])

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    pub = node.create_publisher(Twist, 'cmd_vel', 10)
    twist = Twist()
    twist.linear.x = SPEED
    node.create_timer(0.05, lambda: pub.publish(twist))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    logs = Path(tempfile.mkdtemp(prefix=f'bench_graph_{mode}_'))
    extra = {node: list(v) for node, v in (extra or {}).items()}
    extra.setdefault('sim', []).append(f'terrain.flat_size:={flat_size(seconds)}')
    graph = Graph(GraphConfig(mode=mode, terrain='flat', void_density=0.0, duration=seconds,
                              policy=policy, log_dir=logs, extra=extra))
    t0 = time.monotonic()
    hog = None
    try:
        graph.start()
        if hog_s > 0:
            hog = _hog(hog_s)
        graph.wait(timeout=seconds * 20 + 120)
        time.sleep(1.5)  # the last 1 Hz diagnostics
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
        graph.stop()
        ex.shutdown()
        spin.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    diag['wall'] = {'seconds': f'{time.monotonic() - t0:.1f}', 'logs': str(logs)}
    return diag


def flat_size(seconds: float) -> float:
    """Side of the flat square (m, whole metres) for a walk from its centre at SPEED."""
    return float(2 * math.ceil(SPEED * seconds + MARGIN))


def verdict(d: dict[str, dict[str, str]], hog: bool) -> tuple[bool, str]:
    """(passed, why) for one realtime run, by the rule in the module docstring."""
    sim = d.get('gaitnet_sim', {})
    ctrl = d.get('controller_at_sim_end', d.get('gaitnet_control', {}))
    termination = sim.get('termination', '?')
    damps = _num(d, 'controller_at_sim_end', 'damp_events')
    rtf = _num(d, 'gaitnet_sim', 'real_time_factor')
    lag = _num(d, 'gaitnet_sim', 'command_lag_ticks_p99')
    bound = _num(d, 'gaitnet_sim', 'max_command_lag')
    holds = _num(d, 'gaitnet_sim', 'hold_events') + _num(d, 'controller_at_sim_end',
                                                         'hold_events')
    fails = []
    if termination != '':
        fails.append(f'termination {termination!r}')
    if damps != 0:  # nan (no report) fails too
        fails.append(f'{damps:.0f} controller damping events ({_events(ctrl)})')
    if not (rtf >= 0.95 or lag <= bound):
        fails.append(f'RTF {rtf:.2f} < 0.95 and command lag p99 {lag:.0f} > bound {bound:.0f}')
    if hog and not holds > 0:
        fails.append('no hold events reported under the hog')
    if fails:
        return False, '; '.join(fails)
    held = f'RTF {rtf:.2f}' + ('' if rtf >= 0.95 else f', lag p99 {lag:.0f} <= {bound:.0f}')
    return True, f'no fall, no damping, {held}'


def _num(d: dict[str, dict[str, str]], name: str, key: str) -> float:
    try:
        return float(d.get(name, {}).get(key, 'nan'))
    except ValueError:
        return float('nan')


def _events(d: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in d.items() if k.startswith('events_') and v != '0'}


def _report(results: Results, label: str, length: float, d: dict[str, dict[str, str]]) -> None:
    sim = d.get('gaitnet_sim', {})
    ctrl = d['controller_at_sim_end'] = d.get('controller_at_sim_end',
                                              d.get('gaitnet_control', {}))
    rtf = _num(d, 'gaitnet_sim', 'real_time_factor')
    results.add(Measurement(
        f'graph {label}: sim real-time factor', 'x', 1, rtf, rtf, rtf, rtf,
        {'sim_s': length, 'wall_s': d['wall']['seconds'],
         'recent': sim.get('real_time_factor_recent', '?'),
         'termination': sim.get('termination', '?') or 'none',
         'controller_mode': ctrl.get('mode', '?')}))
    for key, unit in (('tick_compute_ms_p50', 'ms'), ('tick_compute_ms_p99', 'ms'),
                      ('overruns', 'count'), ('command_latency_ticks_p50', 'ticks'),
                      ('command_latency_ticks_p99', 'ticks'), ('command_lag_ticks_p99', 'ticks'),
                      ('command_lag_ticks_max', 'ticks'), ('hold_events', 'count'),
                      ('lag_wait_s', 's'), ('damp_events', 'count')):
        v = _num(d, 'gaitnet_sim', key)
        results.add(Measurement(f'graph {label}: sim {key}', unit, 1, v, v, v, v,
                                _events(sim) if key.endswith('_events') else {}))
    for key, unit in (('tick_ms_p50', 'ms'), ('tick_ms_p99', 'ms'), ('overruns', 'count'),
                      ('mpc_solve_ms_p50', 'ms'), ('mpc_solve_ms_p99', 'ms'),
                      ('mpc_latency_ticks_p50', 'ticks'), ('mpc_latency_ticks_p99', 'ticks'),
                      ('state_gap_ticks_p99', 'ticks'), ('hold_events', 'count'),
                      ('damp_events', 'count')):
        v = _num(d, 'controller_at_sim_end', key)
        results.add(Measurement(f'graph {label}: controller {key}', unit, 1, v, v, v, v,
                                _events(ctrl) if key.endswith('_events') else {}))
    for key in ('latency_ms_p50', 'latency_ms_p99'):
        v = _num(d, 'gaitnet_planner', key)
        results.add(Measurement(f'graph {label}: planner {key}', 'ms', 1, v, v, v, v))


def run(results: Results) -> None:
    seconds = float(os.environ.get('GAITNET_BENCH_GRAPH_S', '60'))
    hog_s = float(os.environ.get('GAITNET_BENCH_GRAPH_HOG', '0'))
    old = os.environ.get('GAITNET_BENCH_GRAPH_OLD', '') == '1'
    hog = f' (hog {hog_s:.0f} s)' if hog_s > 0 else ''
    runs = [(f'realtime{hog}', 'realtime', seconds, None)]
    if old:
        runs.append((f'realtime old path{hog}', 'realtime', seconds, OLD_PATH))
    runs.append(('lockstep', 'lockstep', min(seconds, 10.0), None))
    for label, mode, length, extra in runs:
        d = _run(mode, length, 'scripted', extra, hog_s if mode == 'realtime' else 0.0)
        _report(results, label, length, d)
        if mode == 'realtime':
            ok, why = verdict(d, hog_s > 0)
            print(f'graph {label}: {"PASS" if ok else "FAIL"}: {why}', flush=True)
