"""Why do the failed episodes of an evaluation fail? Re-run each one traced and classify it.

    python training/failure_census.py results/gaitnet --cells 0.1,0.1 0.1,0.15 0.2,0.1 0.2,0.15

Reads DIR/results.csv and DIR/config.json (written by evaluate.py), re-runs every failed
episode of the chosen cells (all cells by default) with the same policy and seed, checks that
it ends the same way, and puts it in one class:

- swing_into_void: a foot in the void at the end was in swing (it stepped or dipped in);
- landed_at_edge: the foot in the void had touched down within EDGE_M of a void, then slid in;
- slid_into_void: the foot touched down farther than EDGE_M from any void, then slid in
  (the body tipping or the foot slipping);
- tipped_over: bad orientation or a low base, no foot in the void;
- void_unlocated: the sim ended it with foot_in_void, but no foot centre is over a void cell
  in the traced end state (a foot sphere at an edge, below the surface but not over the
  hole): neither a swing nor a slide can be told apart.

It also flags `unloaded`: in the last UNLOAD_WINDOW_S before the end, a leg that was not in
swing lost contact for >= 2 planner ticks (a stance foot left the ground: the support polygon
shrank). Stance feet do that in surviving episodes too (tens of times per 20 s here), so it
is a description, not a cause. `slide` is how far (m, in xy) the foot in the void moved from
its touchdown to the end. Writes DIR/failure_census.csv and prints the counts.
"""

from __future__ import annotations

import argparse
from collections import Counter
import csv
import json
from pathlib import Path
import sys

import numpy as np

from gaitnet_training.evaluation.spec import PolicySpec
from gaitnet_training.trace_episode import Tick, run_traced

EDGE_M = 0.01  # a touchdown closer than this to a void counts as an edge landing
UNLOAD_WINDOW_S = 1.5  # s before the end searched for an unloaded stance foot
CLASSES = ('swing_into_void', 'landed_at_edge', 'slid_into_void', 'tipped_over',
           'void_unlocated')
FIELDS = ('cell', 'void_density', 'velocity', 'trial', 'seed', 'reason', 'time', 'class',
          'leg', 'touchdown_void_dist', 'slide', 'unloaded')


def classify(ticks: list[Tick], end: Tick, reason: str) -> dict[str, object]:
    """The class of one failed episode from its planner-tick trace and final state."""
    out: dict[str, object] = {'leg': -1, 'touchdown_void_dist': '', 'slide': '',
                              'unloaded': False}
    recent = [k for k in ticks if k.t >= end.t - UNLOAD_WINDOW_S]
    for leg in range(4):
        lost = [not k.contact[leg] and not k.in_swing[leg] for k in recent]
        if any(a and b for a, b in zip(lost, lost[1:])):
            out['unloaded'] = True
    in_void = [leg for leg in range(4) if end.void_dist[leg] == 0.0]
    if reason != 'foot_in_void':
        out['class'] = 'tipped_over'
        return out
    if not in_void:
        out['class'] = 'void_unlocated'
        return out
    leg = in_void[0]
    for candidate in in_void:  # a stance foot in the void explains more than a swinging one
        if not end.in_swing[candidate]:
            leg = candidate
            break
    out['leg'] = leg
    if end.in_swing[leg]:
        out['class'] = 'swing_into_void'
        return out
    touchdown = None  # the first tick of the last stance of `leg`
    for k in reversed(ticks):
        if k.in_swing[leg]:
            break
        touchdown = k
    if touchdown is None:  # it touched down between the last planner tick and the end
        out['class'] = 'swing_into_void'
        return out
    d = touchdown.void_dist[leg]
    out['touchdown_void_dist'] = f'{d:.4f}' if d != float('inf') else 'inf'
    out['slide'] = f'{np.linalg.norm(end.feet[leg, :2] - touchdown.feet[leg, :2]):.4f}'
    out['class'] = 'landed_at_edge' if d < EDGE_M else 'slid_into_void'
    return out


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('dir', type=Path, help='an evaluate.py output folder')
    p.add_argument('--cells', nargs='*', default=[], metavar='D,V',
                   help='void density,velocity of the cells to re-run (default: all)')
    args = p.parse_args(argv)
    for name in ('results.csv', 'config.json'):
        if not (args.dir / name).is_file():
            p.error(f'{args.dir / name} does not exist: not an evaluate.py output folder')
    try:
        args.cells = {tuple(round(float(v), 4) for v in c.split(',')) for c in args.cells}
    except ValueError:
        p.error(f'--cells {args.cells}: each must be D,V (two numbers)')
    if any(len(c) != 2 for c in args.cells):
        p.error('--cells: each must be D,V (two numbers)')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    config = json.loads((args.dir / 'config.json').read_text())
    spec = PolicySpec.from_dict(config['policy'])
    with (args.dir / 'results.csv').open() as f:
        rows = [r for r in csv.DictReader(f) if r['survived'] == '0']
    if args.cells:
        rows = [r for r in rows if (round(float(r['void_density']), 4),
                                    round(float(r['velocity']), 4)) in args.cells]
    print(f'{spec.name}: {len(rows)} failed episodes to re-run', flush=True)
    out_rows = []
    for r in rows:
        ticks: list[Tick] = []
        result, end, seed = run_traced(spec, float(r['void_density']), float(r['velocity']),
                                       int(r['trial']), int(config['seed']),
                                       float(config['duration']), 0.0, ticks.append)
        if seed != int(r['seed']) or result.reason != r['reason'] \
                or abs(result.time - float(r['time'])) > 0.002:
            print(f'{r["cell"]} trial {r["trial"]}: the re-run ended {result.reason} at '
                  f'{result.time:.3f} s, results.csv says {r["reason"]} at {r["time"]} s: '
                  'not the same episode (another checkpoint or code?)', file=sys.stderr)
            return 1
        row = {k: r[k] for k in FIELDS if k in r} | classify(ticks, end, result.reason)
        out_rows.append(row)
        print(f'{r["cell"]} trial {r["trial"]:>2}: {result.reason} at {result.time:6.2f} s -> '
              f'{row["class"]} (touchdown {row["touchdown_void_dist"] or "-"} m from a void, '
              f'slide {row["slide"] or "-"} m){" unloaded" if row["unloaded"] else ""}',
              flush=True)
    with (args.dir / 'failure_census.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(out_rows)
    counts = Counter(str(r['class']) for r in out_rows)
    unloaded = Counter(str(r['class']) for r in out_rows if r['unloaded'])
    print(f'{len(out_rows)} failures: ' + ', '.join(
        f'{c} {counts[c]} ({unloaded[c]} unloaded)' for c in CLASSES))
    return 0


if __name__ == '__main__':
    sys.exit(main())
