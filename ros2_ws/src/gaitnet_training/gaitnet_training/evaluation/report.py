"""The evaluation's results: results.csv read back (partial last line dropped), the
summary (survival per cell, run facts, hardware, commit) and the plots (survival heatmap,
swing schedule, swing-duration histogram)."""

from __future__ import annotations

from collections import Counter
import csv
import hashlib
import json
import math
import os
from pathlib import Path
import platform
import subprocess
import sys
from typing import Any

import numpy as np

from gaitnet_training.evaluation.spec import CSV_FIELDS, UsageError
from gaitnet_training.outputs import atomic_write_text, csv_line
from gaitnet_training.results_io import PROVENANCE, cell_name, complete_rows, parse_swings

# ---------------------------------------------------------------------------- results

def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete episode rows of a results.csv.

    A run killed while writing can leave a partial last line, and a folder written without
    the folder lock (by hand, or by another tool) can hold an episode twice: a repaired copy with
    the complete rows only, each episode once (the first; episodes are deterministic),
    then replaces the file by rename (a warning names what was dropped), so that the
    resumed run appends cleanly. The file is never edited in place.
    """
    if not path.is_file():
        return []
    text = path.read_text()
    if '\n' not in text:  # killed while writing the header: no rows yet
        if text:
            atomic_write_text(path, '')
        return []
    with path.open(newline='') as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        header = reader.fieldnames
    if header is not None and tuple(header) == tuple(f for f in CSV_FIELDS if f != PROVENANCE):
        raise UsageError(f'{path}: rows without provenance (written before rows carried '
                         'their commit and config), so it cannot be extended: use another '
                         'directory')
    if header is not None and tuple(header) != CSV_FIELDS:
        raise UsageError(f'{path}: not an evaluate.py results file (columns {header})')
    good = complete_rows(rows)
    if len(good) != len(rows) or (text and not text.endswith('\n')):
        print(f'evaluate.py: warning: {path}: dropped {len(rows) - len(good)} incomplete or '
              'repeated rows', file=sys.stderr)
        atomic_write_text(path, ','.join(CSV_FIELDS) + '\n'
                          + ''.join(csv_line(r, CSV_FIELDS) for r in good))
    return good


def read_json(path: Path) -> Any:
    """A JSON file of a results folder; UsageError (exit 2) naming it when it is corrupt."""
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f'{path} is corrupt ({exc}); repair or remove it') from None


def hardware() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'cpu': cpu, 'cpus_visible': len(os.sched_getaffinity(0)),
            'python': platform.python_version(), 'platform': platform.platform()}


# Outputs the scripts write into the checkout, left out of the dirty check: regenerating
# RESULTS.md between two parts of a run does not change the code that ran it.
GENERATED_PATHS = (':(top,exclude)results', ':(top,exclude)docs/RESULTS.md')


def git_commit() -> str:
    """The checkout's commit (12 hex digits), with '+dirty-' and a digest of the diff when
    tracked files other than the generated outputs differ from it; 'unknown' outside a git
    checkout."""
    here = Path(__file__).resolve().parent

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(['git', *args], capture_output=True, text=True, cwd=here,
                              timeout=30)
    try:
        head = git('rev-parse', '--short=12', 'HEAD')
        if head.returncode != 0 or not head.stdout.strip():
            return 'unknown'
        diff = git('diff', 'HEAD', '--', '.', *GENERATED_PATHS)
        if diff.returncode != 0:
            return 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    commit = head.stdout.strip()
    if not diff.stdout:
        return commit
    return f'{commit}+dirty-{hashlib.sha256(diff.stdout.encode()).hexdigest()[:8]}'


def summarize(rows: list[dict[str, str]], densities: tuple[float, ...],
              velocities: tuple[float, ...], trials: int) -> dict[str, Any]:
    """Per-cell and grid figures over the rows of this grid (trial < trials)."""
    cells: dict[str, Any] = {}
    rates = []
    for d in densities:
        for v in velocities:
            name = cell_name(d, v)
            mine = [r for r in rows if r['cell'] == name and int(r['trial']) < trials]
            n = len(mine)
            if not n:
                continue
            survived = [int(r['survived']) for r in mine]
            rate = float(np.mean(survived))
            rates.append(rate)
            swing = [float(x) for r in mine for x in r['swing_durations'].split()]
            cells[name] = {
                'void_density': d, 'velocity': v, 'episodes': n, 'survival': rate,
                'reasons': dict(Counter(r['reason'] for r in mine)),
                'distance_mean': float(np.mean([float(r['distance']) for r in mine])),
                'speed_mean': _nanmean([float(r['mean_speed']) for r in mine]),
                'steps_per_s_mean': float(np.mean([float(r['steps_per_s']) for r in mine])),
                'swing_duration_mean': float(np.mean(swing)) if swing else math.nan,
                'swing_duration_std': float(np.std(swing)) if swing else math.nan,
                'episode_wall_s': float(np.sum([float(r['wall_time']) for r in mine])),
                'sim_s_per_wall_s': (float(np.sum([float(r['time']) for r in mine]))
                                     / max(float(np.sum([float(r['wall_time'])
                                                         for r in mine])), 1e-9)),
            }
    expected = len(densities) * len(velocities)
    return {
        'survival_mean': float(np.mean(rates)) if rates else math.nan,
        'cells_done': len(rates), 'cells_expected': expected,
        'episodes': int(sum(c['episodes'] for c in cells.values())),
        'complete': len(rates) == expected and all(c['episodes'] == trials
                                                   for c in cells.values()),
        'reasons': dict(Counter(r['reason'] for r in rows if int(r['trial']) < trials)),
        'cells': cells,
    }


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


# ---------------------------------------------------------------------------- plots

def plot_survival(summary: dict[str, Any], densities: tuple[float, ...],
                  velocities: tuple[float, ...], title: str, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    grid = np.full((len(velocities), len(densities)), np.nan)
    for i, v in enumerate(velocities):
        for j, d in enumerate(densities):
            cell = summary['cells'].get(cell_name(d, v))
            if cell:
                grid[i, j] = 100.0 * cell['survival']
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(densities), 1.2 + 0.8 * len(velocities)))
    im = ax.imshow(grid, origin='lower', cmap='RdYlGn', vmin=0, vmax=100, aspect='auto')
    for i in range(len(velocities)):
        for j in range(len(densities)):
            text = 'n/a' if np.isnan(grid[i, j]) else f'{grid[i, j]:.0f}%'
            ax.text(j, i, text, ha='center', va='center', fontsize=9)
    ax.set_xticks(range(len(densities)), [f'{100 * d:.0f}%' for d in densities])
    ax.set_yticks(range(len(velocities)), [f'{v:.2f}' for v in velocities])
    ax.set_xlabel('terrain difficulty (void density)')
    ax.set_ylabel('commanded forward velocity, m/s')
    mean = summary['survival_mean']
    ax.set_title(f'{title}: mean survival {100 * mean:.1f}%', fontsize=10)
    fig.colorbar(im, ax=ax, label='survival, %')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_schedule(row: dict[str, str], title: str, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    from gaitnet_common.constants import LEG_NAMES
    import matplotlib.pyplot as plt
    swings = parse_swings(row['swings'])
    fig, ax = plt.subplots(figsize=(10, 2.6))
    colors = plt.get_cmap('tab10').colors
    for leg in range(len(LEG_NAMES)):
        bars = [(s, d) for lg, s, d in swings if lg == leg]
        ax.broken_barh(bars, (leg - 0.4, 0.8), color=colors[leg])
    ax.set_yticks(range(len(LEG_NAMES)), LEG_NAMES)
    ax.set_ylim(-0.6, len(LEG_NAMES) - 0.4)
    ax.invert_yaxis()
    ax.set_xlim(0.0, float(row['time']))
    ax.set_xlabel('time, s (bars: leg in swing)')
    ax.set_title(f'{title}: swing schedule, void density {float(row["void_density"]):.0%}, '
                 f'{float(row["velocity"]):.2f} m/s, seed {row["seed"]} ({row["reason"]})',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_durations(durations: list[float], title: str, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.2))
    if durations:
        ax.hist(durations, bins=np.arange(0.1, 0.3125, 0.0125), color='tab:blue',
                edgecolor='black')
        stats = f'mean {np.mean(durations):.3f} s, std {np.std(durations):.3f} s, ' \
                f'n = {len(durations)}'
    else:
        stats = 'no completed swings'
    ax.set_xlabel('swing duration, s')
    ax.set_ylabel('swings')
    ax.set_title(f'{title}: {stats}', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
