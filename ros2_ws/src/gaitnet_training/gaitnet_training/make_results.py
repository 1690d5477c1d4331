"""Regenerate docs/RESULTS.md from the evaluation result folders results/*/summary.json.

    python training/make_results.py            # after any training/evaluate.py run

RESULTS.md is generated: edit its prose in templates/results.md (one section per part of
the page, filled in here) and its tables here, not the file. It states for each run the grid
actually evaluated (and plainly when it is less than the thesis protocol), the exact
commands that produced it, the hardware and the wall time.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import os
from pathlib import Path
import re
import sys
import time
from typing import Any

from gaitnet_training import gait_pattern
from gaitnet_training.compare import (
    THESIS_GRID,
    figure,
    is_reduced,
    load_summary,
    protocol_name,
    run_label,
    table,
)
from gaitnet_training.failure_census import CLASSES as CENSUS_CLASSES
from gaitnet_training.paths import REPO
from gaitnet_training.results_io import (
    SUPERSEDED,
    cell_name,
    discordant,
    is_legacy,
    mcnemar_p,
    paired_rows,
    provenance_problem,
    superseded,
)

ROOT = REPO


TEMPLATE = Path(__file__).with_name('templates') / 'results.md'
SECTION = re.compile(r'^<!-- section (\w+) -->$')


@functools.cache
def template_sections(path: Path = TEMPLATE) -> dict[str, str]:
    """The sections of the results template: name -> its text (the lines after its
    `<!-- section NAME -->` line, up to the next such line)."""
    sections: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in path.read_text().split('\n')[:-1]:  # the file ends with a newline
        m = SECTION.match(line)
        if m:
            current = sections.setdefault(m.group(1), [])
        elif current is not None:
            current.append(line)
    return {name: '\n'.join(lines) for name, lines in sections.items()}


def prose(name: str, **values: Any) -> list[str]:
    """Section `name` of the template with its {values} filled in, as lines."""
    return template_sections()[name].format(**values).split('\n')


def cell_table(s: dict[str, Any]) -> str:
    """Survival per cell: rows velocity, columns void density."""
    densities, velocities = s['densities'], s['velocities']
    lines = ['| v (m/s) \\ void density | ' + ' | '.join(f'{100 * d:.0f}%' for d in densities)
             + ' |', '|' + '---|' * (len(densities) + 1)]
    for v in velocities:
        cells = []
        for d in densities:
            c = s['cells'].get(cell_name(d, v))
            cells.append('n/a' if c is None else
                         f'{100 * c["survival"]:.0f}% ({c["episodes"]})')
        lines.append(f'| {v:.2f} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def protocol_line(s: dict[str, Any]) -> str:
    done = (f'{s["cells_done"]} of {s["cells_expected"]} cells, {s["trials"]} trial(s) per '
            f'cell, {s["duration"]:g} s episodes, {s["episodes"]} episodes; {run_label(s)}')
    if not is_reduced(s):
        if protocol_name(s) == 'thesis':
            return f'Full thesis protocol: {done}.'
        return (f'Full thesis grid, not the terminations and reset of the thesis '
                f'(gaitnet_sim.protocol): {done}.')
    parts = []
    if s['cells_done'] < THESIS_GRID['cells']:
        parts.append(f'{s["cells_done"]} cells instead of {THESIS_GRID["cells"]}')
    if s['trials'] < THESIS_GRID['trials']:
        parts.append(f'{s["trials"]} trial(s) per cell instead of {THESIS_GRID["trials"]}')
    if s['duration'] < THESIS_GRID['duration']:
        parts.append(f'{s["duration"]:g} s episodes instead of {THESIS_GRID["duration"]:g} s')
    if not s['complete']:
        parts.append('the requested grid is not finished')
    coarse = ('each cell is a single pass/fail episode' if s['trials'] == 1 else
              f'the survival of a cell moves in steps of {100 / s["trials"]:.0f}%')
    return (f'**Reduced protocol** ({"; ".join(parts)}): {done}. With so few trials '
            f'{coarse}; the grid mean compares with the thesis results only as a '
            f'rough indication.')


def _mixed_commits(s: dict[str, Any]) -> list[str]:
    """A warning when the episodes of a folder were run by different commits."""
    commits = [r['commit'] for r in s['runs'] if r['episodes_run'] > 0]
    if len(set(commits)) <= 1:
        return []
    return [f'**Caution:** the episodes of this folder were run by {len(set(commits))} '
            f'different commits ({", ".join(dict.fromkeys(commits))}); code or checkpoints '
            f'that changed between them (controller, planner, cost-map model) make later '
            f'trials not strictly comparable with earlier ones.', '']


PLATFORM_EXIT_M = 0.5  # the robot starts 0.5 m before the end of the 1 m solid platform


def _legacy_note(folder: Path) -> list[str]:
    if not is_legacy(folder / 'results.csv'):
        return []
    return ['Provenance: legacy. The rows of this folder were written before each row carried '
            'its commit and config, so they cannot be checked against the commands below.', '']


def superseded_lines(root: Path) -> list[str]:
    """The folders left out of every table, and why."""
    found = sorted(f for f in root.glob('*/') if superseded(f))
    if not found:
        return []
    return ['## Superseded folders', '',
            'Left out of every table above and below:', '',
            *(f'- `{f.name}/`: {superseded(f)}' for f in found), '']


def walking(rows: list[dict[str, str]]) -> tuple[int, int, int, float]:
    """(episodes, survived, survived after leaving the start platform, mean distance of the
    survivors): survival alone rewards a policy that stands still on the solid platform."""
    alive = [float(r['distance']) for r in rows if r['survived'] in ('True', 'true', '1')]
    off = sum(d > PLATFORM_EXIT_M for d in alive)
    return len(rows), len(alive), off, (sum(alive) / len(alive)) if alive else math.nan


def walking_table(rows: list[list[dict[str, str]]], summaries: list[dict[str, Any]]) -> str:
    out = ['| policy | episodes | survived | survived and left the start platform '
           f'(> {PLATFORM_EXIT_M} m) | mean distance of survivors |', '|---|---|---|---|---|']
    for mine, s in zip(rows, summaries):
        n, alive, off, dist = walking(mine)
        out.append(f'| {s["policy"]} | {n} | {100 * alive / max(n, 1):.1f}% | '
                   f'{100 * off / max(n, 1):.1f}% | {dist:.2f} m |')
    return '\n'.join(out)


def checkpoint_lines(s: dict[str, Any]) -> list[str]:
    """What the evaluated checkpoints are: sha256 and the first sentence of each card's data."""
    digests = (s.get('config') or {}).get('checkpoints') or {}
    if not digests:
        return []
    from gaitnet_planner.checkpoints import checkpoint_meta, find_model

    out = ['Checkpoints:', '']
    for role, digest in digests.items():
        found = find_model(digest)
        if found is None:
            out.append(f'- {role}: sha256 {digest} (no longer in models/)')
            continue
        data = str(checkpoint_meta(found).get('data', '')).split('. ')[0]
        out.append(f'- {role}: `models/{found.name}` (sha256 {digest}): {data}.')
    return out + ['']


