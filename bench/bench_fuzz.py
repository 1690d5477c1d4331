"""The long fuzz run (bench/fuzz.py): >= 10,000 invalid messages per topic at up to 1 kHz in
all onto the realtime graph (sim + controller + planner, scripted policy) while the robot
walks. Reports the messages sent and counted per topic and node, node crashes, the lowest
base height, and the controller's command rate before and 1-2 s after the flood (wall, and
per state: the rate in sim time), with the pass criteria of issue #23.

Environment: GAITNET_BENCH_FUZZ_N (messages per topic, default 10000), GAITNET_BENCH_FUZZ_RATE
(messages/s in all, default 1000), GAITNET_BENCH_FUZZ_SEED (default 0).
"""

from __future__ import annotations

import os

from bench.fuzz import TOPICS, run_fuzz
from bench.harness import Measurement, Results


def run(results: Results) -> None:
    n = int(os.environ.get('GAITNET_BENCH_FUZZ_N', '10000'))
    rate = float(os.environ.get('GAITNET_BENCH_FUZZ_RATE', '1000'))
    seed = int(os.environ.get('GAITNET_BENCH_FUZZ_SEED', '0'))
    r = run_fuzz(n, rate=rate, seed=seed, print_progress=True)
    print(r.summary(), flush=True)
    for topic in TOPICS:
        for node, counted in r.counted[topic].items():
            v = float(counted)
            results.add(Measurement(f'fuzz: {topic} rejections counted by {node}', 'count', 1,
                                    v, v, v, v, {'sent': r.sent[topic],
                                                 'kinds': r.kinds[topic]}))
    achieved = sum(r.sent.values()) / r.flood_s if r.flood_s > 0 else float('nan')
    crashed = [name for name, code in r.crashed.items() if code is not None]
    checks = {'no_crash': not crashed, 'base_above_0.2': r.min_z > 0.2,
              'all_counted': not r.missing(),
              'rate_within_1s_95pct_wall': r.rate_after >= 0.95 * r.rate_before,
              'rate_within_1s_95pct_per_state': r.answered_after >= 0.95 * r.answered_before}
    for name, value, unit in (('flood rate achieved', achieved, 'msg/s'),
                              ('lowest base z', r.min_z, 'm'),
                              ('joint commands before', r.rate_before, '1/s'),
                              ('joint commands 1-2 s after', r.rate_after, '1/s'),
                              ('commands per state before', r.answered_before, 'ratio'),
                              ('commands per state 1-2 s after', r.answered_after, 'ratio')):
        results.add(Measurement(f'fuzz: {name}', unit, 1, value, value, value, value,
                                {'checks': checks, 'crashed': crashed,
                                 'missing': r.missing(), 'logs': str(r.logs)}))
