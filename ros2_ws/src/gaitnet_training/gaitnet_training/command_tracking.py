"""How well a policy follows velocity commands: survival and measured / commanded velocity
per axis, in-process, on flat ground and on a void tile (issue #24's table).

    python training/track_commands.py --policy gaitnet_strip_ppo --out results/tracking_P
    python training/track_commands.py --policy scripted --episodes 2 --duration 5 \\
        --out /tmp/tracking_smoke

Rows: every command (v_x, v_y, w_z) of --vx x --vy x --wz (default {0, 0.1, 0.2} m/s x
{0, +-0.1} m/s x {0, +-0.3} rad/s: 27 commands), on each terrain of --terrains:
- `flat`: a flat square (gaitnet_sim.terrain, 20 m);
- `voids`: one curriculum tile of TILE_M m at 20 % voids (the thesis' training terrain, a
  solid 1 m platform at its centre, large enough for 20 s at 0.2 m/s from the centre).
Each row runs --episodes episodes of --duration s under the episode protocol (--protocol,
gaitnet_sim.protocol: the thesis' terminations and spawn jitter by default), seeds from
(--seed, terrain, command, episode), so a rerun gives the same rows. The command is held
for the whole episode (the controller and the policy both get it, as /cmd_vel gives it to
both nodes).

Measured over the WALK part of each episode (from the controller entering WALK to the
end), from the base pose at every planner tick: v_x and v_y in the heading frame (each
displacement between two ticks rotated by the heading at the first), and w_z as the
unwrapped yaw change over the time. Survival: no failure termination (leaving the void tile
is a time-out, as in the thesis code's evaluation). Where an axis is commanded 0 the table
gives the measured value; elsewhere measured / commanded.

Episodes run --batch side by side on the batched engine; the batches fan out over --workers
processes of --backend (gaitnet_training.fanout), and the driver writes every row, so the
rows do not depend on either. Outputs in OUT: tracking.csv (one row per episode, written as
the batches finish; a rerun with the same OUT skips them), config.json (what must match to
resume), and tracking.md (the table, one line per terrain and command). --doc PATH also
writes the table with its command there (docs/command_tracking.md); an existing file is
replaced only with --force.

--paired-with FOLDER compares the run, episode by episode, with another policy's table on
the same seeds (a tracking folder of the same --seed, --duration and --protocol): per
terrain, the episodes only one of the two survived, with the exact McNemar p-value. It goes
at the end of tracking.md (and --doc). Given with a finished run's own arguments
(`... --out A --paired-with B`), it adds the comparison without running an episode.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from dataclasses import dataclass
import itertools
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from gaitnet_training.fanout import add_arguments, check_backend, fan_out
from gaitnet_training.outputs import append_line, atomic_write_text, csv_line
from gaitnet_training.results_io import discordant, mcnemar_p, paired_rows

TILE_M = 10.0  # m, the void tile's side: 20 s at 0.2 m/s from its centre stays on it
VOID_DENSITY = 0.2
TERRAINS = ('flat', 'voids')
FIELDS = ('terrain', 'vx_cmd', 'vy_cmd', 'wz_cmd', 'episode', 'seed', 'survived', 'reason',
          'time', 'walk_time', 'vx', 'vy', 'wz', 'steps')
TARGET_SURVIVAL = 0.95  # issue #24's target for the default policy on flat ground
TARGET_RATIO = 0.3  # yaw rate and lateral velocity within 30 % of the command


@dataclass(frozen=True)
class Row:
    """One episode of the table."""

    terrain: str
    u: tuple[float, float, float]
    episode: int
    seed: int

    @property
    def key(self) -> tuple[str, str, str, str, int]:
        return (self.terrain, *(f'{c:.2f}' for c in self.u), self.episode)


def terrain_config(kind: str, seed: int) -> Any:
    from gaitnet_sim.terrain import TerrainConfig

    if kind == 'flat':
        return TerrainConfig(kind='flat', seed=seed)
    cfg = TerrainConfig(kind='curriculum', tile_size=TILE_M, max_void_density=VOID_DENSITY,
                        seed=seed)
    return TerrainConfig(kind='curriculum', tile_size=TILE_M, max_void_density=VOID_DENSITY,
                         level=cfg.n_levels - 1, seed=seed)


def row_seed(seed: int, terrain: str, u: tuple[float, float, float], episode: int) -> int:
    ss = np.random.SeedSequence([int(seed), TERRAINS.index(terrain),
                                 *(int(round(c * 1000)) + 1000 for c in u), int(episode)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


class PoseLog:
    """Base pose samples (t, x, y, yaw) of each robot at its planner ticks."""

    def __init__(self, n: int) -> None:
        self.samples: list[list[tuple[float, float, float, float]]] = [[] for _ in range(n)]

    def __call__(self, i: int, k: int, state: Any, hm: Any, status: Any) -> bool:
        self.add(i, state)
        return False  # never stops an episode

    def add(self, i: int, state: Any) -> None:
        from gaitnet_common.geometry import yaw_of

        self.samples[i].append((float(state.time), float(state.base_pos[0]),
                                float(state.base_pos[1]), yaw_of(state.base_quat)))


def measured(samples: list[tuple[float, float, float, float]], since: float
             ) -> tuple[float, float, float, float]:
    """(walk time, v_x, v_y, w_z) over the samples from `since` on (nan without two)."""
    s = np.array([p for p in samples if p[0] + 1e-9 >= since])
    if not math.isfinite(since) or len(s) < 2 or s[-1, 0] <= s[0, 0]:
        return (0.0, math.nan, math.nan, math.nan)
    t, x, y, yaw = s.T
    yaw = np.unwrap(yaw)
    dx, dy = np.diff(x), np.diff(y)
    c, sn = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    span = float(t[-1] - t[0])
    return (span, float(np.sum(c * dx + sn * dy) / span),
            float(np.sum(-sn * dx + c * dy) / span), float((yaw[-1] - yaw[0]) / span))


def run_rows(rows: list[Row], spec: Any, duration: float) -> list[dict[str, Any]]:
    """The rows' episodes side by side on the batched engine, in this process."""
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    from gaitnet_control.batch_controller import BatchController
    from gaitnet_control.controller import ControllerConfig
    from gaitnet_sim.protocol import protocol
    from gaitnet_sim.sim import Go1Sim, SimConfig
    import torch

    from gaitnet_training.evaluation.spec import build_policy
    from gaitnet_training.loop import run_episodes

    torch.set_num_threads(1)
    proto = protocol(spec.protocol)
    sims = [Go1Sim(proto.apply(SimConfig(terrain=terrain_config(r.terrain, r.seed),
                                         episode_duration=duration))) for r in rows]
    policies = [build_policy(spec) for _ in rows]
    ctrl = BatchController(len(rows), ControllerConfig(**spec.controller_overrides()))
    log = PoseLog(len(rows))
    results = run_episodes(sims, ctrl, policies, [np.array(r.u) for r in rows],
                           [r.seed for r in rows], duration,
                           terrains=[terrain_config(r.terrain, r.seed) for r in rows],
                           on_plan=log)
    out = []
    for i, (r, res) in enumerate(zip(rows, results)):
        log.add(i, sims[i].state())  # the end of the episode
        walk, vx, vy, wz = measured(log.samples[i], res.walk_start)
        out.append({'terrain': r.terrain, 'vx_cmd': f'{r.u[0]:.2f}', 'vy_cmd': f'{r.u[1]:.2f}',
                    'wz_cmd': f'{r.u[2]:.2f}', 'episode': r.episode, 'seed': r.seed,
                    'survived': int(res.survived), 'reason': res.reason,
                    'time': f'{res.time:.3f}', 'walk_time': f'{walk:.3f}',
                    'vx': f'{vx:.4f}', 'vy': f'{vy:.4f}', 'wz': f'{wz:.4f}',
                    'steps': res.steps})
    return out


