"""The thesis' evaluation protocol (section 4.3), in-process: survival over a grid of void
density x commanded forward velocity on the strip terrain.

    python training/evaluate.py --policy scripted --trials 5 --out results/scripted
    python training/evaluate.py --policy single_leg --out results/single_leg   # thesis grid

Grid: void densities x velocities (default the thesis' 9 x 4), `--trials` episodes of
`--duration` s per cell. Success = the full duration without a failure termination
(thesis A.2: bad_orientation, root_height_below_minimum, foot_in_void). On the strip,
terrain_out_of_bounds (the base left the strip lengthwise before the duration) also counts
as a failure here, although the sim reports it as a time-out: leaving the test track is
not finishing the trial.

Episode seeds come from (--seed, void density, velocity, trial), so a run is deterministic
and a larger grid or more trials keep the seeds of the episodes already run. Episodes are
appended to DIR/results.csv as they finish: a rerun with the same DIR skips them (resume).
Parallel over processes (--workers); in each, up to --batch episodes run side by side on
the batched rollout engine (training/rollout.py), one sim and policy per robot and a fresh
controller per batch, so the rows do not depend on --workers or --batch. A batch's rows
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

--via-ros runs the chosen episodes through the real ROS graph instead (training/via_ros.py:
sim, controller and planner node processes in lockstep) and each again in-process, and
writes DIR/via_ros.csv and via_ros.json with whether the two agree; exit 1 if any differ.
"""

from __future__ import annotations

import argparse
from collections import Counter
import contextlib
import csv
import dataclasses
from dataclasses import dataclass
import fcntl
import json
import math
import multiprocessing as mp
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import threading
import time
from typing import Any

from gaitnet_common.constants import PLANNER_RATE_HZ
from gaitnet_planner.registry import KIND_SCRIPTED, POLICIES, POLICY_NAMES
import numpy as np

from gaitnet_training.loop import EpisodeResult, run_episode, run_episodes
from gaitnet_training.outputs import append_line, atomic_write_text, csv_line
from gaitnet_training.results_io import cell_name, complete_rows, parse_swings

THESIS_DENSITIES = tuple(round(0.05 * i, 2) for i in range(9))
THESIS_VELOCITIES = (0.05, 0.1, 0.15, 0.2)
NAMED_POLICIES = POLICY_NAMES  # gaitnet_planner.registry
MAX_VOID_DENSITY = 0.4
CONTACT_LOSS_REFERENCE_S = 0.02  # --contact-loss of the key-cell runs: named '+cl'
DEFAULT_SCHEDULE_CELL = '0.1,0.15'  # the cell of thesis Fig 4.18
CSV_FIELDS = ('cell', 'void_density', 'velocity', 'trial', 'seed', 'survived', 'reason',
              'time', 'distance', 'mean_speed', 'steps', 'steps_per_s', 'swings_n',
              'swing_mean', 'landing_error_median', 'rejected', 'wall_time', 'ticks',
              'swing_durations', 'swings')
FAILURE_REASONS_NOTE = ('failure = bad_orientation, root_height_below_minimum, foot_in_void '
                        '(thesis A.2) or terrain_out_of_bounds (left the strip)')


class UsageError(ValueError):
    """A bad command-line argument (exit status 2)."""


