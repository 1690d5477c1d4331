"""The results.csv format of training/evaluate.py, for every script that reads it.

One row per episode; `cell` names a grid cell (cell_name), `swings` holds the finished
swings as leg:lift-off:duration (parse_swings). complete_rows() is the one rule for which
rows count: evaluate.py rewrites its file with them before resuming, the report scripts
read them without touching a file that a running evaluation may be appending to.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path


def cell_name(void_density: float, velocity: float) -> str:
    return f'd{void_density:.2f}_v{velocity:.2f}'


def parse_swings(text: str) -> list[tuple[int, float, float]]:
    """'leg:start:duration ...' -> [(leg, start s, duration s), ...] sorted by start."""
    out = []
    for item in text.split():
        parts = item.split(':')
        if len(parts) != 3:
            raise ValueError(f'bad swing record {item!r}: want leg:start:duration')
        try:
            leg, start, dur = int(parts[0]), float(parts[1]), float(parts[2])
        except ValueError:
            raise ValueError(f'bad swing record {item!r}: not numbers') from None
        if not (math.isfinite(start) and math.isfinite(dur)) or dur < 0.0:
            raise ValueError(f'bad swing record {item!r}: non-finite or negative time')
        out.append((leg, start, dur))
    return sorted(out, key=lambda s: (s[1], s[0]))


def complete_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """The complete rows, each episode (cell, trial) once (the first: episodes are
    deterministic). A run killed while writing leaves a partial last line."""
    good, seen = [], set()
    for r in rows:
        if not (r.get('cell') and None not in r.values()
                and all(r.get(k) not in (None, '') for k in ('ticks', 'survived', 'trial'))):
            continue
        if (r['cell'], r['trial']) not in seen:
            seen.add((r['cell'], r['trial']))
            good.append(r)
    return good


def read_complete_rows(path: Path) -> list[dict[str, str]]:
    """complete_rows() of a results.csv, read-only."""
    with Path(path).open(newline='') as f:
        return complete_rows(list(csv.DictReader(f)))


__all__ = ['cell_name', 'complete_rows', 'parse_swings', 'read_complete_rows']