def run_batch(job: tuple[list[Row], Any, float]) -> list[dict[str, Any]]:
    """run_rows of one fan-out item (rows, policy spec, duration)."""
    return run_rows(*job)


def _ratio(measured_values: list[float], cmd: float, unit: str) -> str:
    v = [m for m in measured_values if math.isfinite(m)]
    if not v:
        return 'n/a'
    mean = float(np.mean(v))
    if abs(cmd) < 1e-9:
        return f'{mean:+.3f} {unit}'
    return f'{mean / cmd:.2f} ({mean:+.3f})'


def table(rows: list[dict[str, str]]) -> str:
    """The markdown table: one line per terrain and command."""
    groups: dict[tuple[str, str, str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r['terrain'], r['vx_cmd'], r['vy_cmd'], r['wz_cmd']), []).append(r)
    out = ['| terrain | v_x cmd (m/s) | v_y cmd (m/s) | w_z cmd (rad/s) | survived | '
           'v_x: measured / cmd (m/s) | v_y: measured / cmd (m/s) | '
           'w_z: measured / cmd (rad/s) |', '|---|---|---|---|---|---|---|---|']
    order = sorted(groups, key=lambda g: (TERRAINS.index(g[0]), *(float(x) for x in g[1:])))
    for g in order:
        rs = groups[g]
        k = sum(int(r['survived']) for r in rs)
        axes = [_ratio([float(r[a]) for r in rs], float(c), u)
                for a, c, u in (('vx', g[1], 'm/s'), ('vy', g[2], 'm/s'), ('wz', g[3], 'rad/s'))]
        out.append(f'| {g[0]} | {g[1]} | {g[2]} | {g[3]} | {k}/{len(rs)} | '
                   + ' | '.join(axes) + ' |')
    return '\n'.join(out) + '\n'