@dataclass(frozen=True)
class PolicySpec:
    """What to build in each worker."""

    kind: str  # 'scripted' or a gaitnet_planner POLICY_KINDS entry
    costmap: str  # cost-map checkpoint path ('' = default)
    gaitnet: str  # GaitNet checkpoint path ('' = default)
    name: str  # label for the outputs
    support_margin: float | None = None  # m: the planner's support filter on (None: off)
    # (kp N/m, kd N*s/m) of the controller's stance hold; None: off (folders from before the
    # hold existed have no entry, and ran without it). with_stance_hold() sets it.
    stance_hold: tuple[float, float] | None = None
    # s of the controller's contact-loss rule (ControllerConfig.contact_loss_time); None: off
    # (folders from before the rule existed have no entry, and ran without it).
    contact_loss: float | None = None
    # m/s of the planner's overlap rule (PlannerConfig.overlap_min_speed); None: off
    # (folders from before the rule existed have no entry, and ran without it).
    # with_overlap_min_speed() sets it.
    overlap_min_speed: float | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {'kind': self.kind, 'costmap': self.costmap,
                             'gaitnet': self.gaitnet, 'name': self.name}
        if self.support_margin is not None:  # absent when off: older folders still resume
            d['support_margin'] = self.support_margin
        if self.stance_hold is not None:
            d['stance_hold'] = list(self.stance_hold)
        if self.contact_loss is not None:
            d['contact_loss'] = self.contact_loss
        if self.overlap_min_speed is not None:
            d['overlap_min_speed'] = self.overlap_min_speed
        return d

    def controller_overrides(self) -> dict[str, float]:
        """The ControllerConfig fields this spec sets (always the hold and the contact-loss
        rule: on or off)."""
        kp, kd = self.stance_hold if self.stance_hold is not None else (0.0, 0.0)
        return {'stance_hold_kp': float(kp), 'stance_hold_kd': float(kd),
                'contact_loss_time': float(self.contact_loss or 0.0)}

    def with_controller(self, stance_hold: str | None, contact_loss: str | None) -> PolicySpec:
        """with_stance_hold() and with_contact_loss() of the two command-line options."""
        return self.with_stance_hold(stance_hold).with_contact_loss(contact_loss)

    def with_contact_loss(self, text: str | None) -> PolicySpec:
        """This spec with the contact-loss time of --contact-loss S (None: the
        ControllerConfig default, off; 0: off); its name gets '+cl' at the reference time
        of the key-cell runs, '+clS' at another."""
        from gaitnet_control.controller import ControllerConfig

        value = ControllerConfig().contact_loss_time
        if text is not None:
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not (math.isfinite(value) and value >= 0.0):
                raise UsageError(f'--contact-loss {text!r}: needs seconds >= 0 (0 = off)')
        if value <= 0.0:
            return dataclasses.replace(self, contact_loss=None)
        suffix = '+cl' if value == CONTACT_LOSS_REFERENCE_S else f'+cl{value:g}'
        return dataclasses.replace(self, contact_loss=value, name=self.name + suffix)

    def with_stance_hold(self, text: str | None) -> PolicySpec:
        """This spec with the stance hold of --stance-hold KP,KD (None: the ControllerConfig
        default); its name gets '+hold' when the hold is on ('+holdKP,KD' off the default)."""
        from gaitnet_control.controller import ControllerConfig

        default = ControllerConfig()
        gains = default_gains = (default.stance_hold_kp, default.stance_hold_kd)
        if text is not None:
            try:
                hold = tuple(float(v) for v in text.split(','))
            except ValueError:
                hold = ()
            if len(hold) != 2 or not all(math.isfinite(v) and v >= 0 for v in hold):
                raise UsageError(f'--stance-hold {text!r}: needs KP,KD, two numbers >= 0')
            gains = (hold[0], hold[1])
        if max(gains) <= 0.0:
            return dataclasses.replace(self, stance_hold=None)
        suffix = '+hold' if gains == default_gains else f'+hold{gains[0]:g},{gains[1]:g}'
        return dataclasses.replace(self, stance_hold=gains, name=self.name + suffix)

    def planner_config(self) -> Any:
        from gaitnet_planner.policies import PlannerConfig

        extra: dict[str, Any] = {} if self.support_margin is None else {
            'support_filter': True, 'min_support_margin': self.support_margin}
        extra['overlap_min_speed'] = self.overlap_min_speed or 0.0  # None: off
        return PlannerConfig(policy=self.kind, costmap_model=self.costmap,
                             gaitnet_model=self.gaitnet, **extra)

    def with_overlap_min_speed(self, value: float | None) -> PolicySpec:
        """This spec with the planner's overlap rule of --overlap-min-speed V (None: the
        PlannerConfig default; 0: off); its name gets '+overlapV' when the rule is on.
        Only GaitNet policies lift two legs together, so the others never get it."""
        from gaitnet_planner.policies import PlannerConfig

        gaitnet = self.kind.startswith('gaitnet')
        if value is None:
            value = PlannerConfig().overlap_min_speed if gaitnet else 0.0
        elif not (math.isfinite(value) and value >= 0.0) or (value > 0.0 and not gaitnet):
            raise UsageError('--overlap-min-speed needs a GaitNet policy and a speed >= 0 m/s')
        if value == 0.0:
            return dataclasses.replace(self, overlap_min_speed=None)
        return dataclasses.replace(self, overlap_min_speed=value,
                                   name=f'{self.name}+overlap{value:g}')


