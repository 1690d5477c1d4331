"""Search iterations per core-minute of a cost-map collector in one process (bench_costmaps).

    python bench/costmap_rate.py --training training --iterations 3 --seed 0 [-- --batch 50]

Runs as a script so that bench_costmaps can time another commit's collector the same way:
it imports the collector of the tree whose training/ folder --training names
(bench.harness.training_module) and the ROS packages from PYTHONPATH (bench_costmaps points
both at a git worktree of the old commit). It runs the collector's
own main() (one worker, --iterations, into a temporary --out) and times, in process CPU
seconds, each call of its new_root and run_iteration (the search's work; set-up such as
building the engine's sims is reported apart). Arguments after `--` go to the collector.
Prints one JSON line:
    iterations      iterations run (= samples + dropped)
    samples         samples written
    cpu_s           CPU s in new_root + run_iteration
    per_core_min    iterations per CPU minute of that work
    iteration_cpu_s CPU s of each run_iteration call
    physics_cpu_s   CPU s of cpu_s inside MuJoCo's mj_step1/mj_step2 (the physics floor)
    setup_cpu_s     CPU s of the rest of main() (imports excluded: engine/sim set-up, bags)
    factors_sha     sha256 (12 hex) of the samples' factors as written, in order
    first_factors   the first sample's factors (700 values, nan = failed), to compare paths
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from pathlib import Path
import sys
import tempfile
import time

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')


def main(argv: list[str]) -> int:
    extra: list[str] = []
    if '--' in argv:
        k = argv.index('--')
        argv, extra = argv[:k], argv[k + 1:]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--training', type=Path, required=True, help='the training/ folder to time')
    p.add_argument('--iterations', type=int, required=True, help='search iterations')
    p.add_argument('--seed', type=int, default=0, help='search seed')
    a = p.parse_args(argv)
    if a.iterations < 1:
        p.error('--iterations must be >= 1')
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bench.harness import training_module

    cc = training_module(a.training, 'collect_costmaps')

    spent = {'search': 0.0, 'physics': 0.0}
    inside = [False]
    per_iteration: list[float] = []

    def timed(fn, record=None):
        def wrapper(*args, **kwargs):
            t0 = time.process_time()
            inside[0] = True
            try:
                return fn(*args, **kwargs)
            finally:
                inside[0] = False
                dt = time.process_time() - t0
                spent['search'] += dt
                if record is not None:
                    record.append(dt)
        return wrapper

    def physics(fn):
        def wrapper(*args):
            if not inside[0]:
                return fn(*args)
            t0 = time.process_time()
            fn(*args)
            spent['physics'] += time.process_time() - t0
        return wrapper

    import mujoco

    # Both collectors call mujoco.mj_step1/mj_step2 through the module at each step.
    mujoco.mj_step1, mujoco.mj_step2 = physics(mujoco.mj_step1), physics(mujoco.mj_step2)
    cc.new_root = timed(cc.new_root)
    cc.run_iteration = timed(cc.run_iteration, per_iteration)
    with tempfile.TemporaryDirectory(prefix='costmap-rate-') as tmp:
        out = Path(tmp) / 'cm'
        t0 = time.process_time()
        cc.main(['--out', str(out), '--iterations', str(a.iterations), '--seed',
                 str(a.seed), *extra])
        total = time.process_time() - t0
        samples, digest, first = _samples(cc, training_module(a.training, 'bagio'), out)
    print(json.dumps({
        'iterations': len(per_iteration), 'samples': samples, 'cpu_s': spent['search'],
        'per_core_min': len(per_iteration) / spent['search'] * 60.0,
        'physics_cpu_s': spent['physics'],
        'iteration_cpu_s': per_iteration, 'setup_cpu_s': total - spent['search'],
        'factors_sha': digest, 'first_factors': first}))
    return 0


def _samples(cc, bagio, out: Path) -> tuple[int, str, list[float | None]]:
    """Samples in the bags of `out`, a digest of their factors in shard order, and the
    first sample's factors (None for nan)."""
    import numpy as np

    h = hashlib.sha256()
    n = 0
    first: list[float | None] = []
    for bag in sorted(d for d in out.iterdir() if d.is_dir()):
        for m in bagio.read_messages(bag, topics=[cc.SAMPLE_TOPIC]):
            factors = np.asarray(cc.unpack_sample(m.msg.data)['factors'], dtype=np.float32)
            h.update(factors.tobytes())
            if not n:
                first = [None if np.isnan(v) else float(v) for v in factors.ravel()]
            n += 1
    return n, h.hexdigest()[:12], first


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