def targets(rows: list[dict[str, str]]) -> dict[str, Any]:
    """Issue #24's targets on flat ground: survival >= 95 %, and the yaw rate and lateral
    velocity within 30 % of the command where it is not 0."""
    flat = [r for r in rows if r['terrain'] == 'flat']
    survival = float(np.mean([int(r['survived']) for r in flat])) if flat else math.nan

    def within(axis: str, cmd_key: str) -> tuple[int, int]:
        cells: dict[tuple[str, str, str], list[float]] = {}
        for r in flat:
            if abs(float(r[cmd_key])) > 1e-9 and math.isfinite(float(r[axis])):
                cells.setdefault((r['vx_cmd'], r['vy_cmd'], r['wz_cmd']), []).append(
                    float(r[axis]) / float(r[cmd_key]))
        ok = sum(abs(float(np.mean(v)) - 1.0) <= TARGET_RATIO for v in cells.values())
        return ok, len(cells)

    return {'flat_survival': survival, 'yaw_rows_within': within('wz', 'wz_cmd'),
            'lateral_rows_within': within('vy', 'vy_cmd')}


# The tracking.csv columns an episode pairs on: terrain, command, episode index and seed.
PAIR_COLUMNS = ('terrain', 'vx_cmd', 'vy_cmd', 'wz_cmd', 'episode', 'seed')


def paired(a: list[dict[str, str]], b: list[dict[str, str]]
           ) -> dict[str, tuple[int, int, int]]:
    """Per terrain: (episodes both ran, only `a` survived, only `b` survived). Episodes pair
    on PAIR_COLUMNS: the same terrain, command and episode index, and the same seed."""
    per: dict[str, list[tuple[dict[str, str], bool, bool]]] = {}
    for pair in paired_rows(a, b, key=PAIR_COLUMNS):
        per.setdefault(pair[0]['terrain'], []).append(pair)
    return {terrain: discordant(pairs) for terrain, pairs in per.items()}


def paired_text(name_a: str, name_b: str, folder_b: Path,
                pairs: dict[str, tuple[int, int, int]]) -> str:
    """The lines of --paired-with (terrains in TERRAINS order)."""
    head = f'\nPaired by seed with `{name_b}` ({folder_b}): '
    if not pairs:
        return head + 'no episode of the two runs pairs.\n'
    lines = [head + 'episodes only one of the two survived.\n',
             f'| terrain | episodes both ran | only this run (`{name_a}`) | only '
             f'{folder_b.name} (`{name_b}`) | McNemar p |', '|---|---|---|---|---|']
    for t in (t for t in TERRAINS if t in pairs):
        n, only_a, only_b = pairs[t]
        lines.append(f'| {t} | {n} | {only_a} | {only_b} | {mcnemar_p(only_a, only_b):.3g} |')
    return '\n'.join(lines) + '\n'


def read_rows(folder: Path) -> list[dict[str, str]]:
    """The finished rows of a tracking folder's tracking.csv."""
    with (folder / 'tracking.csv').open(newline='') as f:
        return [r for r in csv.DictReader(f) if r.get('steps')]


# What two tracking runs must share for their episodes to pair (config.json keys).
PAIRED_KEYS = ('seed', 'duration', 'tile_m', 'void_density')