@dataclass(frozen=True)
class Task:
    """One episode of the grid."""

    void_density: float
    velocity: float
    trial: int
    seed: int

    @property
    def cell(self) -> str:
        return cell_name(self.void_density, self.velocity)

    @property
    def key(self) -> tuple[str, int]:
        return self.cell, self.trial


def episode_seed(seed: int, void_density: float, velocity: float, trial: int) -> int:
    """Terrain/policy seed of one episode, from the run seed and the episode's grid point."""
    ss = np.random.SeedSequence([int(seed), int(round(void_density * 1000)),
                                 int(round(velocity * 1000)), int(trial)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


# ---------------------------------------------------------------------------- arguments

def parse_floats(text: str, name: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(',') if v.strip())
    except ValueError as exc:
        raise UsageError(f'--{name}: not a comma-separated list of numbers: {text!r}') from exc
    if not values:
        raise UsageError(f'--{name}: empty list')
    if any(not math.isfinite(v) for v in values):
        raise UsageError(f'--{name}: values must be finite')
    if len(set(values)) != len(values):
        raise UsageError(f'--{name}: repeated values in {text!r}')
    return values


def resolve_policy(policy: str, costmap: str, gaitnet: str) -> PolicySpec:
    """Check the policy name and that its checkpoints load; UsageError otherwise."""
    from gaitnet_planner.checkpoints import (
        CheckpointError,
        default_model_path,
        load_costmap,
        load_gaitnet,
        read_checkpoint,
    )
    if policy in POLICIES and POLICIES[policy].kind == KIND_SCRIPTED:
        return PolicySpec(policy, '', '', policy)
    if policy.endswith('.pt') or os.sep in policy:
        path = Path(policy)
        if not path.is_file():
            raise UsageError(f'--policy: checkpoint {path} does not exist')
        try:
            torch_kind = _checkpoint_kind(path)
            if torch_kind == 'costmap':
                read_checkpoint(path, 'costmap')
                load_costmap(path)
                return PolicySpec('single_leg', str(path), '', f'single_leg[{path.stem}]')
            load_gaitnet(path)
            costmap_path = costmap or str(default_model_path('costmap'))
            load_costmap(costmap_path)
        except CheckpointError as exc:
            raise UsageError(f'--policy: {exc}') from exc
        return PolicySpec('gaitnet', costmap, str(path), f'gaitnet[{path.stem}]')
    if policy not in NAMED_POLICIES:
        raise UsageError(f'--policy: unknown policy {policy!r}; use one of '
                         f'{", ".join(NAMED_POLICIES)} or a checkpoint path')
    try:
        load_costmap(costmap or default_model_path('costmap'))
        if policy != 'single_leg':
            load_gaitnet(gaitnet or default_model_path(policy))
    except CheckpointError as exc:
        raise UsageError(f'--policy {policy}: {exc}') from exc
    return PolicySpec(policy, costmap, gaitnet, policy)


def _checkpoint_kind(path: Path) -> str:
    import torch
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise UsageError(f'--policy: {path}: unreadable checkpoint ({exc})') from exc
    kind = payload.get('kind') if isinstance(payload, dict) else None
    if kind not in ('costmap', 'gaitnet'):
        raise UsageError(f'--policy: {path}: not a gaitnet-checkpoint file')
    return str(kind)


def build_policy(spec: PolicySpec) -> Any:
    """The policy object of a spec (in the worker process)."""
    if spec.kind == KIND_SCRIPTED:
        from gaitnet_planner.scripted_policy import ScriptedPolicy
        return ScriptedPolicy()
    from gaitnet_planner.policies import make_policy
    return make_policy(spec.planner_config())


# ---------------------------------------------------------------------------- workers

WORKER: dict[str, Any] = {}


def init_worker(spec: PolicySpec, duration: float) -> None:
    """Build this process's sim, controller factory and policy (WORKER) for episodes of
    `duration` s; trace_episode.py uses the same ones."""
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    import torch
    torch.set_num_threads(1)
    from gaitnet_control.controller import Controller, ControllerConfig
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    WORKER['sim'] = Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip'),
                                     episode_duration=duration))
    overrides = spec.controller_overrides()
    WORKER['make_controller'] = lambda: Controller(ControllerConfig(**overrides))
    WORKER['controller_config'] = ControllerConfig(**overrides)
    WORKER['policy'] = build_policy(spec)
    WORKER['spec'] = spec
    WORKER['duration'] = duration
    WORKER.pop('sims', None)
    WORKER.pop('policies', None)


