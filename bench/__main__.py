"""Run every bench/bench_*.py module: `python -m bench [name ...]`."""

from __future__ import annotations

import importlib
import os
from pathlib import Path
import sys

for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(var, '1')

from bench.harness import Results  # noqa: E402


def main(argv: list[str]) -> int:
    here = Path(__file__).parent
    names = sorted(p.stem for p in here.glob('bench_*.py'))
    wanted = [a.removeprefix('bench_') for a in argv]
    if wanted:
        unknown = [w for w in wanted if f'bench_{w}' not in names]
        if unknown:
            print(f'unknown benchmark(s): {unknown}; available: {names}', file=sys.stderr)
            return 2
        names = [f'bench_{w}' for w in wanted]
    results = Results()
    for name in names:
        print(f'== {name}', flush=True)
        importlib.import_module(f'bench.{name}').run(results)
    out = here / 'results.json'
    results.to_json(out)
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
