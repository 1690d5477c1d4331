"""Side-by-side comparison of evaluation runs (training/evaluate.py result folders), with the
thesis' own overall survival figures as reference rows.

    python training/compare.py results/scripted results/single_leg \
        --markdown results/comparison.md --figure results/comparison.png

With two or more folders it also pairs the first with each other one, episode by episode on
the seeds both ran (same cell and episode seed, same protocol and episode length): the
episodes only one of the two survived, with the exact McNemar p-value.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from gaitnet_training.results_io import (
    discordant,
    mcnemar_p,
    paired_rows,
    read_complete_rows,
)

# Mean survival over the thesis' 9 x 4 grid, 50 trials of 20 s per cell (sections 4.3-4.5).
THESIS_SURVIVAL: dict[str, tuple[str, float]] = {
    'gaitnet': ('GaitNet (thesis Fig 4.10)', 0.694),
    'gaitnet_duration_ablated': ('Duration-Ablated GaitNet (thesis Fig 4.12)', 0.672),
    'gaitnet_cost_ablated': ('Cost-Ablated GaitNet (thesis Fig 4.15)', 0.777),
    'single_leg': ('Single-leg baseline (thesis Fig 4.11)', 0.256),
}
THESIS_GRID = {'cells': 36, 'trials': 50, 'duration': 20.0}


def load_summary(folder: Path | str) -> dict[str, Any]:
    path = Path(folder) / 'summary.json'
    if not path.is_file():
        raise FileNotFoundError(f'{path}: no summary.json (run training/evaluate.py first)')
    return json.loads(path.read_text())


def is_reduced(s: dict[str, Any]) -> bool:
    """True when a run used less than the thesis protocol (grid, trials or duration)."""
    return (s['cells_done'] < THESIS_GRID['cells'] or s['trials'] < THESIS_GRID['trials']
            or s['duration'] < THESIS_GRID['duration'] or not s['complete'])


def protocol_name(s: dict[str, Any]) -> str:
    """The episode protocol of a run's summary ('project' for folders from before
    protocols)."""
    return ((s.get('config') or {}).get('protocol') or {}).get('name', 'project')


def run_label(s: dict[str, Any]) -> str:
    """'<protocol> protocol, <seed set> seeds' of a run's summary."""
    from gaitnet_training.evaluation.spec import seed_set_name
    seed = (s.get('config') or {}).get('seed', 0)
    name = seed_set_name(seed)
    return f'{protocol_name(s)} protocol, ' + (f'{name} seeds' if name in ('tuning', 'heldout')
                                              else name)


def by_velocity(s: dict[str, Any]) -> dict[float, float]:
    """Survival per commanded velocity, averaged over the densities run."""
    out: dict[float, list[float]] = {}
    for cell in s['cells'].values():
        out.setdefault(round(cell['velocity'], 3), []).append(cell['survival'])
    return {v: float(np.mean(r)) for v, r in sorted(out.items())}


def by_density(s: dict[str, Any]) -> dict[float, float]:
    out: dict[float, list[float]] = {}
    for cell in s['cells'].values():
        out.setdefault(round(cell['void_density'], 3), []).append(cell['survival'])
    return {d: float(np.mean(r)) for d, r in sorted(out.items())}


def pooled_swing(s: dict[str, Any]) -> tuple[float, float]:
    """Episode-weighted mean of the per-cell swing-duration means and stds, s."""
    cells = [c for c in s['cells'].values() if math.isfinite(c['swing_duration_mean'])]
    if not cells:
        return math.nan, math.nan
    w = np.array([c['episodes'] for c in cells], dtype=float)
    mean = float(np.average([c['swing_duration_mean'] for c in cells], weights=w))
    std = float(np.average([c['swing_duration_std'] for c in cells], weights=w))
    return mean, std


def _pct(x: float) -> str:
    return 'n/a' if not math.isfinite(x) else f'{100 * x:.1f}%'