def _init_pool_worker(spec: PolicySpec, duration: float) -> None:
    # Ctrl-C reaches the whole process group: the main process stops the pool, so the
    # workers ignore it (instead of each printing a traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    init_worker(spec, duration)


def run_task_episode(task: Task, controller: Any = None) -> EpisodeResult:
    """One episode of the grid in this (initialised) worker; training/trace_episode.py runs
    the same one. controller: a fresh one per episode when None (a reused one carries its MPC
    solvers' warm start over, see loop.py, and an episode would depend on the worker's
    history)."""
    from gaitnet_sim.terrain import TerrainConfig
    terrain = TerrainConfig(kind='strip', void_density=task.void_density, seed=task.seed)
    return run_episode(WORKER['sim'], controller or WORKER['make_controller'](),
                       WORKER['policy'], task.velocity, task.seed, WORKER['duration'],
                       terrain=terrain)


def _run_task(task: Task) -> dict[str, Any]:
    return episode_row(task, run_task_episode(task))


def run_task_batch(tasks: list[Task]) -> list[EpisodeResult]:
    """Episodes of the grid side by side on the batched engine (loop.run_episodes), in this
    (initialised) worker: the same results as run_task_episode one by one (fresh
    controllers, one sim and policy per robot); each result's wall_time is its share of the
    batch's (see loop.run_episodes)."""
    from gaitnet_control.batch_controller import BatchController
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    sims, policies = WORKER.setdefault('sims', [WORKER['sim']]), WORKER.setdefault(
        'policies', [WORKER['policy']])
    while len(sims) < len(tasks):
        sims.append(Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip'),
                                     episode_duration=WORKER['duration'])))
        policies.append(build_policy(WORKER['spec']))
    n = len(tasks)
    terrains = [TerrainConfig(kind='strip', void_density=t.void_density, seed=t.seed)
                for t in tasks]
    ctrl = BatchController(n, WORKER['controller_config'])
    results = run_episodes(sims[:n], ctrl, policies[:n], [t.velocity for t in tasks],
                           [t.seed for t in tasks], WORKER['duration'], terrains=terrains)
    return results


def _run_tasks(tasks: list[Task]) -> list[dict[str, Any]]:
    return [episode_row(t, r) for t, r in zip(tasks, run_task_batch(tasks))]


def episode_row(task: Task, r: EpisodeResult) -> dict[str, Any]:
    durations = r.swing_durations
    errors = r.landing_errors
    return {
        'cell': task.cell, 'void_density': f'{task.void_density:.2f}',
        'velocity': f'{task.velocity:.2f}', 'trial': task.trial, 'seed': task.seed,
        'survived': int(r.survived), 'reason': r.reason, 'time': f'{r.time:.3f}',
        'distance': f'{r.distance:.4f}', 'mean_speed': f'{r.mean_speed:.4f}',
        'steps': r.steps, 'steps_per_s': f'{r.steps_per_second:.3f}',
        'swings_n': len(durations),
        'swing_mean': f'{np.mean(durations):.4f}' if durations else 'nan',
        'landing_error_median': f'{np.median(errors):.4f}' if errors else 'nan',
        'rejected': sum(r.rejected.values()) - r.rejected_not_walking,
        'wall_time': f'{r.wall_time:.3f}', 'ticks': r.ticks,
        'swing_durations': ' '.join(f'{d:.3f}' for d in durations),
        'swings': ' '.join(f'{s.leg}:{s.start:.3f}:{s.duration:.3f}' for s in r.swings),
    }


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