def via_ros_lines(root: Path) -> list[str]:
    """The `evaluate.py --via-ros` checks: graph episodes vs the same in-process episodes."""
    found = sorted(root.glob('*/via_ros.json'))
    if not found:
        return []
    out = [*prose('via_ros'),
           '| folder | policy | cell | trial | graph: survived, reason, distance, steps | '
           'in-process | agree | graph real-time factor |', '|---|---|---|---|---|---|---|---|']
    for path in found:
        s = json.loads(path.read_text())
        with (path.parent / 'via_ros.csv').open(newline='') as f:
            for r in csv.DictReader(f):
                out.append(
                    f'| `{path.parent.name}` | {s["policy"]} | {r["cell"]} | {r["trial"]} | '
                    f'{r["ros_survived"]}, {r["ros_reason"]}, {float(r["ros_distance"]):.3f} m,'
                    f' {r["ros_steps"]} | {r["inproc_survived"]}, {r["inproc_reason"]}, '
                    f'{float(r["inproc_distance"]):.3f} m, {r["inproc_steps"]} | '
                    f'{"yes" if r["agree"] == "1" else "NO"} | {r["ros_real_time_factor"]} |')
        out += ['', f'`{path.parent.name}`: {s["agree"]}/{s["episodes"]} agree ({s["rule"]}); '
                f'{s["ros_wall_s"]:.0f} s of graph wall time.', '']
    return out


def gait_lines(folders: list[Path], rows: list[list[dict[str, str]]],
               summaries: list[dict[str, Any]], doc_dir: Path) -> list[str]:
    """How acyclic each policy steps (training/gait_pattern.py), with the schedule around
    the first moment of two legs in swing."""
    named, figures = [], []
    for folder, mine, s in zip(folders, rows, summaries):
        pattern, fig = gait_pattern.analyse(folder, s['policy'], mine)
        named.append((s['policy'], pattern))
        if fig is not None:
            figures.append((s['policy'], os.path.relpath(fig, doc_dir)))
    out = prose('gait', table=gait_pattern.table(named))
    for policy, rel in figures:
        out += [f'![{policy}: swing schedule around the first two-legs-in-swing moment]({rel})',
                '']
    return out