def paired_folder(folder: Path, out: Path, config: dict[str, Any]
                  ) -> tuple[str, list[dict[str, str]]]:
    """The policy name and rows of the tracking folder `folder`, checked to pair with the run
    of `config` into `out`; ValueError says why it cannot."""
    if folder.resolve() == out.resolve():
        raise ValueError("it is this run's own --out")
    if not (folder / 'config.json').is_file() or not (folder / 'tracking.csv').is_file():
        raise ValueError('not a tracking folder (no config.json or no tracking.csv)')
    try:
        cfg = json.loads((folder / 'config.json').read_text())
        mine = {k: config[k] for k in PAIRED_KEYS} | {'protocol': config['policy']['protocol']}
        theirs = {k: cfg[k] for k in PAIRED_KEYS} | {'protocol': cfg['policy']['protocol']}
        name = str(cfg['policy']['name'])
        rows = read_rows(folder)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'unreadable ({exc!r})') from None
    if rows and (lost := [k for k in (*PAIR_COLUMNS, 'survived') if k not in rows[0]]):
        raise ValueError(f'its tracking.csv has no {", ".join(lost)} column')
    differ = [f'{k} {theirs[k]} (this run: {mine[k]})' for k in mine if theirs[k] != mine[k]]
    if differ:
        raise ValueError(f'its {", ".join(differ)} differs: the episodes would not pair')
    return name, rows


def build_parser() -> argparse.ArgumentParser:
    from gaitnet_sim.protocol import PROTOCOLS

    from gaitnet_training.evaluation.spec import DEFAULT_SEED_SET, NAMED_POLICIES
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--policy', required=True,
                   help=f'{", ".join(NAMED_POLICIES)}, or a checkpoint .pt path')
    p.add_argument('--costmap', default='', help='cost-map checkpoint (default models/)')
    p.add_argument('--gaitnet', default='', help='GaitNet checkpoint (default models/)')
    p.add_argument('--vx', default='0,0.1,0.2', help='forward commands, m/s (0,0.1,0.2)')
    p.add_argument('--vy', default='0,0.1,-0.1', help='lateral commands, m/s (0,0.1,-0.1)')
    p.add_argument('--wz', default='0,0.3,-0.3', help='yaw-rate commands, rad/s (0,0.3,-0.3)')
    p.add_argument('--terrains', default=','.join(TERRAINS),
                   help=f'comma-separated of {", ".join(TERRAINS)} (default both)')
    p.add_argument('--episodes', type=int, default=10, help='episodes per row (10)')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--protocol', choices=tuple(PROTOCOLS), default='thesis',
                   help='terminations and spawn jitter (gaitnet_sim.protocol; thesis)')
    p.add_argument('--seed', default=DEFAULT_SEED_SET, metavar='NAME|N',
                   help='run seed: a set of evaluation.spec.SEED_SETS or an integer '
                        f'(default {DEFAULT_SEED_SET})')
    p.add_argument('--batch', type=int, default=27, help='episodes side by side (27)')
    p.add_argument('--out', required=True, help='output folder (resumed if it exists)')
    add_arguments(p, 'the batches run', 'the rows are')
    p.add_argument('--doc', default='', help='also write the table here (e.g. '
                   'docs/command_tracking.md)')
    p.add_argument('--force', action='store_true', help='replace an existing --doc file')
    p.add_argument('--paired-with', default='', metavar='FOLDER',
                   help="another policy's tracking folder (same --seed, --duration and "
                        '--protocol): the episodes only one of the two survived, per terrain')
    return p