def git_commit() -> str:
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                             text=True, cwd=Path(__file__).resolve().parent, timeout=10)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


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


# ---------------------------------------------------------------------------- main

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--policy', required=True,
                   help=f'{", ".join(NAMED_POLICIES)}, or a checkpoint .pt path')
    p.add_argument('--void-densities', default=','.join(f'{d:g}' for d in THESIS_DENSITIES),
                   help='comma-separated, each in [0, 0.4] (default: 0,0.05,...,0.4)')
    p.add_argument('--velocities', default=','.join(f'{v:g}' for v in THESIS_VELOCITIES),
                   help='commanded forward velocities, m/s (default: 0.05,0.1,0.15,0.2)')
    p.add_argument('--trials', type=int, default=50, help='episodes per cell (default 50)')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--seed', type=int, default=0, help='run seed (default 0)')
    p.add_argument('--workers', type=int, default=1, help='processes (default 1)')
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
    densities = parse_floats(args.void_densities, 'void-densities')
    if any(not 0.0 <= d <= MAX_VOID_DENSITY for d in densities):
        raise UsageError(f'--void-densities: each must be in [0, {MAX_VOID_DENSITY}], '
                         f'got {densities}')
    velocities = parse_floats(args.velocities, 'velocities')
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


def checkpoint_digests(spec: PolicySpec) -> dict[str, str]:
    """sha256 (first 12 hex digits) of the checkpoint files a spec runs, by role.

    Part of the run config: a resumed run must not add episodes of a retrained checkpoint
    that was shipped under the same name.
    """
    from gaitnet_planner.checkpoints import default_model_path, file_digest
    from gaitnet_planner.policies import paired_costmap

    if spec.kind == KIND_SCRIPTED:
        return {}
    files = {}
    if spec.kind != 'single_leg':
        files['gaitnet'] = Path(spec.gaitnet or default_model_path(spec.kind))
        files['costmap'] = Path(spec.costmap) if spec.costmap else paired_costmap(
            files['gaitnet'])
    else:
        files['costmap'] = Path(spec.costmap or default_model_path('costmap'))
    return {k: file_digest(p)[:12] for k, p in files.items()}


def run_config(args: argparse.Namespace, spec: PolicySpec) -> dict[str, Any]:
    """The settings that must match for a resumed run to add to the same results."""
    return {'policy': spec.to_dict(), 'checkpoints': checkpoint_digests(spec),
            'duration': args.duration, 'seed': args.seed,
            'terrain': 'strip', 'physics_dt': 0.001, 'planner_rate_hz': PLANNER_RATE_HZ}