KEY_CELLS = ((0.1, 0.1), (0.1, 0.15), (0.2, 0.1), (0.2, 0.15))  # issue: GaitNet vs baseline
KEY_PREFIX = 'key_cells_'  # result folders with more trials on KEY_CELLS only


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of k successes in n trials."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def run_commits(folder: Path) -> set[str]:
    """The commits of a folder's runs that added episodes (summary.json)."""
    path = folder / 'summary.json'
    if not path.is_file():
        return set()
    return {r['commit'] for r in json.loads(path.read_text()).get('runs', [])
            if r.get('episodes_run', 0) > 0}


def with_key_trials(root: Path, folder: Path, grid_rows: list[dict[str, str]]
                    ) -> tuple[list[dict[str, str]], str]:
    """A grid folder's episodes plus the trials its key_cells_<name> folder adds (the union
    by (cell, trial)), and a note instead when that folder is another run."""
    mine = list(grid_rows)
    key = root / f'{KEY_PREFIX}{folder.name}'
    if not (key / 'results.csv').is_file() or superseded(key):
        return mine, ''
    same = ((key / 'config.json').is_file() and json.loads(
        (key / 'config.json').read_text()) == json.loads((folder / 'config.json').read_text()))
    if not same:
        return mine, (f'`{key.name}/` is left out: its config.json differs from '
                      f"`{folder.name}/`'s (another policy, checkpoint or seed).")
    if run_commits(key) != run_commits(folder) and not (
            is_legacy(key / 'results.csv') and is_legacy(folder / 'results.csv')):
        return mine, (f'`{key.name}/` is left out: run by other commits than '
                      f'`{folder.name}/` ({", ".join(sorted(run_commits(key)))} against '
                      f'{", ".join(sorted(run_commits(folder)))}).')
    seen = {(r['cell'], r['trial']) for r in mine}
    return mine + [r for r in gait_pattern.read_rows(key)
                   if (r['cell'], r['trial']) not in seen], ''


def key_cell_table(cols: list[tuple[str, list[dict[str, str]]]],
                   interval: bool = True) -> list[str]:
    """Survival per key cell (rows) and policy (columns), optionally with the Wilson
    interval."""
    head = ['void density, v (m/s)'] + [name for name, _ in cols]
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for d, v in KEY_CELLS:
        cell = cell_name(d, v)
        line = [f'{100 * d:.0f}%, {v:.2f}']
        for _, policy_rows in cols:
            here = [r for r in policy_rows if r['cell'] == cell]
            k, n = sum(r['survived'] == '1' for r in here), len(here)
            text = 'n/a' if n == 0 else f'{k}/{n} = {100 * k / n:.0f}%'
            if n and interval:
                lo, hi = wilson(k, n)
                text += f' [{100 * lo:.0f}, {100 * hi:.0f}]'
            line.append(text)
        out.append('| ' + ' | '.join(line) + ' |')
    return out + ['']


def key_cell_lines(root: Path, folders: list[Path],
                   rows: list[list[dict[str, str]]]) -> list[str]:
    """GaitNet vs the single-leg baseline on the cells the thesis compares them on, with
    every trial run (a key_cells_<policy> folder, where there is one, holds more trials
    than the full grid's)."""
    pols: list[tuple[str, list[dict[str, str]]]] = []
    notes = []
    for folder, grid_rows in zip(folders, rows):
        mine, note = with_key_trials(root, folder, grid_rows)
        notes += [note] if note else []
        pols.append((folder.name, mine))
    for key in sorted(root.glob(f'{KEY_PREFIX}*/results.csv')):
        grid = root / key.parent.name[len(KEY_PREFIX):]
        if superseded(grid) and not superseded(key.parent):
            pols.append((grid.name, gait_pattern.read_rows(key.parent)))
            notes.append(f'`{grid.name}`: the trials of `{key.parent.name}/` alone (its grid '
                         'folder is superseded).')
    if not pols:
        return []
    out = [*prose('key_cells', key_prefix=KEY_PREFIX), *key_cell_table(pols)]
    by_name = dict(pols)
    for a, b in PAIRS:
        if a in by_name and b in by_name:
            out += paired_lines(by_name[a], by_name[b], a, b)
    if notes:
        out += [*notes, '']
    return out


# Policies on the shipped controller (stance hold), compared episode by episode (policy,
# reference): on the key cells, and per void density over every cell two grids share.
HOLD_PAIRS = (('gaitnet_dagger_hold_overlap', 'single_leg_hold'),
              ('gaitnet_dagger_hold_overlap', 'gaitnet_dagger_hold'),
              ('gaitnet_dagger_ppo_hold_overlap', 'gaitnet_dagger_hold_overlap'),
              ('gaitnet_dagger_ppo_hold_overlap', 'single_leg_hold'),
              ('gaitnet_strip_ppo_hold_overlap', 'gaitnet_dagger_hold_overlap'),
              ('gaitnet_strip_ppo_hold_overlap', 'single_leg_hold'),
              ('gaitnet_dagger_hold', 'single_leg_hold'),
              ('gaitnet_dagger_hold', 'gaitnet_acyclic_hold'),
              ('gaitnet_acyclic_hold', 'single_leg_hold'))
