"""`make demo` side by side: the lockstep graph's real-time factor, new code against old.

Runs `python -m gaitnet_tools.demo --no-render` (sim + controller + planner in lockstep,
the MCAP recorder on every topic, 0.15 m/s on 20 % voids) for DEMO_S of sim time, on this
tree and on commit OLD_COMMIT (a temporary git worktree whose packages come first on
PYTHONPATH; the messages and the parameter files are this tree's), alternating REPS times
so that both see the same machine. Each run is timed by bench.rtf_probe, a listener beside
the graph (this tree's code for both sides): sim time over wall time between the second and
the last /odom, the nodes' start-up excluded. The demo's own figure is shown as demo_rtf
(the old demo tool's includes the start-up). Reports each run's summary (real-time factor,
controller overruns, MPC and planner latencies, survival) and the ratio of the median
real-time factors (issue #22: >= 2x).

Environment: GAITNET_BENCH_DEMO_S (s of sim time per run, default 20, as `make demo`);
GAITNET_BENCH_DEMO_REPS (runs per side, default 2); GAITNET_BENCH_DEMO_OLD (the old side's
commit, default OLD_COMMIT; e.g. HEAD to time an uncommitted change alone).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile

import numpy as np

from bench.harness import Results, old_checkout, summarize

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = '971c442'  # main when #22 measured make demo at a real-time factor of 0.131
RUN_TIMEOUT_S = 900
KEYS = ('survived', 'sim_time', 'distance_m', 'steps', 'real_time_factor', 'demo_rtf',
        'controller_overruns', 'mpc_solve_ms_p50', 'mpc_solve_ms_p99',
        'planner_latency_ms_p50', 'planner_latency_ms_p99')


def _demo(env: dict | None, seconds: float, tmp: Path, tag: str) -> dict:
    """One demo run's summary, its real-time factor replaced by the probe's
    (bench.rtf_probe, this tree's code whichever side runs: the old demo tool timed its
    runs with the start-up included); the demo's own figure is kept as `demo_rtf`."""
    out = tmp / f'bag_{tag}'
    probe_out = tmp / f'probe_{tag}.json'
    probe = subprocess.Popen([sys.executable, '-m', 'bench.rtf_probe', str(probe_out)],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cmd = [sys.executable, '-m', 'gaitnet_tools.demo', '--no-render', '--duration',
           str(seconds), '--out', str(out)]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, env=env,
                             timeout=RUN_TIMEOUT_S, cwd=ROOT)
    finally:
        probe.send_signal(signal.SIGINT)
        try:
            probe.wait(timeout=30)
        except subprocess.TimeoutExpired:
            probe.kill()
            probe.wait()
    lines = [ln for ln in res.stdout.strip().splitlines() if ln.startswith('{')]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f'demo ({tag}) exited {res.returncode}:\n{res.stdout[-2000:]}\n'
                           f'{res.stderr[-2000:]}')
    summary = json.loads(lines[-1])
    timed = json.loads(probe_out.read_text()) if probe_out.is_file() else {}
    if 'real_time_factor' not in timed:
        raise RuntimeError(f'demo ({tag}): the probe saw fewer than two /odom: {timed}')
    summary['demo_rtf'] = summary.get('real_time_factor')
    summary['real_time_factor'] = round(timed['real_time_factor'], 3)
    return summary


def run(results: Results) -> None:
    seconds = float(os.environ.get('GAITNET_BENCH_DEMO_S', '20'))
    reps = int(os.environ.get('GAITNET_BENCH_DEMO_REPS', '2'))
    old_commit = os.environ.get('GAITNET_BENCH_DEMO_OLD', OLD_COMMIT)
    with old_checkout(ROOT, old_commit) as old, \
            tempfile.TemporaryDirectory(prefix='gaitnet-bench-demo-') as tmp_name:
        tmp = Path(tmp_name)
        runs: dict[str, list[dict]] = {'new': [], 'old': []}
        for rep in range(reps):
            sides = [('new', None)]
            if old is not None:
                tree, env = old
                env = dict(env)
                env['PYTHONPATH'] = os.pathsep.join(
                    [str(tree / 'ros2_ws' / 'src' / 'gaitnet_tools'), env['PYTHONPATH']])
                sides.append(('old', env))
            for side, env in (sides if rep % 2 == 0 else sides[::-1]):
                r = _demo(env, seconds, tmp, f'{side}{rep}')
                print(f'demo ({side}, run {rep + 1}): '
                      + json.dumps({k: r.get(k) for k in KEYS}), flush=True)
                runs[side].append(r)
    for side, rs in runs.items():
        if rs:
            results.add(summarize(f'demo ({side}{"" if side == "new" else " " + old_commit}) '
                                  'real-time factor', np.array([r['real_time_factor']
                                                                for r in rs]), 'x',
                                  survived=sum(bool(r['survived']) for r in rs),
                                  overruns=[r['controller_overruns'] for r in rs]))
    if runs['old']:
        ratio = (np.median([r['real_time_factor'] for r in runs['new']])
                 / np.median([r['real_time_factor'] for r in runs['old']]))
        results.add(summarize('demo: new / old real-time factor', np.array([ratio]), 'x',
                              target='>= 2x'))
        print(f'  new / old real-time factor (medians): {ratio:.2f}x (target >= 2x)',
              flush=True)