def evaluate(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (or resume) an evaluation; returns the summary. Raises UsageError."""
    args = build_parser().parse_args(argv)
    densities, velocities, sched = check_args(args)
    spec = resolve_policy(args.policy, args.costmap, args.gaitnet)
    if args.support_margin is not None:
        if spec.kind == KIND_SCRIPTED or not math.isfinite(args.support_margin):
            raise UsageError('--support-margin needs a cost-map policy and a finite margin')
        spec = dataclasses.replace(spec, support_margin=args.support_margin,
                                   name=f'{spec.name}+support{args.support_margin * 100:+g}cm')
    spec = spec.with_overlap_min_speed(args.overlap_min_speed)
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
            raise UsageError(f'--out {out} holds results of a different run '
                             f'({config_path}: {old}); use another directory')
    else:
        atomic_write_text(config_path, json.dumps(config, indent=1) + '\n')

    csv_path = out / 'results.csv'
    rows = read_rows(csv_path)
    done = {(r['cell'], int(r['trial'])) for r in rows}
    tasks = [Task(d, v, t, episode_seed(args.seed, d, v, t))
             for t in range(args.trials) for v in velocities for d in densities]
    if args.via_ros:
        from gaitnet_training import via_ros
        return via_ros.run(tasks, spec, args.duration, out, _run_task, init_worker,
                           not args.no_progress)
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
        with _stop_on_signals():
            episodes = _execute(todo, spec, args.duration, args.workers, args.batch,
                                not args.no_progress)
            try:
                for row in episodes:
                    append_line(f, csv_line(row, CSV_FIELDS))
                    ran += 1
                    if time.perf_counter() > deadline and ran < len(todo):
                        stopped = f'wall budget of {args.max_wall_minutes:g} min reached'
                        break
            except KeyboardInterrupt:
                stopped = STOPPED_SIGINT
            except _Terminated:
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
                 'episodes_run': ran, 'stopped': stopped, 'workers': args.workers,
                 'batch': args.batch,
                 'wall_s': wall,
                 'finished': time.strftime('%Y-%m-%d %H:%M:%S %Z'), 'commit': git_commit()})
    summary.update({
        'policy': spec.name, 'config': config, 'densities': list(densities),
        'velocities': list(velocities), 'trials': args.trials, 'duration': args.duration,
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


STOPPED_SIGINT = 'interrupted (SIGINT)'
STOPPED_SIGTERM = 'terminated (SIGTERM)'
# The shell's convention for a run ended by a signal: 128 + the signal number.
STOP_EXIT_STATUS = {STOPPED_SIGINT: 128 + signal.SIGINT, STOPPED_SIGTERM: 128 + signal.SIGTERM}


class _Terminated(BaseException):
    """SIGTERM arrived: stop like Ctrl-C, keeping the finished episodes (a BaseException,
    like KeyboardInterrupt, so that no `except Exception` on the way swallows it)."""


def _on_signal(signum: int, frame: Any) -> None:
    # The first signal stops the run; any further one during the clean-up is ignored, so
    # that the pool is terminated and the summary written whatever else is pressed.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if signum == signal.SIGTERM:
        raise _Terminated()
    raise KeyboardInterrupt()


@contextlib.contextmanager
def _stop_on_signals() -> Any:
    """Ctrl-C and SIGTERM end a run cleanly (finished episodes kept, summary written).

    A shell starts a background job (`nohup ... &`) with SIGINT ignored, and Python then
    leaves it ignored: SIGINT is re-armed here, and SIGTERM (what `kill` sends) does the
    same, so a long background grid can be stopped without losing its summary. The previous
    handlers come back afterwards.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # handlers can only be set from the main thread
        return
    old = {signal.SIGINT: signal.signal(signal.SIGINT, _on_signal),
           signal.SIGTERM: signal.signal(signal.SIGTERM, _on_signal)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _quote(arg: str) -> str:
    return arg if arg and all(c.isalnum() or c in '-_.,/=:' for c in arg) else repr(arg)


def _execute(tasks: list[Task], spec: PolicySpec, duration: float, workers: int,
             batch: int, progress: bool) -> Any:
    """Rows of the tasks' episodes as they finish: `batch` episodes side by side per
    worker process (a batch's rows come together)."""
    from tqdm import tqdm
    bar = tqdm(total=len(tasks), disable=not progress or not tasks, unit='ep',
               desc=spec.name, file=sys.stderr)
    # No more robots per process than keep every worker busy: 16 tasks on 8 workers are 8
    # batches of 2, not 2 of 8.
    batch = max(1, min(batch, math.ceil(len(tasks) / max(workers, 1))))
    chunks = [tasks[i:i + batch] for i in range(0, len(tasks), batch)]
    try:
        if workers == 1 or len(chunks) <= 1:
            if tasks:
                init_worker(spec, duration)
            for chunk in chunks:
                for row in _run_tasks(chunk):
                    yield row
                    bar.update()
        else:
            ctx = mp.get_context('spawn')
            with ctx.Pool(min(workers, len(chunks)), initializer=_init_pool_worker,
                          initargs=(spec, duration)) as pool:
                for rows in pool.imap_unordered(_run_tasks, chunks):
                    for row in rows:
                        yield row
                        bar.update()
    finally:
        bar.close()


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
