"""The thesis' evaluation protocol (section 4.3), in-process: survival over a grid of void
density x commanded forward velocity on the strip terrain.

    python training/evaluate.py --policy scripted --trials 5 --out results/scripted
    python training/evaluate.py --policy single_leg --out results/single_leg   # thesis grid

Grid: void densities x velocities (default the protocol's: the thesis' 9 x 4), `--trials`
episodes of `--duration` s per cell. Success = the full duration without a failure termination
(thesis A.2: bad_orientation, root_height_below_minimum, foot_in_void). On the strip,
terrain_out_of_bounds (the base left the strip lengthwise before the duration) also counts
as a failure here, although the sim reports it as a time-out: leaving the test track is
not finishing the trial.

--protocol (gaitnet_sim.protocol) sets the termination thresholds and the reset
randomisation: 'thesis' by default (the thesis code's: 20 degrees of tilt, 0.15 m base
height, a foot centre below z = -0.05 m; base x, y within +-0.1 m of the spawn, joints at
0.45-0.55 of the stand, both drawn from the episode seed), 'project' for the earlier,
more lenient thresholds without randomisation that the folders from before it ran, and
'extended' for the thesis' terminations and reset on a harder block (spec.GRIDS: 45-50 %
voids at 0.2-0.25 m/s by default, up to 60 % voids), an extension reported apart from the
thesis rows. The protocol picks the default grid and is part of the run's config.json. The
strip is longer than its default 6 m where a cell's speed needs it (spec.strip_terrain).

Episode seeds come from (--seed, void density, velocity, trial), so a run is deterministic
and a larger grid or more trials keep the seeds of the episodes already run. --seed names
a set (evaluation.spec.SEED_SETS): 'heldout' (the default) for reported figures, 'tuning'
for choosing settings (the folders in results/ from before the sets: pass --seed tuning to
resume or extend them). Episodes are
appended to DIR/results.csv as they finish: a rerun with the same DIR skips them (resume).
Parallel over processes (--workers: a local process pool, or Ray actors with --backend ray,
on a local Ray instance or the cluster of --ray-address); in each, up to --batch episodes
run side by side on the batched rollout engine (gaitnet_training.rollout), one sim and
policy per robot and a fresh controller per batch, so the rows do not depend on --workers,
--batch or --backend. The driver writes every row. A batch's rows
are written when the whole batch ends: a stop (signal, --max-wall-minutes) loses the
episodes of the batches still running.
Ctrl-C or SIGTERM (`kill PID`, also for a `nohup ... &` background job) stops a run
cleanly: finished episodes are kept, the summary and plots are written, and the exit status
is 130 / 143; --max-wall-minutes stops it the same way with status 0.

Policies: the names of gaitnet_planner.registry (scripted: the scripted crawl, a
non-learning reference; single_leg; the GaitNet checkpoints; --help lists them), with
checkpoints from the planner's models/ directory or --costmap/--gaitnet paths, or a
checkpoint path (.pt: a cost-map checkpoint evaluates single_leg with it, a GaitNet
checkpoint evaluates GaitNet).

Outputs in DIR: results.csv (one row per episode), summary.json, survival.png (heatmap, as
thesis Figs 4.10/4.11), schedule.png (swing schedule of one episode of --schedule-cell, as
Fig 4.3) and swing_durations.png (swing-duration histogram of that cell, as Fig 4.8).

--via-ros runs the chosen episodes through the real ROS graph instead (gaitnet_training.via_ros:
sim, controller and planner node processes in lockstep) and each again in-process, and
writes DIR/via_ros.csv and via_ros.json with whether the two agree; exit 1 if any differ.
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

from gaitnet_common.constants import PLANNER_RATE_HZ
from gaitnet_planner.registry import KIND_SCRIPTED
from gaitnet_sim.protocol import PROTOCOLS, protocol

from gaitnet_training import fanout
from gaitnet_training.evaluation.report import (
    git_commit,
    hardware,
    plot_durations,
    plot_schedule,
    plot_survival,
    read_json,
    read_rows,
    summarize,
)
from gaitnet_training.evaluation.runner import (
    STOP_EXIT_STATUS,
    STOPPED_SIGINT,
    STOPPED_SIGTERM,
    Terminated,
    execute,
    init_worker,
    stop_on_signals,
    task_row,
)
from gaitnet_training.evaluation.spec import (
    CSV_FIELDS,
    DEFAULT_SCHEDULE_CELL,
    DEFAULT_SEED_SET,
    EXTENDED_DENSITIES,
    EXTENDED_VELOCITIES,
    FAILURE_REASONS_NOTE,
    GRIDS,
    MAX_DENSITY,
    NAMED_POLICIES,
    SEED_SETS,
    THESIS_VELOCITIES,
    PolicySpec,
    Task,
    UsageError,
    checkpoint_digests,
    episode_seed,
    parse_floats,
    resolve_policy,
    run_seed,
    seed_set_name,
)
from gaitnet_training.outputs import append_line, atomic_write_text, csv_line
from gaitnet_training.results_io import PROVENANCE, cell_name, provenance_tag

PROTOCOL_NAMES = tuple(PROTOCOLS)

# ---------------------------------------------------------------------------- main

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--policy', required=True,
                   help=f'{", ".join(NAMED_POLICIES)}, or a checkpoint .pt path')
    p.add_argument('--void-densities', default=None,
                   help='comma-separated, each in [0, 0.4] (0.6 with --protocol extended); '
                        "default: the protocol's grid, 0,0.05,...,0.4 ("
                        + ','.join(f'{d:g}' for d in EXTENDED_DENSITIES) + ' extended)')
    p.add_argument('--velocities', default=None,
                   help="commanded forward velocities, m/s; default: the protocol's grid, "
                        + ','.join(f'{v:g}' for v in THESIS_VELOCITIES) + ' ('
                        + ','.join(f'{v:g}' for v in EXTENDED_VELOCITIES) + ' extended)')
    p.add_argument('--trials', type=int, default=50, help='episodes per cell (default 50)')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--protocol', choices=PROTOCOL_NAMES, default='thesis',
                   help="terminations, reset randomisation (gaitnet_sim.protocol) and default "
                        "grid: 'thesis' (default: the thesis code's 20 deg tilt, 0.15 m base "
                        "height, feet below -0.05 m, +-0.1 m spawn jitter, joints at "
                        "0.45-0.55 of the stand; the thesis grid), 'extended' (the same "
                        'terminations and reset on a faster, denser block: an extension, '
                        "reported apart from thesis rows) or 'project' (this project's "
                        'earlier, more lenient thresholds, no jitter: the folders made before '
                        'protocols)')
    p.add_argument('--seed', default=DEFAULT_SEED_SET, metavar='NAME|N',
                   help=f"run seed: {', '.join(f'{k} (= {v})' for k, v in SEED_SETS.items())} "
                        f'or an integer (default {DEFAULT_SEED_SET}, the held-out reporting '
                        'set; every grid before it ran on tuning)')
    fanout.add_arguments(p, 'the grid', 'the rows (wall times aside) are')
    p.add_argument('--batch', type=int, default=8,
                   help='episodes run side by side in each process on the batched engine '
                        '(default 8; the results do not depend on it)')
    p.add_argument('--out', required=True, help='output directory (resumed if it exists)')
    p.add_argument('--schedule-cell', default=None,
                   help='void density,velocity of the schedule/histogram plots (0.1,0.15)')
    p.add_argument('--costmap', default='', help='cost-map checkpoint (default models/)')
    p.add_argument('--gaitnet', default='', help='GaitNet checkpoint (default models/)')
    p.add_argument('--support-margin', type=float, default=None, metavar='M',
                   help="the planner's support filter: no step for a leg whose liftoff "
                        'leaves the base more than -M m outside the other feet (e.g. -0.03); '
                        'default off')
    p.add_argument('--overlap-min-speed', type=float, default=None, metavar='V',
                   help="the planner's overlap rule: while a leg is in swing, lift a second "
                        "one only at commanded speeds >= V m/s (default: the planner's, 0.12 "
                        'for GaitNet policies; 0 = off, as every folder from before the rule)')
    p.add_argument('--stance-hold', default=None, metavar='KP,KD',
                   help="the controller's stance hold, N/m and N*s/m (default: the "
                        'ControllerConfig default, 400,20; 0,0 = off); recorded in config.json')
    p.add_argument('--contact-loss', default=None, metavar='S',
                   help="the controller's contact-loss gate, s (default: the ControllerConfig "
                        'default, 0 = off; the key-cell runs used 0.02); recorded in config.json')
    p.add_argument('--no-progress', action='store_true', help='no tqdm progress bar')
    p.add_argument('--max-wall-minutes', type=float, default=0.0,
                   help='stop starting episodes after this wall time and write the outputs '
                        'for what finished (resume later); 0 = no limit')
    p.add_argument('--via-ros', action='store_true',
                   help='run the episodes through the ROS graph (three node processes, '
                        'lockstep) and in-process, and write whether they agree '
                        '(DIR/via_ros.csv, via_ros.json); meant for a few cells')
    return p


def check_args(args: argparse.Namespace) -> tuple[tuple[float, ...], tuple[float, ...],
                                                  tuple[float, float] | None]:
    grid_densities, grid_velocities = GRIDS[args.protocol]
    densities = parse_floats(args.void_densities, 'void-densities') \
        if args.void_densities is not None else grid_densities
    cap = MAX_DENSITY[args.protocol]
    if any(not 0.0 <= d <= cap for d in densities):
        more = '' if args.protocol == 'extended' else ' (denser: --protocol extended)'
        raise UsageError(f'--void-densities: each must be in [0, {cap}] with --protocol '
                         f'{args.protocol}{more}, got {densities}')
    velocities = parse_floats(args.velocities, 'velocities') \
        if args.velocities is not None else grid_velocities
    if any(not 0.0 < v <= 1.0 for v in velocities):
        raise UsageError(f'--velocities: each must be in (0, 1] m/s, got {velocities}')
    if args.trials < 1:
        raise UsageError('--trials must be >= 1')
    if args.batch < 1:
        raise UsageError('--batch must be >= 1')
    if not args.duration > 0.0 or abs(args.duration * 1000 - round(args.duration * 1000)) > 1e-6:
        raise UsageError('--duration must be > 0 and a whole number of milliseconds')
    if args.workers < 1:
        raise UsageError('--workers must be >= 1')
    if (why := fanout.check_backend(args.backend, args.ray_address)) is not None:
        raise UsageError(why)
    if args.backend == 'ray' and args.via_ros:
        raise UsageError('--via-ros runs the graph on this machine: use --backend mp')
    if not 0.0 <= args.max_wall_minutes < math.inf:
        raise UsageError('--max-wall-minutes must be finite and >= 0')
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UsageError(f'--out {args.out} is a file, not a folder')
    explicit = args.schedule_cell is not None
    cell = parse_floats(args.schedule_cell or DEFAULT_SCHEDULE_CELL, 'schedule-cell')
    if len(cell) != 2:
        raise UsageError('--schedule-cell: give void density,velocity')
    in_grid = (any(abs(cell[0] - d) < 1e-9 for d in densities)
               and any(abs(cell[1] - v) < 1e-9 for v in velocities))
    if not in_grid:
        if explicit:
            raise UsageError(f'--schedule-cell {cell} is not a cell of the grid')
        return densities, velocities, (densities[0], velocities[-1])
    return densities, velocities, (cell[0], cell[1])


def run_config(args: argparse.Namespace, spec: PolicySpec) -> dict[str, Any]:
    """The settings that must match for a resumed run to add to the same results."""
    return {'policy': spec.to_dict(), 'protocol': protocol(spec.protocol).to_dict(),
            'checkpoints': checkpoint_digests(spec),
            'duration': args.duration, 'seed': args.seed,
            'terrain': 'strip', 'physics_dt': 0.001, 'planner_rate_hz': PLANNER_RATE_HZ}


def evaluate(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (or resume) an evaluation; returns the summary. Raises UsageError."""
    args = build_parser().parse_args(argv)
    args.seed = run_seed(args.seed)
    densities, velocities, sched = check_args(args)
    spec = resolve_policy(args.policy, args.costmap, args.gaitnet)
    if args.support_margin is not None:
        if spec.kind == KIND_SCRIPTED or not math.isfinite(args.support_margin):
            raise UsageError('--support-margin needs a cost-map policy and a finite margin')
        spec = dataclasses.replace(spec, support_margin=args.support_margin,
                                   name=f'{spec.name}+support{args.support_margin * 100:+g}cm')
    spec = dataclasses.replace(spec.with_overlap_min_speed(args.overlap_min_speed),
                               protocol=args.protocol)
    spec = spec.with_controller(args.stance_hold, args.contact_loss)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lock = (out / '.lock').open('w')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        raise UsageError(f'--out {out} is in use by another evaluate.py run') from exc
    config = run_config(args, spec)
    if args.via_ros:
        config['via_ros'] = True
    config_path = out / 'config.json'
    if config_path.is_file():
        old = read_json(config_path)
        if old != config:
            hint = ''
            if isinstance(old, dict) and old.get('seed') != config['seed'] and all(
                    old.get(k) == v for k, v in config.items() if k != 'seed'):
                hint = (f' (only the run seed differs: it ran --seed {old.get("seed")}, '
                        f'{seed_set_name(old.get("seed"))}; this is --seed {args.seed})')
            raise UsageError(f'--out {out} holds results of a different run{hint} '
                             f'({config_path}: {old}); use another directory')
    else:
        atomic_write_text(config_path, json.dumps(config, indent=1) + '\n')

    csv_path = out / 'results.csv'
    rows = read_rows(csv_path)
    commit = git_commit()
    tag = provenance_tag(commit, config)
    others = sorted({r[PROVENANCE] for r in rows} - {tag})
    if others:
        theirs = others[0].rpartition('/')[0]
        raise UsageError(f'--out {out} holds episodes run by commit {theirs}; this is '
                         f'{commit}. A folder is one command at one commit: resume it '
                         f'from a checkout of {theirs} (git worktree add DIR '
                         f'{theirs.split("+")[0]}), or use another directory')
    done = {(r['cell'], int(r['trial'])) for r in rows}
    tasks = [Task(d, v, t, episode_seed(args.seed, d, v, t))
             for t in range(args.trials) for v in velocities for d in densities]
    if args.via_ros:
        from gaitnet_training import via_ros
        try:
            return via_ros.run(tasks, spec, args.duration, out, task_row, init_worker,
                               not args.no_progress, tag)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    todo = [t for t in tasks if t.key not in done]
    wall0 = time.perf_counter()
    deadline = wall0 + 60.0 * args.max_wall_minutes if args.max_wall_minutes > 0 else math.inf
    ran = 0
    stopped = ''
    new_file = not csv_path.is_file() or csv_path.stat().st_size == 0
    before = len(rows)
    # Rows are appended whole, one write and fsync each: a kill leaves at most a partial
    # last line, which read_rows drops on the next run.
    with csv_path.open('a', newline='') as f:
        if new_file:
            append_line(f, ','.join(CSV_FIELDS) + '\n')
        with stop_on_signals():
            episodes = execute(todo, spec, args.duration, args.workers, args.batch,
                               not args.no_progress, args.backend, args.ray_address)
            try:
                for row in episodes:
                    row[PROVENANCE] = tag
                    append_line(f, csv_line(row, CSV_FIELDS))
                    ran += 1
                    if time.perf_counter() > deadline and ran < len(todo):
                        stopped = f'wall budget of {args.max_wall_minutes:g} min reached'
                        break
            except KeyboardInterrupt:
                stopped = STOPPED_SIGINT
            except Terminated:
                stopped = STOPPED_SIGTERM
            finally:
                episodes.close()  # stops the workers; their unfinished episodes are lost
    # What is on disk is what counts (a signal can land between a write and the counting).
    rows = read_rows(csv_path)
    ran = len(rows) - before
    wall = time.perf_counter() - wall0

    summary = summarize(rows, densities, velocities, args.trials)
    previous = {}
    if (out / 'summary.json').is_file():
        previous = read_json(out / 'summary.json')
    runs = list(previous.get('runs', []))
    runs.append({'command': 'python training/evaluate.py ' + ' '.join(
                     _quote(a) for a in (argv if argv is not None else sys.argv[1:])),
                 'seed': args.seed, 'seed_set': seed_set_name(args.seed),
                 'episodes_run': ran, 'stopped': stopped, 'workers': args.workers,
                 'batch': args.batch, 'backend': args.backend,
                 'wall_s': wall,
                 'finished': time.strftime('%Y-%m-%d %H:%M:%S %Z'), 'commit': commit})
    summary.update({
        'policy': spec.name, 'config': config, 'densities': list(densities),
        'velocities': list(velocities), 'trials': args.trials, 'duration': args.duration,
        'seed_set': seed_set_name(args.seed),
        'success_rule': FAILURE_REASONS_NOTE, 'hardware': hardware(), 'runs': runs,
        'wall_s_total': float(sum(r['wall_s'] for r in runs)),
        'command': runs[-1]['command'],
    })
    atomic_write_text(out / 'summary.json', json.dumps(summary, indent=1, allow_nan=True) + '\n')
    plot_survival(summary, densities, velocities, spec.name, out / 'survival.png')
    if sched is not None:
        name = cell_name(*sched)
        mine = sorted((r for r in rows if r['cell'] == name and int(r['trial']) < args.trials),
                      key=lambda r: int(r['trial']))
        if mine:
            plot_schedule(mine[0], spec.name, out / 'schedule.png')
            durations = [float(x) for r in mine for x in r['swing_durations'].split()]
            plot_durations(durations, f'{spec.name}, {name}', out / 'swing_durations.png')
    return summary