# Key cells: those, then the older runs without the stance hold.
PAIRS = HOLD_PAIRS + (('gaitnet_acyclic', 'single_leg'), ('gaitnet_acyclic', 'gaitnet'),
                      ('gaitnet', 'single_leg'), ('gaitnet_ppo', 'single_leg'),
                      ('gaitnet_ppo', 'gaitnet'))


def paired_lines(a: list[dict[str, str]], b: list[dict[str, str]], name_a: str = 'GaitNet',
                 name_b: str = 'the baseline') -> list[str]:
    """Two policies on the same seeds: the episodes only one of them survived."""
    both = paired_rows(a, b)
    out = [*prose('paired', name_a=name_a, name_b=name_b),
           f'| void density, v (m/s) | paired episodes | only {name_a} survived | only '
           f'{name_b} survived | p |', '|---|---|---|---|---|']
    for d, v in KEY_CELLS:
        cell = cell_name(d, v)
        n, only_a, only_b = discordant(p for p in both if p[0]['cell'] == cell)
        out.append(f'| {100 * d:.0f}%, {v:.2f} | {n} | {only_a} | {only_b} | '
                   f'{mcnemar_p(only_a, only_b):.3g} |')
    return out + ['']


# Grids compared per void density over the cells both ran (a run of part of the grid, such
# as the 30-40 % void rows, pairs on those).
GRID_PAIRS = HOLD_PAIRS


def grid_pair_lines(folders: list[Path], rows: list[list[dict[str, str]]]) -> list[str]:
    """GRID_PAIRS of finished runs, paired by seed over the cells both ran, one row per
    density."""
    by_name = {f.name: r for f, r in zip(folders, rows)}
    pairs = [(a, b) for a, b in GRID_PAIRS if a in by_name and b in by_name]
    if not pairs:
        return []
    out = prose('grid_pairs')
    for a, b in pairs:
        per: dict[str, list[int]] = {}
        for r, mine, ref in paired_rows(by_name[a], by_name[b]):
            n = per.setdefault(r['void_density'], [0, 0, 0, 0])
            n[0] += 1
            n[1] += mine
            n[2] += mine and not ref
            n[3] += ref and not mine
        out += [f'{a} vs {b}:', '', f'| void density | paired episodes | {a} survived | only '
                f'{a} survived | only {b} survived | p |', '|---|---|---|---|---|---|']
        total = [0, 0, 0, 0]
        for density in sorted(per, key=float):
            n = per[density]
            total = [t + x for t, x in zip(total, n)]
            out.append(f'| {float(density):.0%} | {n[0]} | {n[1]} | {n[2]} | {n[3]} | '
                       f'{mcnemar_p(n[2], n[3]):.3g} |')
        out += [f'| all | {total[0]} | {total[1]} | {total[2]} | {total[3]} | '
                f'{mcnemar_p(total[2], total[3]):.3g} |', '']
    return out


def section(folder: Path, s: dict[str, Any], doc_dir: Path) -> str:
    rel = folder.relative_to(ROOT) if folder.is_relative_to(ROOT) else folder
    cells = list(s['cells'].values())
    episode_wall = sum(c['episode_wall_s'] for c in cells)
    sim_time = sum(c['sim_s_per_wall_s'] * c['episode_wall_s'] for c in cells)
    reasons = ', '.join(f'{k} {v}' for k, v in sorted(s['reasons'].items(),
                                                      key=lambda kv: -kv[1]))
    hw = s['hardware']
    out = [f'## {s["policy"]}  (`{rel}/`)', '',
           protocol_line(s), '',
           f'Mean survival over the cells run: **{100 * s["survival_mean"]:.1f}%**. '
           f'Success rule: {s["success_rule"]}.', '',
           *checkpoint_lines(s),
           cell_table(s),
           f'Episode endings: {reasons}.', '',
           f'Cost: {episode_wall:.0f} s of episode wall time for {sim_time:.0f} s of sim '
           f'time ({sim_time / max(episode_wall, 1e-9):.2f} sim s per wall s per process, '
           f'1 kHz physics with the MPC and the 25 Hz planner in the loop); '
           f'{s["wall_s_total"]:.0f} s wall in total over {len(s["runs"])} invocation(s).',
           '',
           f'Hardware: {hw["cpu"]}, {hw["cpus_visible"]} CPU(s) visible (shared with other '
           f'jobs while it ran), Python {hw["python"]}, {hw["platform"]}.', '',
           *_mixed_commits(s),
           *_legacy_note(folder),
           'Commands (in order; each resumes the same folder):', '', '```']
    for run in s['runs']:
        out.append(f'{run["command"]}   # {run["episodes_run"]} episodes, '
                   f'{run["workers"]} worker(s), {run["wall_s"]:.0f} s, commit {run["commit"]}, '
                   f'{run["finished"]}'
                   + (f', stopped early: {run["stopped"]}' if run.get('stopped') else ''))
    out += ['```', '']
    for name, caption in (('survival.png', 'survival heatmap (Figs 4.10/4.11 style)'),
                          ('schedule.png', 'swing schedule of one episode (Fig 4.3 style)'),
                          ('swing_durations.png', 'swing durations (Fig 4.8 style)')):
        if (folder / name).is_file():
            link = os.path.relpath(folder / name, doc_dir)
            out.append(f'![{s["policy"]}: {caption}]({link})')
            out.append('')
    return '\n'.join(out)