def table(summaries: list[dict[str, Any]], thesis_rows: bool = True) -> str:
    """One markdown table: our runs, then the thesis' reference figures."""
    velocities = sorted({v for s in summaries for v in by_velocity(s)})
    head = ['policy', 'source', 'cells', 'trials/cell', 'episode', 'mean survival',
            *[f'v={v:.2f}' for v in velocities], 'swing s (mean, std)', 'steps/s']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for s in summaries:
        bv = by_velocity(s)
        sm, sd = pooled_swing(s)
        sps = np.mean([c['steps_per_s_mean'] for c in s['cells'].values()])
        source = f'this repo, {run_label(s)}' + (' (reduced)' if is_reduced(s) else '')
        lines.append('| ' + ' | '.join([
            s['policy'], source, f'{s["cells_done"]}/{s["cells_expected"]}',
            str(s['trials']), f'{s["duration"]:g} s', _pct(s['survival_mean']),
            *[_pct(bv.get(v, math.nan)) for v in velocities],
            'n/a' if not math.isfinite(sm) else f'{sm:.3f}, {sd:.3f}', f'{sps:.2f}']) + ' |')
    if thesis_rows:
        for label, value in THESIS_SURVIVAL.values():
            lines.append('| ' + ' | '.join([
                label, 'thesis (reference)', str(THESIS_GRID['cells']),
                str(THESIS_GRID['trials']), f'{THESIS_GRID["duration"]:g} s', _pct(value),
                *['-' for _ in velocities],
                '0.240, 0.034' if label.startswith('GaitNet') else '-', '-']) + ' |')
    return '\n'.join(lines) + '\n'


def figure(summaries: list[dict[str, Any]], path: Path | str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.2))
    names = [s['policy'] + (' *' if is_reduced(s) else '') for s in summaries]
    values = [100 * s['survival_mean'] for s in summaries]
    ref_names = [label.split(' (')[0] + ' [thesis]' for label, _ in THESIS_SURVIVAL.values()]
    ref_values = [100 * v for _, v in THESIS_SURVIVAL.values()]
    ax0.barh(names, values, color='tab:blue', label='this repo (* reduced)')
    ax0.barh(ref_names, ref_values, color='lightgrey', hatch='//', edgecolor='grey',
             label='thesis, 36 cells x 50 x 20 s')
    for i, v in enumerate(values + ref_values):
        ax0.text(v + 1, i, f'{v:.1f}%', va='center', fontsize=8)
    ax0.set_xlim(0, 110)
    ax0.set_xlabel('mean survival over the grid, %')
    ax0.invert_yaxis()
    ax0.legend(fontsize=8, loc='lower right')
    for s in summaries:
        bd = by_density(s)
        ax1.plot([100 * d for d in bd], [100 * r for r in bd.values()], marker='o',
                 label=s['policy'])
    ax1.set_xlabel('terrain difficulty (void density), %')
    ax1.set_ylabel('survival (mean over velocities), %')
    ax1.set_ylim(-5, 105)
    ax1.grid(alpha=0.3)
    if summaries:
        ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def paired(a: list[dict[str, str]], b: list[dict[str, str]]) -> tuple[int, int, int]:
    """(episodes both ran, only `a` survived, only `b` survived), matched by cell and seed."""
    return discordant(paired_rows(a, b, key=('cell', 'seed')))


def paired_text(folders: list[Path], summaries: list[dict[str, Any]]) -> str:
    """The first folder paired with each other one (markdown table), or '' for one folder."""
    if len(folders) < 2:
        return ''
    first = read_complete_rows(folders[0] / 'results.csv')
    lines = ['', f'Paired by seed with {summaries[0]["policy"]} ({folders[0]}):', '',
             '| against | paired episodes | only the first survived | only this one survived '
             '| p |', '|---|---|---|---|---|']
    for folder, s in zip(folders[1:], summaries[1:]):
        if (protocol_name(s), s['duration']) != (protocol_name(summaries[0]),
                                                 summaries[0]['duration']):
            lines.append(f'| {s["policy"]} ({folder}) | not paired: another protocol or '
                         'episode length | | | |')
            continue
        n, only_a, only_b = paired(first, read_complete_rows(folder / 'results.csv'))
        if n == 0:
            lines.append(f'| {s["policy"]} ({folder}) | not paired: no episode seed in '
                         'common | | | |')
            continue
        lines.append(f'| {s["policy"]} ({folder}) | {n} | {only_a} | {only_b} '
                     f'| {mcnemar_p(only_a, only_b):.2g} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('dirs', nargs='+', help='result folders of training/evaluate.py')
    p.add_argument('--markdown', default='', help='write the table here')
    p.add_argument('--figure', default='', help='write the figure here (png)')
    args = p.parse_args(argv)
    try:
        summaries = [load_summary(d) for d in args.dirs]
    except FileNotFoundError as exc:
        print(f'compare.py: error: {exc}', file=sys.stderr)
        return 2
    text = table(summaries)
    try:
        text += paired_text([Path(d) for d in args.dirs], summaries)
    except (OSError, KeyError) as exc:
        print(f'compare.py: error: a results.csv is missing or lacks a column ({exc})',
              file=sys.stderr)
        return 2
    print(text, end='')
    if args.markdown:
        Path(args.markdown).write_text(text)
    if args.figure:
        figure(summaries, args.figure)
    return 0


if __name__ == '__main__':
    sys.exit(main())