def main(argv: list[str] | None = None) -> int:
    from gaitnet_training.evaluation.spec import (
        UsageError,
        parse_floats,
        resolve_policy,
        run_seed,
        seed_set_name,
    )
    p = build_parser()
    a = p.parse_args(argv)
    try:
        seed = run_seed(a.seed)
        axes = [parse_floats(getattr(a, k), k) for k in ('vx', 'vy', 'wz')]
        spec = resolve_policy(a.policy, a.costmap, a.gaitnet)
    except UsageError as exc:
        p.error(str(exc))
    terrains = [t for t in a.terrains.split(',') if t]
    if not terrains or any(t not in TERRAINS for t in terrains):
        p.error(f'--terrains: each of {", ".join(TERRAINS)}, got {a.terrains!r}')
    if any(abs(v) > 0.2 + 1e-9 for v in (*axes[0], *axes[1])) or any(
            abs(w) > 0.4 + 1e-9 for w in axes[2]):
        p.error('commands beyond the thesis range (|v| <= 0.2 m/s, |w_z| <= 0.4 rad/s)')
    if a.episodes < 1 or a.batch < 1 or a.workers < 1 or not 0 < a.duration < math.inf:
        p.error('--episodes, --batch and --workers must be >= 1 and --duration > 0')
    if (why := check_backend(a.backend, a.ray_address)) is not None:
        p.error(why)
    doc = Path(a.doc) if a.doc else None
    if doc is not None and doc.exists() and not a.force:
        p.error(f'--doc {doc} exists: pass --force to replace it')
    spec = dataclasses.replace(spec.with_overlap_min_speed(None).with_controller(None, None),
                               protocol=a.protocol)

    from gaitnet_training.evaluation.report import git_commit
    from gaitnet_training.evaluation.spec import checkpoint_digests
    out = Path(a.out)
    config = {'policy': spec.to_dict(), 'checkpoints': checkpoint_digests(spec),
              'duration': a.duration, 'seed': seed, 'tile_m': TILE_M,
              'void_density': VOID_DENSITY}
    other = Path(a.paired_with) if a.paired_with else None
    if other is not None:
        try:
            name_b, rows_b = paired_folder(other, out, config)
        except ValueError as exc:
            p.error(f'--paired-with {other}: {exc}')
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / 'config.json'
    if cfg_path.is_file():
        if json.loads(cfg_path.read_text()) != config:
            print(f'track_commands.py: error: {out} holds another run ({cfg_path}); use '
                  'another --out', file=sys.stderr)
            return 2
    else:
        atomic_write_text(cfg_path, json.dumps(config, indent=1) + '\n')
    csv_path = out / 'tracking.csv'
    done: list[dict[str, str]] = []
    if csv_path.is_file():
        done = read_rows(out)
    have = {(r['terrain'], r['vx_cmd'], r['vy_cmd'], r['wz_cmd'], int(r['episode']))
            for r in done}
    todo = [Row(t, u, e, row_seed(seed, t, u, e)) for t in terrains
            for u in itertools.product(*axes) for e in range(a.episodes)]
    todo = [r for r in todo if r.key not in have]
    t0 = time.perf_counter()
    with csv_path.open('a', newline='') as f:
        if not done and f.tell() == 0:
            append_line(f, ','.join(FIELDS) + '\n')
        jobs = [(todo[i:i + a.batch], spec, a.duration) for i in range(0, len(todo), a.batch)]
        results = fan_out(run_batch, jobs, a.workers, a.backend, a.ray_address,
                          ordered=True)  # rows in the same order whatever ran them
        try:
            for rows in results:
                for row in rows:
                    append_line(f, csv_line(row, FIELDS))
                    done.append({k: str(v) for k, v in row.items()})
                print(f'track_commands.py: {len(done)} episodes '
                      f'({time.perf_counter() - t0:.0f} s)', flush=True)
        finally:
            results.close()
    text = table(done)
    goal = targets(done)
    command = 'python training/track_commands.py ' + ' '.join(
        argv if argv is not None else sys.argv[1:])
    head = (f'Command tracking of `{spec.name}` ({a.protocol} protocol, '
            f'{seed_set_name(seed)} seeds, {a.episodes} episodes of {a.duration:g} s per row, '
            f'table written at commit {git_commit()}):\n\n    {command}\n\n')
    tail = (f'\nFlat ground: survival {100 * goal["flat_survival"]:.1f} % (target >= 95 %); '
            f'yaw rate within 30 % of the command in {goal["yaw_rows_within"][0]} of '
            f'{goal["yaw_rows_within"][1]} rows, lateral velocity in '
            f'{goal["lateral_rows_within"][0]} of {goal["lateral_rows_within"][1]}.\n')
    if other is not None:
        tail += paired_text(spec.name, name_b, other, paired(done, rows_b))
    atomic_write_text(out / 'tracking.md', head + text + tail)
    if doc is not None:
        atomic_write_text(doc, '# Command tracking\n\nGenerated by training/track_commands.py '
                          '(gaitnet_training.command_tracking; its docstring gives the method: '
                          'rows, terrains, how velocities are measured).\n\n'
                          + head + text + tail)
    print(text + tail, end='')
    return 0


__all__ = ['FIELDS', 'TERRAINS', 'main', 'measured', 'paired', 'table', 'targets']