def key_runs(root: Path, keep: Any) -> list[tuple[Path, dict[str, Any]]]:
    """The key_cells_* folders with results whose config.json policy entry passes keep()."""
    runs = []
    for cfg_path in sorted(root.glob(f'{KEY_PREFIX}*/config.json')):
        if superseded(cfg_path.parent) or is_extended(cfg_path.parent):
            continue
        policy = json.loads(cfg_path.read_text())['policy']
        if keep(policy) and (cfg_path.parent / 'results.csv').is_file():
            runs.append((cfg_path.parent, policy))
    return runs


SETTINGS = ('support_margin', 'contact_loss', 'overlap_min_speed')  # config.json policy keys


def only_setting(policy: dict[str, Any], setting: str | None) -> bool:
    """Whether of the SETTINGS a run's policy entry has `setting` on and the others off
    (None: all off)."""
    return all((policy.get(k) is not None) == (k == setting) for k in SETTINGS)


def run_columns(root: Path, runs: list[tuple[Path, dict[str, Any]]],
                kinds: set[str]) -> list[tuple[str, list[dict[str, str]]]]:
    """Key-cell table columns: each run's episodes, then each policy kind's grid folder
    with the trials its key-cell folder adds (the same policy as it ran before)."""
    cols = [(policy['name'], gait_pattern.read_rows(folder)) for folder, policy in runs]
    for kind in sorted(kinds):
        grid = root / kind
        grid_rows = gait_pattern.read_rows(grid) if (grid / 'results.csv').is_file() else []
        rows = with_key_trials(root, grid, grid_rows)[0]
        if rows:  # a policy that never ran without the run's setting gets no column
            cols.append((kind, rows))
    return cols


def support_lines(root: Path) -> list[str]:
    """Key-cell runs with the planner's support filter on, against the same policy without
    it and against the single-leg baseline, paired by seed."""
    runs = key_runs(root, lambda policy: policy.get('support_margin') is not None)
    if not runs:
        return []
    out = prose('support')
    cols = run_columns(root, runs, {policy['kind'] for _, policy in runs} | {'single_leg'})
    out += key_cell_table(cols, interval=False)
    by_name = dict(cols)
    for folder, policy in runs:
        mine = by_name[policy['name']]
        out += paired_lines(mine, by_name[policy['kind']], policy['name'], policy['kind'])
        if policy['kind'] != 'single_leg':
            out += paired_lines(mine, by_name['single_leg'], policy['name'], 'single_leg')
    return out


def hold_lines(root: Path) -> list[str]:
    """Key-cell runs with the controller's stance hold on, against the same policies without
    it and against each other (the same controller), paired by seed."""
    runs = key_runs(root, lambda policy: policy.get('stance_hold') is not None
                    and only_setting(policy, None))
    if not runs:
        return []
    gains = sorted({tuple(policy['stance_hold']) for _, policy in runs})
    out = prose('hold', gains=', '.join(f'{kp:g} N/m, {kd:g} N s/m' for kp, kd in gains))
    cols = run_columns(root, runs, {policy['kind'] for _, policy in runs})
    out += key_cell_table(cols, interval=True)
    by_name = dict(cols)
    for _, policy in runs:
        if policy['kind'] in by_name:  # the same policy without the hold, where it ran
            out += paired_lines(by_name[policy['name']], by_name[policy['kind']],
                                policy['name'], policy['kind'])
    baselines = [p for _, p in runs if p['kind'] == 'single_leg']
    for _, policy in runs:
        for base in baselines:
            if policy['kind'] != 'single_leg' and policy['stance_hold'] == base['stance_hold']:
                out += paired_lines(by_name[policy['name']], by_name[base['name']],
                                    policy['name'], base['name'])
    return out


