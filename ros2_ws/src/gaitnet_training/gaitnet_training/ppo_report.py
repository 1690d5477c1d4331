"""A PPO run's training metrics in blocks of iterations, as a markdown table.

    python training/ppo_report.py runs/ppo_omni_a3                 # blocks of 20 iterations
    python training/ppo_report.py runs/ppo_omni_a3 --every 50 --first 158

Reads OUT/metrics.csv of training/train_ppo.py (one row per iteration) and prints, per block:
the iterations and the decisions they collected, the falls per 1,000 decisions (episodes
that ended in a failure termination, not a time-out, over the decisions), the finished
episodes and their survival (for a --terrain mixed run also per terrain, approximately:
see Block), the mean curriculum level, the policy's KL to its --init
(`ppo_anchor_kl`, empty without an anchor), the step KL, the adaptive learning rate, the
policy entropy, the mean swing duration and the rollout's decisions/s. A last line gives the
run's totals. docs/ppo_training.md quotes these tables.
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
import math
from pathlib import Path
import sys

import numpy as np

THESIS_DECISIONS = 700 * 100 * 500  # the thesis' budget: iterations x agents x decisions


def read_metrics(path: Path) -> list[dict[str, float]]:
    """The rows of a metrics.csv as floats (nan for empty cells); [] if there is no file.
    A row with fewer cells than the header (a killed run's last line) is left out."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline='') as f:
        reader = csv.reader(f)
        header = next(reader, [])
        rows = []
        for cells in reader:
            if len(cells) != len(header):
                continue
            rows.append({k: float(v) if v not in ('', 'nan') else math.nan
                         for k, v in zip(header, cells)})
    return rows


@dataclass
class Block:
    """The summary of consecutive iterations first..last of a run."""

    first: int
    last: int
    decisions: int
    falls: int
    episodes: int
    level: float
    anchor_kl: float
    approx_kl: float
    learning_rate: float
    entropy: float
    swing: float
    decisions_per_s: float
    wall_s: float  # the run's wall time at the block's last iteration
    # A 'mixed' run's survival on each terrain, approximate: survival_curriculum /
    # survival_strip over the block's iterations, each weighted by the iteration's finished
    # episodes of both terrains (metrics.csv has no per-terrain count, and the terrain that
    # falls more finishes more episodes); nan for a run on one terrain.
    survival_tiles: float = math.nan
    survival_strip: float = math.nan

    @property
    def falls_per_1k(self) -> float:
        return 1000.0 * self.falls / self.decisions if self.decisions else math.nan

    @property
    def survival(self) -> float:
        return 1.0 - self.falls / self.episodes if self.episodes else math.nan


def _mean(rows: list[dict[str, float]], key: str) -> float:
    values = np.array([r.get(key, math.nan) for r in rows], dtype=float)
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else math.nan


def _weighted(rows: list[dict[str, float]], key: str) -> float:
    """The mean of `key` over rows with a finite value, weighted by their episodes."""
    pairs = [(r.get(key, math.nan), r['episodes']) for r in rows]
    pairs = [(v, w) for v, w in pairs if math.isfinite(v) and w > 0]
    total = sum(w for _, w in pairs)
    return sum(v * w for v, w in pairs) / total if total else math.nan


def blocks(rows: list[dict[str, float]], every: int, first: int = 1) -> list[Block]:
    """Rows (in iteration order) from iteration `first` on, `every` iterations per block.
    A block's decisions are the growth of the cumulative `decisions` column over it; its
    falls are each iteration's finished episodes times one minus their survival."""
    if every < 1:
        raise ValueError(f'every must be >= 1, got {every}')
    previous = 0.0
    kept = []
    for r in rows:
        if r['iteration'] >= first:
            kept.append((r, r['decisions'] - previous))
        previous = r['decisions']
    out = []
    for s in range(0, len(kept), every):
        part = kept[s:s + every]
        rs = [r for r, _ in part]
        falls = sum(int(round(r['episodes'] * (1.0 - r['survival'])))
                    for r in rs if r['episodes'] > 0)
        out.append(Block(
            first=int(rs[0]['iteration']), last=int(rs[-1]['iteration']),
            decisions=int(sum(d for _, d in part)), falls=falls,
            episodes=int(sum(r['episodes'] for r in rs)), level=_mean(rs, 'level_mean'),
            anchor_kl=_mean(rs, 'ppo_anchor_kl'), approx_kl=_mean(rs, 'ppo_approx_kl'),
            learning_rate=_mean(rs, 'ppo_learning_rate'), entropy=_mean(rs, 'ppo_entropy'),
            swing=_mean(rs, 'swing_mean'), decisions_per_s=_mean(rs, 'decisions_per_s'),
            wall_s=rs[-1]['wall_s'], survival_tiles=_weighted(rs, 'survival_curriculum'),
            survival_strip=_weighted(rs, 'survival_strip')))
    return out


def _cell(value: float, fmt: str) -> str:
    return '' if not math.isfinite(value) else format(value, fmt)


def table(run: list[Block], total_decisions: int) -> str:
    """The markdown table of `run`'s blocks and a totals line."""
    mixed = any(math.isfinite(b.survival_strip) for b in run)
    lines = ['| iterations | decisions | falls / 1k decisions | episodes (survival) '
             + ('| survival tiles / strip (approx.) ' if mixed else '')
             + '| level | KL to init | step KL | learning rate | entropy | swing (s) '
             '| decisions/s |',
             '|---|---|---|---|' + ('---|' if mixed else '') + '---|---|---|---|---|---|---|']
    for b in run:
        split = (f'| {_cell(b.survival_tiles, ".3f")} / {_cell(b.survival_strip, ".3f")} '
                 if mixed else '')
        lines.append(
            f'| {b.first}-{b.last} | {b.decisions:,} | {_cell(b.falls_per_1k, ".2f")} '
            f'| {b.episodes} ({_cell(b.survival, ".3f")}) {split}| {_cell(b.level, ".2f")} '
            f'| {_cell(b.anchor_kl, ".3f")} | {_cell(b.approx_kl, ".3f")} '
            f'| {_cell(b.learning_rate, ".2e")} | {_cell(b.entropy, ".3f")} '
            f'| {_cell(b.swing, ".3f")} | {_cell(b.decisions_per_s, ".0f")} |')
    if run:
        wall = run[-1].wall_s
        lines.append('')
        share = total_decisions / THESIS_DECISIONS
        lines.append(f"{total_decisions:,} decisions in all ({share:.1%} of the thesis' "
                     f'{THESIS_DECISIONS / 1e6:.0f} M), {wall / 3600:.2f} h of training wall '
                     'time.')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('run', help='the run folder of train_ppo.py (its --out)')
    p.add_argument('--every', type=int, default=20, help='iterations per block (20)')
    p.add_argument('--first', type=int, default=1, help='the first iteration shown (1)')
    args = p.parse_args(argv)
    if args.every < 1 or args.first < 1:
        p.error('--every and --first must be >= 1')
    path = Path(args.run) / 'metrics.csv'
    if not path.is_file():
        print(f'ppo_report: no {path} (is {args.run} a train_ppo.py run folder?)',
              file=sys.stderr)
        return 2
    try:
        rows = read_metrics(path)
        if not rows:
            raise ValueError('no complete metrics row')
        run = blocks(rows, args.every, args.first)
    except (OSError, ValueError, KeyError) as exc:
        print(f'ppo_report: {path}: {exc}', file=sys.stderr)
        return 2
    if not run:
        print(f'ppo_report: {path}: no iteration from {args.first} on '
              f'(the last is {int(rows[-1]["iteration"])})', file=sys.stderr)
        return 2
    print(table(run, int(rows[-1]['decisions'])))
    return 0


if __name__ == '__main__':
    sys.exit(main())
