"""How acyclic a policy's stepping is, from the swings an evaluation recorded.

    python training/gait_pattern.py results/gaitnet results/single_leg   # table + figures

The thesis' claim for GaitNet is a non-periodic gait: legs chosen greedily, not in a fixed
order, with two legs in swing at times (its Figure 4.3). Three figures per episode, from the
`swings` column of an evaluate.py results.csv (leg:lift-off:duration of each finished swing):

- overlap share: the share of swings that lift off while another leg is still in swing;
  swings still in the air when an episode ends are not recorded, so neither is an overlap
  just before a fall;
- two-in-swing time: the share of the walking time (first lift-off to the end) with two or
  more legs in swing;
- leg-order regularity: the share of consecutive swings whose leg is the episode's most
  frequent successor of the previous leg. A fixed cycle (a crawl: FR, RL, FL, RR, ...) scores
  1.0; a greedy choice among the three other legs scores ~0.4-0.6.

For each folder the script also draws `two_in_swing.png`: the swing schedule (Figure 4.3
style) around the first moment with two legs in swing, when there is one.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass
import math
from pathlib import Path
import sys

from gaitnet_training.results_io import parse_swings, read_complete_rows

OVERLAP_EPS = 1e-6  # s: a lift-off at the very tick of the other leg's touchdown is no overlap


def mid_swing_lift_offs(swings: list[tuple[int, float, float]]) -> list[bool]:
    """For each swing (sorted by lift-off): whether it lifts off while an earlier-listed
    swing is still in the air (two legs lifting off at one tick count too)."""
    out, air_until = [], -math.inf
    for _, start, dur in swings:
        out.append(start < air_until - OVERLAP_EPS)
        air_until = max(air_until, start + dur)
    return out


@dataclass
class GaitPattern:
    """The acyclicity figures of one or more episodes (counts add up over episodes)."""

    swings: int = 0
    overlapping: int = 0  # swings that lifted off while another leg was in swing
    walking_s: float = 0.0  # s from the first lift-off to the episode's end
    two_in_swing_s: float = 0.0  # s with >= 2 legs in swing
    order_pairs: int = 0  # consecutive swing pairs
    order_modal: int = 0  # pairs whose leg is the modal successor of the previous leg
    episodes: int = 0
    episodes_with_overlap: int = 0

    @property
    def overlap_share(self) -> float:
        return self.overlapping / self.swings if self.swings else math.nan

    @property
    def two_in_swing_share(self) -> float:
        return self.two_in_swing_s / self.walking_s if self.walking_s > 0.0 else math.nan

    @property
    def order_regularity(self) -> float:
        return self.order_modal / self.order_pairs if self.order_pairs else math.nan

    def add(self, other: GaitPattern) -> GaitPattern:
        return GaitPattern(*(getattr(self, f) + getattr(other, f)
                             for f in self.__dataclass_fields__))


def episode_pattern(swings: list[tuple[int, float, float]], end_time: float) -> GaitPattern:
    """The figures of one episode's swings (sorted by lift-off), the episode ending at
    `end_time` s."""
    if not swings:
        return GaitPattern(episodes=1)
    overlapping = sum(mid_swing_lift_offs(swings))
    # Time with >= 2 legs in swing: sweep the lift-off (+1) and touchdown (-1) events.
    events = sorted([(s, 1) for _, s, _ in swings] + [(s + d, -1) for _, s, d in swings],
                    key=lambda e: (e[0], e[1]))
    depth, last, two = 0, events[0][0], 0.0
    for t, delta in events:
        if depth >= 2:
            two += t - last
        depth += delta
        last = t
    legs = [leg for leg, _, _ in swings]
    pairs = Counter(zip(legs, legs[1:]))
    modal: dict[int, int] = {}
    for (a, _), n in pairs.items():
        modal[a] = max(modal.get(a, 0), n)
    return GaitPattern(
        swings=len(swings), overlapping=overlapping,
        walking_s=max(end_time - swings[0][1], 0.0), two_in_swing_s=two,
        order_pairs=len(legs) - 1, order_modal=sum(modal.values()), episodes=1,
        episodes_with_overlap=int(overlapping > 0))


def folder_pattern(rows: list[dict[str, str]]) -> GaitPattern:
    """The pooled figures of evaluate.py result rows."""
    total = GaitPattern()
    for r in rows:
        total = total.add(episode_pattern(parse_swings(r['swings']), float(r['time'])))
    return total


def first_overlap(rows: list[dict[str, str]]) -> tuple[dict[str, str], float] | None:
    """(row, time) of the first episode (grid order) with two legs in swing, or None."""
    for r in rows:
        swings = parse_swings(r['swings'])
        for (_, start, _), mid in zip(swings, mid_swing_lift_offs(swings)):
            if mid:
                return r, start
    return None


def read_rows(folder: Path) -> list[dict[str, str]]:
    """The complete rows of a folder's results.csv, each (cell, trial) once, without
    changing the file (a running evaluate.py may be appending to it)."""
    path = Path(folder) / 'results.csv'
    if not path.is_file():
        raise FileNotFoundError(f'{path}: no results.csv (run training/evaluate.py first)')
    return read_complete_rows(path)


def table(named: list[tuple[str, GaitPattern]]) -> str:
    """A markdown table of pooled figures, one row per policy."""
    out = ['| policy | episodes | swings | swings lifted off while another leg was in swing '
           '| episodes with two legs in swing | time with two legs in swing | '
           'leg-order regularity (1.0 = fixed cycle) |', '|---|---|---|---|---|---|---|']
    for name, g in named:
        out.append(f'| {name} | {g.episodes} | {g.swings} | {g.overlapping} '
                   f'({100 * g.overlap_share:.2f}%) | {g.episodes_with_overlap} | '
                   f'{100 * g.two_in_swing_share:.2f}% | {g.order_regularity:.3f} |')
    return '\n'.join(out)


def plot_overlap(row: dict[str, str], at: float, title: str, path: Path,
                 window: float = 3.0) -> None:
    """Swing schedule (Figure 4.3 style) of `window` s around time `at`, two-leg swing
    intervals shaded."""
    import matplotlib
    matplotlib.use('Agg')
    from gaitnet_common.constants import LEG_NAMES
    import matplotlib.pyplot as plt
    swings = parse_swings(row['swings'])
    t0 = max(0.0, at - window / 2)
    t1 = min(float(row['time']), t0 + window)
    fig, ax = plt.subplots(figsize=(9, 2.6))
    colors = plt.get_cmap('tab10').colors
    for leg in range(len(LEG_NAMES)):
        bars = [(s, d) for lg, s, d in swings if lg == leg and s + d >= t0 and s <= t1]
        ax.broken_barh(bars, (leg - 0.4, 0.8), color=colors[leg])
    for i, (_, s, d) in enumerate(swings):
        for _, s0, d0 in swings[:i]:
            lo, hi = max(s, s0), min(s + d, s0 + d0)
            if hi > lo + OVERLAP_EPS and hi >= t0 and lo <= t1:
                ax.axvspan(lo, hi, color='red', alpha=0.25, lw=0)
    ax.set_yticks(range(len(LEG_NAMES)), LEG_NAMES)
    ax.set_ylim(-0.6, len(LEG_NAMES) - 0.4)
    ax.invert_yaxis()
    ax.set_xlim(t0, t1)
    ax.set_xlabel('time, s (bars: leg in swing; red: two legs in swing)')
    ax.set_title(f'{title}: void density {float(row["void_density"]):.0%}, '
                 f'{float(row["velocity"]):.2f} m/s, trial {row["trial"]} (seed {row["seed"]},'
                 f' {row["reason"]})', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def analyse(folder: Path, name: str | None = None,
            rows: list[dict[str, str]] | None = None) -> tuple[GaitPattern, Path | None]:
    """Pooled figures of a result folder (rows: its read_rows(), when already read), and its
    two_in_swing.png when it has an overlap (a stale figure is removed when it has none)."""
    folder = Path(folder)
    rows = read_rows(folder) if rows is None else rows
    pattern = folder_pattern(rows)
    fig = folder / 'two_in_swing.png'
    found = first_overlap(rows)
    if found is None:
        fig.unlink(missing_ok=True)
        return pattern, None
    plot_overlap(found[0], found[1], name or folder.name, fig)
    return pattern, fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('folders', nargs='+', help='evaluate.py result folders')
    args = p.parse_args(argv)
    named: list[tuple[str, GaitPattern]] = []
    for folder in args.folders:
        try:
            pattern, fig = analyse(Path(folder))
        except (OSError, ValueError, KeyError) as exc:
            print(f'gait_pattern: {folder}: {exc}', file=sys.stderr)
            return 2
        named.append((Path(folder).name, pattern))
        if fig is not None:
            print(f'wrote {fig}')
    print(table(named))
    return 0


__all__ = ['GaitPattern', 'analyse', 'episode_pattern', 'folder_pattern', 'parse_swings',
           'table']

if __name__ == '__main__':
    sys.exit(main())