def contact_loss_lines(root: Path) -> list[str]:
    """Key-cell runs with the controller's contact-loss rule on, against the same policy and
    hold without it and against the single-leg baseline on the same controller."""
    def same_hold(p: dict[str, Any], q: dict[str, Any]) -> bool:
        return p['kind'] == q['kind'] and p.get('stance_hold') == q.get('stance_hold')

    plain = key_runs(root, lambda p: only_setting(p, None) or only_setting(p, 'contact_loss'))
    runs = [(f, p) for f, p in plain if p.get('contact_loss') is not None]
    if not runs:
        return []
    times = sorted({p['contact_loss'] for _, p in runs})
    out = prose('contact_loss', times=', '.join(f'{t * 1000:g} ms' for t in times))
    before = [(f, p) for f, p in plain if p.get('contact_loss') is None
              and p.get('stance_hold') is not None and any(same_hold(p, q) for _, q in runs)]
    cols = run_columns(root, runs + before, set())
    out += key_cell_table(cols, interval=True)
    by_name = dict(cols)
    for _, policy in runs:
        for _, old in before:
            if same_hold(old, policy):
                out += paired_lines(by_name[policy['name']], by_name[old['name']],
                                    policy['name'], old['name'])
    for _, policy in runs:  # GaitNet vs the baseline on the same controller
        for _, base in runs:
            if (policy['kind'] != 'single_leg' and base['kind'] == 'single_leg'
                    and policy.get('stance_hold') == base.get('stance_hold')
                    and policy['contact_loss'] == base['contact_loss']):
                out += paired_lines(by_name[policy['name']], by_name[base['name']],
                                    policy['name'], base['name'])
    return out


def overlap_lines(root: Path) -> list[str]:
    """Key-cell runs with the planner's overlap rule on, against the same policy on the same
    controller without it and against the single-leg baseline there, paired by seed."""
    every = key_runs(root, lambda p: True)

    def plain(kind: str, hold: Any) -> list[str]:
        """The runs of `kind` with no setting on and this stance hold."""
        return [q['name'] for _, q in every if q['kind'] == kind and only_setting(q, None)
                and q.get('stance_hold') == hold]

    # Only policies that also ran without the rule: the table is the rule's effect.
    runs = [(f, p) for f, p in every if only_setting(p, 'overlap_min_speed')
            and plain(p['kind'], p.get('stance_hold'))]
    if not runs:
        return []
    speeds = sorted({p['overlap_min_speed'] for _, p in runs})
    out = prose('overlap', speeds=', '.join(f'{v:g} m/s' for v in speeds))

    # Each run against the same policy, then the baseline, on the same controller.
    pairs = [(p['name'], plain(p['kind'], p.get('stance_hold'))
              + plain('single_leg', p.get('stance_hold'))) for _, p in runs]
    wanted = {name for _, names in pairs for name in names}
    cols = [(p['name'], gait_pattern.read_rows(f)) for f, p in runs]
    cols += [(q['name'], gait_pattern.read_rows(f)) for f, q in every if q['name'] in wanted]
    out += key_cell_table(cols, interval=True)
    by_name = dict(cols)
    for name, others in pairs:
        for other in others:
            out += paired_lines(by_name[name], by_name[other], name, other)
    return out


# The hard block of the thesis grid, reported on its own (#25): 0.15-0.2 m/s x 25-40 % voids.
HARD_VELOCITIES = (0.15, 0.2)
HARD_DENSITIES = (0.25, 0.4)


def in_hard_block(row: dict[str, str]) -> bool:
    v, d = float(row['velocity']), float(row['void_density'])
    return (HARD_VELOCITIES[0] - 1e-9 <= v <= HARD_VELOCITIES[1] + 1e-9
            and HARD_DENSITIES[0] - 1e-9 <= d <= HARD_DENSITIES[1] + 1e-9)


def protocol_runs(root: Path, name: str, seeds: tuple[str, ...] = ('heldout',)
                  ) -> list[tuple[Path, dict[str, Any], list[dict[str, str]]]]:
    """The folders of protocol `name`'s runs on the seed sets `seeds` (finished or not):
    (folder, config, rows), by folder name."""
    from gaitnet_training.evaluation.spec import SEED_SETS

    want = {SEED_SETS[k] for k in seeds}
    out = []
    for cfg_path in sorted(root.glob('*/config.json')):
        folder = cfg_path.parent
        if superseded(folder) or not (folder / 'results.csv').is_file():
            continue
        config = json.loads(cfg_path.read_text())
        if (config.get('protocol') or {}).get('name') == name and config.get('seed') in want:
            out.append((folder, config, gait_pattern.read_rows(folder)))
    return out


def is_extended(folder: Path) -> bool:
    """True for a folder of the extended protocol: reported apart from thesis-grid rows."""
    path = folder / 'config.json'
    return path.is_file() and (json.loads(path.read_text()).get('protocol') or {}).get(
        'name') == 'extended'


