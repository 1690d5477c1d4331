"""Tiny benchmark harness: time a callable, report percentiles, collect results as JSON.

Each component adds a `bench_<component>.py` module with a `run(results: Results)` function;
`python -m bench` (or `make bench`) imports them all, prints one table and writes
`bench/results.json`. Benchmarks measure; tests never assert wall-clock speed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
from dataclasses import asdict, dataclass, field
import importlib
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import tempfile
import time
from types import ModuleType

import numpy as np


@dataclass
class Measurement:
    name: str
    unit: str
    n: int
    p50: float
    p90: float
    p99: float
    mean: float
    extra: dict = field(default_factory=dict)


@dataclass
class Results:
    measurements: list[Measurement] = field(default_factory=list)

    def add(self, m: Measurement) -> Measurement:
        self.measurements.append(m)
        print(format_row(m), flush=True)
        return m

    def time(self, name: str, fn: Callable[[], object], n: int, warmup: int = 10,
             unit: str = 'us', **extra: object) -> Measurement:
        """Time n calls of fn (after warmup calls) and record the per-call percentiles."""
        for _ in range(warmup):
            fn()
        scale = {'us': 1e6, 'ms': 1e3, 's': 1.0}[unit]
        samples = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            fn()
            samples[i] = (time.perf_counter() - t0) * scale
        return self.add(summarize(name, samples, unit, **extra))

    def to_json(self, path: Path) -> None:
        payload = {
            'machine': {'cpu_count': os.cpu_count(), 'platform': platform.platform(),
                        'python': platform.python_version()},
            'measurements': [asdict(m) for m in self.measurements],
        }
        path.write_text(json.dumps(payload, indent=2) + '\n')


def summarize(name: str, samples: np.ndarray, unit: str, **extra: object) -> Measurement:
    s = np.asarray(samples, dtype=float)
    return Measurement(name, unit, int(s.size), float(np.percentile(s, 50)),
                       float(np.percentile(s, 90)), float(np.percentile(s, 99)),
                       float(s.mean()), dict(extra))


def format_row(m: Measurement) -> str:
    extra = ' '.join(f'{k}={v}' for k, v in m.extra.items())
    return (f'{m.name:<48} n={m.n:<7d} p50={m.p50:10.2f} p90={m.p90:10.2f} '
            f'p99={m.p99:10.2f} {m.unit:<3} {extra}')


@contextlib.contextmanager
def old_checkout(root: Path, commit: str) -> Iterator[tuple[Path, dict] | None]:
    """A temporary git worktree of `commit` and the environment that runs its code: its
    gaitnet_common, gaitnet_control, gaitnet_sim and gaitnet_planner first on PYTHONPATH
    (the messages and the rest come from this tree's install). Yields (tree, env), or None
    when the worktree cannot be made (no git history); removed afterwards. For "old path vs
    new" benches."""
    with tempfile.TemporaryDirectory(prefix='gaitnet-old-') as tmp:
        tree = Path(tmp) / 'tree'
        add = subprocess.run(['git', '-C', str(root), 'worktree', 'add', '--detach', str(tree),
                              commit], capture_output=True, text=True)
        if add.returncode != 0:
            print(f'old path skipped: git worktree add {commit} failed: {add.stderr.strip()}',
                  flush=True)
            yield None
            return
        try:
            src = tree / 'ros2_ws' / 'src'
            env = dict(os.environ)
            pkgs = [str(src / p) for p in ('gaitnet_common', 'gaitnet_control', 'gaitnet_sim',
                                           'gaitnet_planner', 'gaitnet_training')]
            env['PYTHONPATH'] = os.pathsep.join(pkgs + [env.get('PYTHONPATH', '')])
            yield tree, env
        finally:
            subprocess.run(['git', '-C', str(root), 'worktree', 'remove', '--force', str(tree)],
                           capture_output=True)


def training_module(training: Path, name: str) -> ModuleType:
    """Module `name` of gaitnet_training ('env', 'collect_costmaps', 'loop', ...) from the tree
    whose training/ folder is `training`. A tree from before the package keeps its libraries
    in training/ itself, there named as in FLAT_NAMES."""
    package = training.resolve().parent / 'ros2_ws' / 'src' / 'gaitnet_training'
    if package.is_dir():
        sys.path.insert(0, str(package))
        return importlib.import_module(f'gaitnet_training.{name}')
    sys.path.insert(0, str(training.resolve()))
    return importlib.import_module(FLAT_NAMES.get(name, name))


# Module names of the libraries in a training/ folder from before gaitnet_training.
FLAT_NAMES = {'env': 'gaitnet_env', 'evaluation.spec': 'evaluate'}


def run_json(cmd: list[str], env: dict | None, timeout: float) -> dict:
    """Run a bench script (bench/env_rate.py, bench/costmap_rate.py) in its own process and
    return the JSON object on the last line of its output."""
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env,
                         timeout=timeout)
    return json.loads(out.stdout.strip().splitlines()[-1])