def _quote(arg: str) -> str:
    return arg if arg and all(c.isalnum() or c in '-_.,/=:' for c in arg) else repr(arg)


def main(argv: list[str] | None = None) -> int:
    try:
        summary = evaluate(argv)
    except UsageError as exc:
        print(f'evaluate.py: error: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:  # --via-ros: a node failed to start or died
        print(f'evaluate.py: error: {exc}', file=sys.stderr)
        return 1
    if 'agree' in summary:
        print(f'{summary["policy"]} via ROS: {summary["agree"]}/{summary["episodes"]} episodes '
              f'agree with the in-process loop; survival {100 * summary["ros_survival"]:.1f}% '
              f'(graph) vs {100 * summary["inproc_survival"]:.1f}% (in-process), '
              f'{summary["ros_wall_s"]:.0f} s of graph wall time')
        return 0 if summary['agree'] == summary['episodes'] else 1
    print(f'{summary["policy"]}: mean survival {100 * summary["survival_mean"]:.1f}% over '
          f'{summary["cells_done"]}/{summary["cells_expected"]} cells, '
          f'{summary["episodes"]} episodes')
    if summary['runs'][-1]['stopped']:
        print(f'stopped early ({summary["runs"][-1]["stopped"]}): rerun the same command to '
              f'resume', file=sys.stderr)
        return STOP_EXIT_STATUS.get(summary['runs'][-1]['stopped'], 0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