def _survival_cell(rows: list[dict[str, str]]) -> str:
    k = sum(r['survived'] == '1' for r in rows)
    if not rows:
        return 'n/a'
    lo, hi = wilson(k, len(rows))
    return f'{k}/{len(rows)} ({100 * k / len(rows):.1f}%, {100 * lo:.0f}-{100 * hi:.0f}%)'


def heldout_lines(root: Path) -> list[str]:
    """Thesis-protocol runs on the held-out seeds: survival over the grid and over the hard
    block, and every pair of them paired by seed (all episodes both ran, and the hard
    block's)."""
    runs = protocol_runs(root, 'thesis')
    if not runs:
        return []
    return [*prose('heldout', hard=f'{HARD_VELOCITIES[0]:g}-{HARD_VELOCITIES[1]:g} m/s x '
                   f'{100 * HARD_DENSITIES[0]:.0f}-{100 * HARD_DENSITIES[1]:.0f} % voids'),
            *survival_pair_lines(runs, in_hard_block, 'hard block')]


def extended_lines(root: Path) -> list[str]:
    """Extended-protocol runs: the tuning runs that chose the block, then the held-out runs
    with their pairs; never in a table with thesis-grid rows."""
    from gaitnet_training.evaluation.spec import EXTENDED_DENSITIES, EXTENDED_VELOCITIES

    tuning = protocol_runs(root, 'extended', ('tuning',))
    runs = protocol_runs(root, 'extended')
    if not tuning and not runs:
        return []
    block = (f'{100 * EXTENDED_DENSITIES[0]:.0f}-{100 * EXTENDED_DENSITIES[-1]:.0f} % voids x '
             f'{EXTENDED_VELOCITIES[0]:g}-{EXTENDED_VELOCITIES[-1]:g} m/s')
    out = prose('extended', block=block)
    if tuning:
        out += ['Tuning seeds (where the block was chosen), survival per cell:', '']
        for folder, _, rows in tuning:
            out += [f'`{folder.name}/`:', '', _cell_survival_table(rows), '']
    if runs:
        out += ['Held-out seeds:', '']
        out += survival_pair_lines(runs, in_extended_block, 'default block')
    return out


def in_extended_block(row: dict[str, str]) -> bool:
    from gaitnet_training.evaluation.spec import EXTENDED_DENSITIES, EXTENDED_VELOCITIES

    v, d = float(row['velocity']), float(row['void_density'])
    return (any(abs(v - x) < 1e-6 for x in EXTENDED_VELOCITIES)
            and any(abs(d - x) < 1e-6 for x in EXTENDED_DENSITIES))


def _cell_survival_table(rows: list[dict[str, str]]) -> str:
    """Survived/run per cell: rows velocity, columns void density."""
    densities = sorted({float(r['void_density']) for r in rows})
    velocities = sorted({float(r['velocity']) for r in rows})
    lines = ['| v (m/s) \\ void density | ' + ' | '.join(f'{100 * d:.0f}%' for d in densities)
             + ' |', '|' + '---|' * (len(densities) + 1)]
    for v in velocities:
        cells = []
        for d in densities:
            mine = [r for r in rows if abs(float(r['velocity']) - v) < 1e-6
                    and abs(float(r['void_density']) - d) < 1e-6]
            k = sum(r['survived'] == '1' for r in mine)
            cells.append(f'{k}/{len(mine)}' if mine else 'n/a')
        lines.append(f'| {v:.2f} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + f'\n\nAll cells: {_survival_cell(rows)}.'


def survival_pair_lines(runs: list[tuple[Path, dict[str, Any], list[dict[str, str]]]],
                        in_block: Any, block: str) -> list[str]:
    """Survival of each run over its episodes and over a block of cells (in_block(row)), and
    every pair of runs paired by seed, with McNemar's exact p."""
    out = [f'| folder | policy | episodes run | survived, all (95% CI) | survived, {block} |',
           '|---|---|---|---|---|']
    for folder, config, rows in runs:
        summary = json.loads((folder / 'summary.json').read_text()) \
            if (folder / 'summary.json').is_file() else {}
        planned = (len(summary.get('densities', [])) * len(summary.get('velocities', []))
                   * int(summary.get('trials', 0)))
        of = f' of {planned}' if planned else ''
        out.append(f'| `{folder.name}/` | {summary.get("policy", config["policy"]["name"])} | '
                   f'{len(rows)}{of} | {_survival_cell(rows)} | '
                   f'{_survival_cell([r for r in rows if in_block(r)])} |')
    out += ['', '| pair (a vs b) | paired episodes | only a survived | only b survived | p | '
            f'{block}: paired | only a | only b | p |', '|---|---|---|---|---|---|---|---|---|']
    for i, (fa, _, ra) in enumerate(runs):
        for fb, _, rb in runs[i + 1:]:
            both = paired_rows(ra, rb)
            hard = [(r, x, y) for r, x, y in both if in_block(r)]
            cells = []
            for group in (both, hard):
                n, only_a, only_b = discordant(group)
                cells += [str(n), str(only_a), str(only_b), f'{mcnemar_p(only_a, only_b):.3g}']
            out.append(f'| `{fa.name}` vs `{fb.name}` | ' + ' | '.join(cells) + ' |')
    return out + ['']


def _median(sorted_values: list[float]) -> str:
    return f'{sorted_values[len(sorted_values) // 2]:.3f}' if sorted_values else 'n/a'


def census_lines(root: Path) -> list[str]:
    """What ended the failed episodes (training/failure_census.py), per result folder."""
    found = sorted(root.glob('*/failure_census.csv'))
    if not found:
        return []
    out = [*prose('census'),
           '| folder | failures | swing into void | landed at edge | slid into void | '
           'tipped over | unlocated | touchdown (m): median, min | slide (m): median |',
           '|---|---|---|---|---|---|---|---|---|']
    for path in found:
        with path.open() as f:
            rows = list(csv.DictReader(f))
        count = {c: sum(r['class'] == c for r in rows) for c in CENSUS_CLASSES}
        td = sorted(float(r['touchdown_void_dist']) for r in rows
                    if r['touchdown_void_dist'] not in ('', 'inf'))
        sl = sorted(float(r['slide']) for r in rows if r['slide'])
        out.append(f'| `{path.parent.name}/` | {len(rows)} | ' +
                   ' | '.join(str(count[c]) for c in count) +
                   f' | {_median(td)}, {td[0] if td else math.nan:.3f} | {_median(sl)} |')
    return out + ['']


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--results', default=str(ROOT / 'results'), help='result folders root')
    p.add_argument('--out', default=str(ROOT / 'docs' / 'RESULTS.md'))
    args = p.parse_args(argv)
    root = Path(args.results)
    # One command at one commit per folder: a folder with a row of another run is refused
    # (nothing is written); superseded folders are left out, legacy ones labelled.
    problems = [why for f in sorted(root.glob('*/results.csv'))
                if not superseded(f.parent) and (why := provenance_problem(f.parent))]
    if problems:
        for why in problems:
            print(f'make_results.py: error: {why}', file=sys.stderr)
        print(f'make_results.py: {args.out} not written: re-run those folders, or mark one '
              f'superseded (a {SUPERSEDED} file saying why)', file=sys.stderr)
        return 1
    every = sorted(f.parent for f in root.glob('*/summary.json')
                   if not f.parent.name.startswith(KEY_PREFIX) and not superseded(f.parent)
                   and not is_extended(f.parent))
    every_summary = [load_summary(f) for f in every]
    every_rows = [gait_pattern.read_rows(f) for f in every]  # read once, for every table
    # An unfinished grid (a run stopped before its last episode) is left out of the grid
    # tables; its key-cell episodes still count in the key-cell tables.
    done = [(f, s, r) for f, s, r in zip(every, every_summary, every_rows) if s['complete']]
    folders, summaries, rows = ([x[i] for x in done] for i in range(3))
    unfinished = [(f, s) for f, s in zip(every, every_summary) if not s['complete']]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = prose('header', generated=time.strftime('%Y-%m-%d %H:%M %Z'))
    if not summaries:
        lines += prose('no_results')
        lines += heldout_lines(root)
        lines += extended_lines(root)
        lines += via_ros_lines(root)
        lines += superseded_lines(root)
    else:
        fig_path = root / 'comparison.png'
        figure(summaries, fig_path)
        lines += prose('comparison', table=table(summaries),
                       walking=walking_table(rows, summaries),
                       figure=os.path.relpath(fig_path, out.parent))
        if unfinished:
            lines += prose('unfinished', folders='; '.join(
                f'`{f.name}/` ({s["episodes"]} of {s["cells_expected"] * s["trials"]} episodes)'
                for f, s in unfinished))
        lines += heldout_lines(root)
        lines += extended_lines(root)
        lines += key_cell_lines(root, every, every_rows)
        lines += grid_pair_lines(folders, rows)
        lines += census_lines(root)
        lines += support_lines(root)
        lines += hold_lines(root)
        lines += contact_loss_lines(root)
        lines += overlap_lines(root)
        lines += gait_lines(folders, rows, summaries, out.parent)
        lines += via_ros_lines(root)
        lines += superseded_lines(root)
        for folder, s in zip(folders, summaries):
            lines.append(section(folder, s, out.parent))
    out.write_text('\n'.join(lines).rstrip() + '\n')
    print(f'wrote {out} ({len(summaries)} result folder(s))')
    return 0 if not any(math.isnan(s['survival_mean']) for s in summaries) else 1


if __name__ == '__main__':
    sys.exit(main())
