"""Behaviour-cloning warm start for GaitNet: imitate the scripted crawl through the candidates.

Not in the thesis (it trains GaitNet from scratch with PPO on ~35 M decisions, ~1000x this
machine's budget). Here the actor first imitates this project's scripted crawl planner
(gaitnet_planner.scripted_policy, 70 % grid survival) *through GaitNet's own candidate set*:

    per planner tick: x_g, cost maps -> candidates (noise as deployed), the scripted
    planner's footstep -> label = the candidate of that leg nearest to its (dx, dy), or
    the no-action row when it does not step (or no candidate of its leg is left)
    -> the teacher executes that candidate (not its own footstep), so the episodes show
    the states GaitNet's choices lead to.

Training: cross-entropy of the masked logits against the label + duration MSE (s^2,
weight --duration-weight) on step labels; x_g normalisation from the data. The result is a
GaitNet checkpoint (same format as train_ppo.py --export) that the planner loads and that
`train_ppo.py --init` fine-tunes with PPO.

    python training/pretrain_bc.py --episodes 120 --out runs/bc            # collect + train
    python training/pretrain_bc.py --out runs/bc --train-only             # retrain on data
    python training/pretrain_bc.py --smoke --out /tmp/bc_smoke             # seconds
    python training/pretrain_bc.py --commands thesis --seed 5000 --collect-only --out runs/bc

Episodes (--commands): 'strip', the evaluation's strip terrain with void densities U{0..0.4}
and one forward command U(0.05, 0.2) m/s; or 'thesis', a void tile (TILE_M square, the same
densities) with one command drawn from the thesis' A.3 ranges (gaitnet_training.env
.CommandConfig: v_x, v_y U(-0.2, 0.2) m/s, w_z U(-0.4, 0.4) rad/s, 5 % zero), held for the
episode. Seeds from --seed (disjoint from evaluate.py's episode seeds, which are hashes of the
grid point); the sim runs --protocol's terminations and spawn jitter (gaitnet_sim.protocol;
collections before 2026-12-24 ran the `project` protocol, the sim's defaults). One OUT may
hold episodes of several collections (--collect-only adds one without training; each entry
of episodes.json records its command, terrain, protocol, student, --seed and the sha256
prefix of its --costmap net), and the model card lists the collection commands. Collection is
resumable: episodes already in OUT/demos.npz are kept and skipped, and a recorded episode of
another collection (another terrain, command, protocol or student under the same seed) stops
the run. One OUT holds one cost-map net's candidates: collecting into it or training on it
(--train-only) with another --costmap is refused. It runs on
--workers processes of --backend (gaitnet_training.fanout: a local process pool, or Ray
actors with --backend ray, on a local instance or the cluster of --ray-address); the driver
writes every episode, in the plan's order, so demos.npz is the same whichever ran it. Each
process runs batches of up to --robots episodes side by side on the batched engine
(gaitnet_training.loop.run_episodes, which gives each the episode it would have alone);
--max-minutes is checked between batches. An existing checkpoint (OUT/<name>.pt, its card)
or --export file is not overwritten without --force; the check runs before any collection.
Progress bars over the collection episodes and the training epochs draw on stderr when it is
a terminal (--no-progress: none); the per-episode and per-epoch log lines go to stdout
either way.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, fields, replace
import functools
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

os.environ.setdefault('OMP_NUM_THREADS', '1')

from gaitnet_common.constants import SWING_DURATION_RANGE
import numpy as np
import torch

from gaitnet_training.fanout import add_arguments, check_backend, fan_out
from gaitnet_training.outputs import atomic_write_text, refuse_existing
from gaitnet_training.progress import progress_bar, say

DENSITIES = tuple(round(0.05 * i, 2) for i in range(9))
COMMAND_PLANS = ('strip', 'thesis')
# m, side of the void tile of --commands thesis: 20 s at 0.25 m/s from its centre stays on
# it; a faster diagonal command reaches the solid border around the tile
TILE_M = 10.0


@dataclass
class BCArgs:
    out: str
    episodes: int = 120  # demonstration episodes
    duration: float = 20.0  # s per episode
    seed: int = 1000
    top_k: int = 16  # candidates per leg (thesis code 16, text 8)
    noise_std: float = 0.05  # cost-map noise while collecting (as deployed)
    costmap: str = ''  # '' = models/costmap.pt
    ablate_cost: bool = False
    fixed_duration: float | None = None
    epochs: int = 20
    batch: int = 512
    lr: float = 1e-3
    duration_weight: float = 400.0  # on (s)^2: 0.02 s error ~ 0.16 nats
    val_fraction: float = 0.1
    train_only: bool = False
    collect_only: bool = False  # collect into OUT, train nothing
    name: str = ''  # checkpoint name in OUT ('' = bc, bc_cost_ablated, bc_duration_ablated)
    export: str = ''  # also write the checkpoint + planner model card here
    threads: int = 2  # torch threads for training
    teacher: str = 'crawl'  # scripted pattern imitated: 'crawl' or 'free' (acyclic)
    workers: int = 1  # collection processes (or Ray actors with --backend ray)
    export_from: str = ''  # skip training: export this checkpoint (with --export)
    smoke: bool = False
    max_minutes: float = 0.0  # collection wall budget (0 = none)
    # DAgger: a GaitNet checkpoint that executes its own (argmax) choices while the teacher
    # only labels the states it reaches; '' = the teacher executes its labels.
    student: str = ''
    # Which candidate of the teacher's leg is the label: 'nearest' to the teacher's own
    # foothold, or 'cost' = the lowest-cost one (the teacher picks the leg and when, the cost
    # map picks where, as the single-leg baseline does).
    foothold: str = 'nearest'
    # The episodes' commands and terrain: 'strip' (forward speed on the void strip) or
    # 'thesis' (an A.3 command on a void tile); see the module docstring.
    commands: str = 'strip'
    protocol: str = 'thesis'  # terminations and spawn jitter (gaitnet_sim.protocol)
    robots: int = 16  # episodes side by side in one process (the batched engine)


class Teacher:
    """Scripted planner labels mapped onto GaitNet candidates; records every decision."""

    def __init__(self, costmap: Any, cand_cfg: Any, pattern: str = 'crawl',
                 student: Any | None = None, foothold: str = 'nearest') -> None:
        from gaitnet_planner.networks import CostMapInference, GaitNetActorInference
        from gaitnet_planner.scripted import ScriptedConfig
        from gaitnet_planner.scripted_policy import ScriptedPolicy

        self.costmap = CostMapInference(costmap.eval())
        self.cfg = cand_cfg
        # DAgger: the student's argmax choice is executed, the teacher's is the label.
        self.student = None if student is None else GaitNetActorInference(student.eval())
        self.duration_range = SWING_DURATION_RANGE if student is None else (
            student.cfg.duration_min, student.cfg.duration_max)
        self.agreed: list[bool] = []  # per record: the student chose the label
        self.foothold = foothold
        self.expert = ScriptedPolicy(ScriptedConfig(pattern=pattern))
        self.records: list[tuple[np.ndarray, ...]] = []
        self.times: list[float] = []
        self.match_dist: list[float] = []
        self.unmatched = 0
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        self.rng = np.random.default_rng([int(seed or 0), 7])

    def decide(self, state: Any, hm: Any, u: np.ndarray, in_swing: np.ndarray) -> Any:
        from gaitnet_common.constants import NO_ACTION, XC_DIM
        from gaitnet_planner.candidates import make_candidates
        from gaitnet_planner.decision import Decision
        from gaitnet_planner.observations import build_xg
        from gaitnet_planner.policies import footstep_from_choice

        xg = build_xg(state, u)
        maps = self.costmap(xg[:XC_DIM])
        cands = make_candidates(maps, hm, in_swing, self.rng, self.cfg)
        feats = cands.features()
        expert = self.expert.decide(state, hm, u, in_swing).action
        label = int(np.flatnonzero(cands.noaction)[0])
        duration = 0.0
        if expert.leg != NO_ACTION:
            rows = np.flatnonzero((cands.legs == expert.leg) & ~cands.noaction)
            if rows.size:
                d = np.hypot(cands.dx[rows] - expert.dx, cands.dy[rows] - expert.dy)
                pick = np.argmin(cands.cost[rows] if self.foothold == 'cost' else d)
                label = int(rows[pick])
                duration = float(expert.duration)
                self.match_dist.append(float(d[pick]))
            else:
                self.unmatched += 1
        self.times.append(float(state.time))
        self.records.append((xg.astype(np.float32), feats.astype(np.float32),
                             cands.noaction.copy(), np.int64(label), np.float32(duration)))
        chosen, run_duration = label, duration
        if self.student is not None:
            noaction = cands.noaction[None]
            logits, durations = self.student.outputs(xg[None], feats[None], noaction)
            index, dur, _ = self.student.choose(logits, durations, noaction)
            chosen, run_duration = int(index[0]), float(dur[0])
            self.agreed.append(chosen == label)
        action = footstep_from_choice(cands, chosen, run_duration,
                                      duration_range=self.duration_range)
        k = cands.legs.shape[0]
        return Decision(action, cands, maps, np.zeros(k, np.float32),
                        np.zeros(k, np.float32), chosen, xg[:XC_DIM])


@dataclass(frozen=True)
class Episode:
    """One planned demonstration episode."""

    seed: int
    void_density: float
    u: tuple[float, float, float]  # the command held for the episode: v_x, v_y (m/s), w_z
    terrain: str  # 'strip' or 'tile'

    def terrain_config(self) -> Any:
        from gaitnet_sim.terrain import TerrainConfig

        if self.terrain == 'strip':
            return TerrainConfig(kind='strip', void_density=self.void_density, seed=self.seed)
        top = TerrainConfig(kind='curriculum').n_levels - 1  # the level at max_void_density
        return TerrainConfig(kind='curriculum', tile_size=TILE_M, level=top,
                             max_void_density=self.void_density, seed=self.seed)


def episode_plan(args: BCArgs) -> list[Episode]:
    """--episodes episodes from --seed on: the same plan for the same arguments."""
    if args.commands == 'strip':
        rng = np.random.default_rng(args.seed)
        return [Episode(args.seed + i, float(rng.choice(DENSITIES)),
                        (float(rng.uniform(0.05, 0.2)), 0.0, 0.0), 'strip')
                for i in range(args.episodes)]
    from gaitnet_training.env import CommandConfig

    a3 = CommandConfig()
    rng = np.random.default_rng([args.seed, 3])
    plan = []
    for i in range(args.episodes):
        density = float(rng.choice(DENSITIES))
        u = tuple(float(rng.uniform(*r)) for r in (a3.vx_range, a3.vy_range, a3.wz_range))
        if rng.random() < a3.zero_probability:
            u = (0.0, 0.0, 0.0)
        plan.append(Episode(args.seed + i, density, u, 'tile'))
    return plan


COLLECT: dict[str, Any] = {}


def _init_collector(args: BCArgs) -> None:
    """This process's cost-map net and candidate settings for collect_episodes (its sims
    are made as the batches need them)."""
    from gaitnet_planner.candidates import CandidateConfig
    from gaitnet_planner.checkpoints import default_model_path, load_costmap

    torch.set_num_threads(1)
    COLLECT['args'] = args
    COLLECT['costmap'] = load_costmap(args.costmap or default_model_path('costmap'))
    COLLECT['cfg'] = CandidateConfig(top_k=args.top_k, noise=True, noise_std=args.noise_std)
    COLLECT['sims'] = []
    COLLECT['student'] = None
    if args.student:
        from gaitnet_planner.checkpoints import load_gaitnet

        COLLECT['student'] = load_gaitnet(args.student)


def collect_episodes(plans: tuple[Episode, ...]
                     ) -> list[tuple[dict[str, np.ndarray] | None, dict[str, Any]]]:
    """Demonstration episodes side by side (in an initialised process): per episode its WALK
    decisions and its log entry, in the order of `plans`."""
    from gaitnet_control.batch_controller import BatchController
    from gaitnet_control.controller import ControllerConfig
    from gaitnet_sim.protocol import protocol
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig

    from gaitnet_training.loop import run_episodes

    args = COLLECT['args']
    sims = COLLECT['sims']
    while len(sims) < len(plans):
        sims.append(Go1Sim(protocol(args.protocol).apply(SimConfig(
            terrain=TerrainConfig(kind='strip'), episode_duration=args.duration))))
    teachers = [Teacher(COLLECT['costmap'], COLLECT['cfg'], args.teacher, COLLECT['student'],
                        args.foothold) for _ in plans]
    results = run_episodes(sims[:len(plans)], BatchController(len(plans), ControllerConfig()),
                           teachers, [np.array(p.u) for p in plans], [p.seed for p in plans],
                           args.duration, terrains=[p.terrain_config() for p in plans])
    return [_episode_record(args, p, t, r) for p, t, r in zip(plans, teachers, results)]


def _episode_record(args: BCArgs, plan: Episode, teacher: Teacher, r: Any
                    ) -> tuple[dict[str, np.ndarray] | None, dict[str, Any]]:
    # Only the decisions in WALK: before it the controller rejects every footstep (the
    # PPO environment gives no decisions there either).
    walking = [math.isfinite(r.walk_start) and t >= r.walk_start for t in teacher.times]
    recs = [rec for rec, w in zip(teacher.records, walking) if w]
    arrays = None
    if recs:
        cols = list(zip(*recs))
        arrays = {'xg': np.stack(cols[0]), 'cand': np.stack(cols[1]),
                  'noaction': np.stack(cols[2]), 'label': np.array(cols[3]),
                  'duration': np.array(cols[4]), 'episode': np.full(len(recs), plan.seed)}
    entry = {'seed': plan.seed, 'void_density': plan.void_density, 'speed': plan.u[0],
             'command': list(plan.u), 'terrain': plan.terrain, 'protocol': args.protocol,
             'survived': r.survived, 'reason': r.reason, 'time': r.time,
             'distance': r.distance, 'steps': r.steps, 'decisions': len(recs),
             'match_median_m': float(np.median(teacher.match_dist))
             if teacher.match_dist else math.nan,
             'unmatched': teacher.unmatched,
             'wall_s': r.wall_time}  # the batch's wall time shared out over its episodes
    if args.student:  # who drove, and how often the student did what the teacher labels
        entry['student'] = args.student
        agreed = [a for a, w in zip(teacher.agreed, walking) if w]
        entry['agreement'] = float(np.mean(agreed)) if agreed else math.nan
    return arrays, entry


def collect(args: BCArgs, out: Path) -> dict[str, Any]:
    path = out / 'demos.npz'
    data: dict[str, list[np.ndarray]] = {k: [] for k in ('xg', 'cand', 'noaction', 'label',
                                                          'duration', 'episode')}
    log: list[dict[str, Any]] = []
    if path.is_file():
        old = np.load(path)
        for k in data:
            data[k] = [old[k]]
        log = json.loads((out / 'episodes.json').read_text())
        if log and log[0].get('teacher', 'crawl') != args.teacher:
            raise SystemExit(f'pretrain_bc.py: error: {out} holds {log[0].get("teacher")!r} '
                             f'demonstrations, not --teacher {args.teacher!r}')
        if log and log[0].get('foothold', 'nearest') != args.foothold:
            raise SystemExit(f'pretrain_bc.py: error: {out} holds --foothold '
                             f'{log[0].get("foothold", "nearest")!r} demonstrations, not '
                             f'{args.foothold!r}')
    digest = check_costmap(log, args, out)
    recorded = {int(e['seed']): e for e in log}
    plan = episode_plan(args)
    for ep in plan:  # a recorded seed must be this plan's episode, else it is not resumed
        if ep.seed in recorded and (why := differs(recorded[ep.seed], ep, args)):
            raise SystemExit(f'pretrain_bc.py: error: {out} holds episode {ep.seed} of '
                             f'another collection ({why}); pass other --seed values or '
                             'another --out')
    todo = [ep for ep in plan if ep.seed not in recorded]
    # Batches of --robots, smaller when that leaves a worker idle; the episodes are the
    # same whatever the batch (run_episodes).
    size = max(1, min(args.robots, math.ceil(len(todo) / max(1, args.workers))))
    batches = [tuple(todo[i:i + size]) for i in range(0, len(todo), size)]
    t0 = time.perf_counter()
    bar = progress_bar(no_progress(args), total=len(todo), unit='ep', desc='collect')
    # In the plan's order whichever backend ran them: demos.npz does not depend on it.
    results = fan_out(collect_episodes, batches, args.workers, getattr(args, 'backend', 'mp'),
                      getattr(args, 'ray_address', None),
                      init=_init_collector, initargs=(args,), ordered=True,
                      identity=functools.partial(collector_identity, args))
    try:
        for batch in results:
            for arrays, entry in batch:
                entry.update(teacher=args.teacher, foothold=args.foothold,
                             plan_seed=args.seed, commands=args.commands, costmap=digest)
                if arrays is not None:
                    for k, v in arrays.items():
                        data[k].append(v)
                log.append(entry)
                cmd = ', '.join(f'{c:.2f}' for c in entry['command'])
                say(bar, f'episode {entry["seed"]}: {entry["terrain"]} density '
                         f'{entry["void_density"]:.2f} command ({cmd}) -> {entry["reason"]} '
                         f'at {entry["time"]:.1f} s, {entry["steps"]} steps, match '
                         f'{entry["match_median_m"]:.3f} m')
                bar.update()
            np.savez_compressed(path.with_suffix('.tmp.npz'),
                                **{k: np.concatenate(v) for k, v in data.items()})
            path.with_suffix('.tmp.npz').replace(path)
            atomic_write_text(out / 'episodes.json', json.dumps(log, indent=1))
            # checked between batches: a batch is kept whole
            if args.max_minutes > 0 and time.perf_counter() - t0 > 60 * args.max_minutes:
                bar.write('collection: wall budget reached; rerun to resume', file=sys.stderr)
                break
    finally:
        results.close()  # stops the workers; their unfinished batches are lost
        bar.close()
    return dict(log_stats(log), decisions=int(sum(e['decisions'] for e in log)))


def costmap_digest(args: BCArgs) -> str:
    """The first 12 hex digits of the sha256 of the cost-map net --costmap names."""
    from gaitnet_planner.checkpoints import default_model_path, file_digest

    return file_digest(args.costmap or default_model_path('costmap'))[:12]


def check_costmap(log: list[dict[str, Any]], args: BCArgs, out: Path) -> str:
    """--costmap's digest (costmap_digest), once the demonstrations in `log` are known to be
    labelled through that net: SystemExit otherwise, since their candidates would not be the
    ones the trained policy sees. An entry without the field predates it and is not checked
    (a warning says so when the folder gets stamped entries beside it)."""
    from gaitnet_planner.checkpoints import default_model_path, find_model

    recorded = sorted({e['costmap'] for e in log if e.get('costmap')})
    want = costmap_digest(args)
    if recorded and recorded != [want]:
        given = (f'--costmap {args.costmap}' if args.costmap else
                 f'the default {default_model_path("costmap")}')
        if len(recorded) > 1:
            fix = 'it mixes cost-map nets: collect again into another --out'
        else:
            net = find_model(recorded[0], 'costmap*.pt')
            fix = (f'pass --costmap {net}' if net is not None else
                   'pass the --costmap of that sha256 prefix')
            fix += '' if args.train_only else ', or collect into another --out'
        raise SystemExit(f'pretrain_bc.py: error: {out} holds demonstrations labelled through '
                         f'the cost-map net of sha256 prefix {", ".join(recorded)}, not '
                         f'{want} ({given}); {fix}')
    if log and not args.train_only and any(not e.get('costmap') for e in log):
        print(f'pretrain_bc.py: warning: {out} holds episodes that predate the cost-map record; '
              f'they are not checked against {want}', file=sys.stderr)
    return want


def differs(entry: dict[str, Any], ep: Episode, args: BCArgs) -> str:
    """Why a recorded episode is not episode `ep` of this collection ('' when it is). An
    entry without a field predates it: strip terrain, the project protocol."""
    checks = (('terrain', entry.get('terrain', 'strip'), ep.terrain),
              ('protocol', entry.get('protocol', 'project'), args.protocol),
              ('student', entry.get('student', ''), args.student))
    for name, have, want in checks:
        if have != want:
            return f'{name} {have!r}, not {want!r}'
    if 'command' in entry and not np.allclose(entry['command'], ep.u, rtol=0, atol=1e-12):
        return f'command {entry["command"]}, not {list(ep.u)}'
    return ''


def collector_identity(args: BCArgs) -> dict[str, Any]:
    """What every Ray worker must share with the driver: the commit and the cost-map net
    (and the student of DAgger)."""
    from gaitnet_planner.checkpoints import file_digest

    from gaitnet_training.evaluation.report import git_commit

    nets = {'costmap': costmap_digest(args)}
    if args.student:
        nets['student'] = file_digest(args.student)[:12]
    return {'commit': git_commit(), 'checkpoints': nets}


def collections(log: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The collection commands an episodes.json log came from, in the order they were first
    recorded: entries that name their --seed (plan_seed) group by it; older ones by runs of
    consecutive seeds with the same commands, protocol and student."""
    runs: list[dict[str, Any]] = []
    planned: dict[tuple, dict[str, Any]] = {}  # (--seed, kind) -> its run
    for e in log:
        kind = {'commands': e.get('commands', 'thesis' if e.get('terrain') == 'tile'
                                  else 'strip'),
                'protocol': e.get('protocol', 'project'), 'student': e.get('student', ''),
                'teacher': e.get('teacher', 'crawl'), 'foothold': e.get('foothold', 'nearest')}
        seed = int(e['seed'])
        if 'plan_seed' in e:
            key = (int(e['plan_seed']), *kind.values())
            if key not in planned:
                runs.append(planned.setdefault(key, dict(kind, seed=key[0], episodes=0)))
            run = planned[key]
            run['episodes'] = max(run['episodes'], seed - run['seed'] + 1)
            continue
        last = runs[-1] if runs else None
        if last and all(last is not r for r in planned.values()) \
                and all(last[k] == v for k, v in kind.items()) \
                and seed == last['seed'] + last['episodes']:
            last['episodes'] += 1
        else:
            runs.append(dict(kind, seed=seed, episodes=1))
    return runs


def collection_command(run: dict[str, Any], costmap: str = '') -> str:
    """The pretrain_bc.py line of one entry of collections() (`costmap`: its --costmap,
    '' for the default net)."""
    student = f' --student {run["student"]}' if run['student'] else ''
    net = f' --costmap {costmap}' if costmap else ''
    return (f'`python training/pretrain_bc.py --teacher {run["teacher"]} --foothold '
            f'{run["foothold"]} --commands {run["commands"]} --protocol {run["protocol"]} '
            f'--seed {run["seed"]} --episodes {run["episodes"]}{student}{net} --collect-only '
            '--out OUT`')


def costmap_option(costmap: str) -> str:
    """--costmap as a reproduce line gives it: '' for the default net, a net of the
    package's model directories by its path in the source tree (not this machine's install
    path), any other file as given."""
    from gaitnet_planner.checkpoints import model_dirs

    if not costmap:
        return ''
    path = Path(costmap).resolve()
    if any(path.parent == d.resolve() for d in model_dirs()):
        return f'ros2_ws/src/gaitnet_planner/models/{path.name}'
    return costmap


def log_stats(log: list[dict[str, Any]]) -> dict[str, Any]:
    """Episode counts, survival of the teacher-driven and the student-driven (DAgger)
    episodes, and the collection's worker time (the per-episode wall times summed) of an
    episodes.json log."""
    taught = [e for e in log if not e.get('student')]
    dagger = [e for e in log if e.get('student')]
    stats: dict[str, Any] = {
        'episodes': len(log),
        'teacher_survival': float(np.mean([e['survived'] for e in taught])) if taught else 0.0,
        'collection_wall_s': float(sum(e['wall_s'] for e in log)),
        # episodes per terrain ('strip': forward commands, 'tile': A.3 commands) and
        # protocol (an entry without one predates --protocol: 'project')
        'terrains': {k: sum(e.get('terrain', 'strip') == k for e in log)
                     for k in sorted({e.get('terrain', 'strip') for e in log})},
        'protocols': sorted({e.get('protocol', 'project') for e in log}),
        'collections': collections(log),
        'foothold': log[0].get('foothold', 'nearest') if log else 'nearest'}
    if dagger:
        stats.update(dagger_episodes=len(dagger),
                     student=sorted({'/'.join(Path(e['student']).parts[-2:])
                                     for e in dagger}),
                     student_survival=float(np.mean([e['survived'] for e in dagger])),
                     agreement=float(np.mean([e['agreement'] for e in dagger])))
    return stats


def train(args: BCArgs, out: Path, stats: dict[str, Any]) -> Path:
    from gaitnet_planner.checkpoints import default_model_path, file_digest, save_checkpoint
    from gaitnet_planner.networks import GaitNetActorCritic, GaitNetConfig, GaitNetObs

    torch.set_num_threads(max(1, args.threads))
    torch.manual_seed(args.seed)
    d = np.load(out / 'demos.npz')
    xg, cand = torch.from_numpy(d['xg']), torch.from_numpy(d['cand'])
    noaction, label = torch.from_numpy(d['noaction']), torch.from_numpy(d['label'])
    dur = torch.from_numpy(d['duration'])
    episodes = d['episode']
    ids = np.unique(episodes)
    rng = np.random.default_rng(args.seed)
    val_ids = rng.choice(ids, max(1, int(round(args.val_fraction * len(ids)))), replace=False)
    is_val = torch.from_numpy(np.isin(episodes, val_ids))
    cfg = GaitNetConfig(top_k=args.top_k, ablate_cost=args.ablate_cost,
                        fixed_duration=args.fixed_duration)
    model = GaitNetActorCritic(cfg)
    tr = ~is_val
    model.set_normalization(xg[tr].mean(0), xg[tr].std(0), min_std=0.05)
    opt = torch.optim.AdamW(model.actor.parameters(), lr=args.lr, weight_decay=1e-4)
    step_rows = ~noaction.gather(1, label[:, None]).squeeze(1)

    def losses(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        obs = GaitNetObs(xg[idx], cand[idx], noaction[idx])
        logits, duration = model.actor_outputs(obs)
        dist = model.make_distribution(logits, duration, obs.noaction)
        ce = -dist.log_probs.gather(1, label[idx, None]).squeeze(1)
        chosen = duration.gather(1, label[idx, None]).squeeze(1)
        step = step_rows[idx]
        mse = ((chosen - dur[idx]) ** 2 * step).sum() / step.sum().clamp_min(1)
        acc = (dist.logits.argmax(1) == label[idx]).float()
        return ce.mean(), mse, acc

    train_idx = torch.nonzero(tr).squeeze(1)
    val_idx = torch.nonzero(is_val).squeeze(1)
    best = (math.inf, None, {})
    history = []
    bar = progress_bar(no_progress(args), total=args.epochs, unit='epoch', desc='train')
    for epoch in range(args.epochs):
        model.train()
        perm = train_idx[torch.randperm(len(train_idx))]
        for i in range(0, len(perm), args.batch):
            ce, mse, _ = losses(perm[i:i + args.batch])
            loss = ce + (0.0 if args.fixed_duration else args.duration_weight) * mse
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.actor.parameters(), 1.0)
            opt.step()
        model.eval()
        with torch.no_grad():
            ce, mse, acc = losses(val_idx)
            vstep = step_rows[val_idx]
            step_acc = float(acc[vstep].mean()) if vstep.any() else math.nan
            noact_acc = float(acc[~vstep].mean()) if (~vstep).any() else math.nan
        m = {'epoch': epoch + 1, 'val_ce': float(ce), 'val_duration_rmse_s': float(mse.sqrt()),
             'val_accuracy': float(acc.mean()), 'val_step_accuracy': step_acc,
             'val_noaction_accuracy': noact_acc}
        history.append(m)
        if float(ce) < best[0]:
            best = (float(ce), {k: v.clone() for k, v in model.state_dict().items()}, m)
        say(bar, f'epoch {epoch + 1}: val ce {float(ce):.3f} acc {float(acc.mean()):.3f} '
                 f'(steps {step_acc:.3f}, no-action {noact_acc:.3f}) duration rmse '
                 f'{float(mse.sqrt()):.4f} s')
        bar.update()
    bar.close()
    model.load_state_dict(best[1])
    name = checkpoint_name(args)
    # One history per checkpoint name: several nets trained on one folder's demonstrations
    # keep theirs apart.
    atomic_write_text(out / f'{name}_history.json', json.dumps(history, indent=1))
    costmap_path = Path(args.costmap or default_model_path('costmap'))
    digest = file_digest(costmap_path)
    labels = ('the lowest-cost candidate of the leg the teacher steps'
              if stats.get('foothold') == 'cost' else
              "the candidate nearest to the teacher's foothold")
    data = (f'Behaviour cloning (training/pretrain_bc.py) of the scripted {args.teacher} '
            f'planner through GaitNet candidates (top {args.top_k} per leg, noise '
            f'{args.noise_std}; label: {labels}): '
            f'{stats.get("episodes")} episodes ({episode_kinds(stats)}; protocol '
            f'{"/".join(stats.get("protocols", ["project"]))}), {len(label)} decisions '
            f'({int(step_rows.sum())} footsteps), teacher survival '
            f'{stats.get("teacher_survival", math.nan):.2f}{dagger_text(stats)}, collection '
            f'{stats.get("collection_wall_s", 0.0) / 60:.1f} worker-minutes. Cost maps: '
            f'{costmap_path} (sha256 {digest[:12]}).')
    metrics = dict(best[2], train_decisions=int(tr.sum()), val_decisions=int(is_val.sum()))
    meta = {'costmap_sha256': digest, 'bc_args': asdict(args)}
    path = save_checkpoint(out / f'{name}.pt', model, data=data, metrics=metrics, meta=meta,
                           notes='Warm start: fine-tune with train_ppo.py --init.')
    if args.export:
        export(args, model, data, metrics, meta, stats)
    return path


def episode_kinds(stats: dict[str, Any]) -> str:
    """'100 strip episodes with a forward command, 150 void-tile episodes with an A.3
    command' for the model card."""
    terrains = stats.get('terrains') or {'strip': stats.get('episodes', 0)}
    what = {'strip': 'on the void strip with a forward command',
            'tile': 'on a void tile with an A.3 command'}
    return ', '.join(f'{n} {what.get(k, k)}' for k, n in terrains.items())


def dagger_text(stats: dict[str, Any]) -> str:
    """', of which N DAgger episodes ...' for the model card, or '' without any."""
    if not stats.get('dagger_episodes'):
        return ''
    return (f'; {stats["dagger_episodes"]} of the episodes (DAgger) were driven by '
            f'{", ".join(stats["student"])} with the teacher only labelling (their survival '
            f'{stats["student_survival"]:.2f}, student = label in '
            f'{stats["agreement"]:.0%} of the decisions)')


def trained_args(args: BCArgs, meta: dict[str, Any], out: Path) -> BCArgs:
    """--export-from: the settings the checkpoint was trained with (its bc_args), exported to
    --export, so that its card's reproduce line is its own; SystemExit when its cost-map net
    is not the one OUT's demonstrations were labelled through."""
    known = {f.name for f in fields(BCArgs)}
    settings = {k: v for k, v in dict(meta.get('bc_args') or {}).items() if k in known}
    trained = replace(BCArgs(**{'out': str(out), **settings}), export=args.export,
                      export_from=args.export_from)
    digest = str(meta.get('costmap_sha256') or '')[:12]
    log = (json.loads((out / 'episodes.json').read_text())
           if (out / 'episodes.json').is_file() else [])
    recorded = sorted({e['costmap'] for e in log if e.get('costmap')})
    if digest and recorded and recorded != [digest]:
        raise SystemExit(f'pretrain_bc.py: error: {args.export_from} was trained through the '
                         f'cost-map net of sha256 prefix {digest}, but {out} holds '
                         f'demonstrations labelled through {", ".join(recorded)}')
    return trained


def training_command(args: BCArgs) -> str:
    """The pretrain_bc.py line that trains `args`' checkpoint on a collected OUT: its
    training settings where they are not the defaults."""
    defaults = BCArgs(out='')
    opts = [f'--teacher {args.teacher}', '--train-only', f'--seed {args.seed}',
            f'--epochs {args.epochs}']
    for name in ('batch', 'top_k', 'lr', 'duration_weight', 'val_fraction'):
        if getattr(args, name) != getattr(defaults, name):
            opts.append(f'--{name.replace("_", "-")} {getattr(args, name)}')
    if args.costmap:
        opts.append(f'--costmap {costmap_option(args.costmap)}')
    if args.ablate_cost:
        opts.append('--ablate-cost')
    if args.fixed_duration:
        opts.append(f'--fixed-duration {args.fixed_duration}')
    return f'`python training/pretrain_bc.py {" ".join(opts)} --out OUT`'


def export(args: BCArgs, model: Any, data: str, metrics: dict[str, Any],
           meta: dict[str, Any], stats: dict[str, Any]) -> Path:
    """The planner checkpoint + model card of a BC-trained GaitNet at args.export."""
    import re

    from gaitnet_planner.checkpoints import save_checkpoint

    # Machine-specific install paths -> the package-relative name.
    data = re.sub(r'\S*/models/(costmap\w*\.pt)', r'gaitnet_planner/models/\1', data)

    variant = ('Cost-Ablated (candidate cost input zeroed)' if args.ablate_cost else
               f'Duration-Ablated (fixed {args.fixed_duration} s swings)'
               if args.fixed_duration else 'GaitNet')
    teacher = ('the scripted acyclic planner (pattern free: the leg that lags its foothold '
               'most steps next, its diagonal partner may lift off late in a swing, so two '
               'legs are in swing at times)' if args.teacher == 'free' else
               'the scripted one-leg-at-a-time crawl, so this policy steps one leg at a time '
               'too')
    notes = (f'{variant}: the thesis architecture (networks.GaitNetActorCritic), trained '
             f'by behaviour cloning of {teacher}, through its own candidate set, '
             'not by PPO from scratch as in the thesis: the thesis used ~35 M PPO '
             "decisions, ~1000x this machine's budget (docs/ppo_training.md). No PPO "
             'iteration was run on top (the critic is untrained). What it adds over its '
             'teacher is choosing among the cost-map candidates on void terrain. Metrics '
             'are validation imitation metrics; survival is in docs/RESULTS.md. Reproduce: ')
    runs = stats.get('collections')
    if runs:
        notes += ('collect into one OUT with ' + '; then '.join(
            collection_command(r, costmap_option(args.costmap)) for r in runs)
            + f', then train on all {stats["episodes"]} episodes with '
            f'{training_command(args)}.')
    else:  # exported without the run's episodes.json
        notes += 'the collection commands are not known (no episodes.json).'
    return save_checkpoint(args.export, model, data=data, metrics=metrics, meta=meta,
                           notes=notes)


def parse(argv: list[str] | None) -> BCArgs:
    from gaitnet_sim.protocol import PROTOCOLS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = BCArgs(out='')
    help_of = {
        'episodes': 'demonstration episodes to collect',
        'epochs': 'training epochs',
        'batch': 'decisions per mini-batch',
        'top_k': 'candidates per leg (the checkpoint keeps it)',
        'seed': 'seed of the first episode (episode i uses seed + i)',
        'duration': 'episode length, s',
        'noise_std': "cost-map noise while collecting (as the planner's default)",
        'lr': 'Adam learning rate',
        'duration_weight': 'weight of the squared swing-duration error (s^2) in the loss',
        'val_fraction': 'share of the episodes held out for validation',
        'max_minutes': 'collection wall budget, min (0 = none)',
    }
    p.add_argument('--out', required=True,
                   help='run folder: demos.npz, episodes.json, the checkpoint (resumed)')
    for name, text in help_of.items():  # int or float options: the default's type
        default = getattr(defaults, name)
        p.add_argument('--' + name.replace('_', '-'), type=type(default), default=default,
                       help=f'{text} (default {default})')
    p.add_argument('--costmap', default='', help='cost-map checkpoint (default models/)')
    p.add_argument('--name', default='',
                   help='checkpoint name in OUT (default bc, bc_cost_ablated or '
                        'bc_duration_ablated)')
    p.add_argument('--export', default='',
                   help='also write the planner checkpoint and its model card here')
    p.add_argument('--export-from', default='', help='export this trained checkpoint only')
    p.add_argument('--threads', type=int, default=2, help='torch threads for training (2)')
    add_arguments(p, 'the collection', 'the demonstrations are')
    p.add_argument('--teacher', choices=('crawl', 'free'), default='crawl',
                   help="scripted pattern to imitate: 'crawl' or 'free' (acyclic, two legs "
                        'in swing at times; gaitnet_planner.scripted)')
    p.add_argument('--foothold', choices=('nearest', 'cost'), default='nearest',
                   help="the label among the teacher's leg's candidates: 'nearest' to its "
                        "own foothold or the lowest-'cost' one")
    p.add_argument('--commands', choices=COMMAND_PLANS, default='strip',
                   help="the episodes: 'strip' (one forward speed on the void strip) or "
                        "'thesis' (one A.3 command on a void tile); default strip")
    p.add_argument('--protocol', choices=tuple(PROTOCOLS), default='thesis',
                   help='terminations and spawn jitter (gaitnet_sim.protocol; thesis)')
    p.add_argument('--robots', type=int, default=16,
                   help='episodes side by side in one process (16); the demonstrations do not '
                        'depend on it')
    p.add_argument('--student', default='',
                   help='DAgger: this GaitNet checkpoint executes its own choices and the '
                        'teacher labels the states it reaches (default: the teacher executes)')
    p.add_argument('--ablate-cost', action='store_true',
                   help='Cost-Ablated GaitNet: the candidate cost is zeroed in the input')
    p.add_argument('--fixed-duration', type=float, default=None, metavar='S',
                   help='Duration-Ablated GaitNet: every swing lasts S s (e.g. 0.247)')
    p.add_argument('--train-only', action='store_true',
                   help="train on OUT's recorded demonstrations, collect nothing")
    p.add_argument('--collect-only', action='store_true',
                   help='collect into OUT and train nothing (then --train-only on all)')
    p.add_argument('--smoke', action='store_true', help='2 short episodes, 2 epochs')
    p.add_argument('--force', action='store_true',
                   help='overwrite an existing OUT/<name>.pt and --export file (and cards)')
    p.add_argument('--no-progress', action='store_true',
                   help='no progress bars over the collection episodes and the epochs (none '
                        'either when stderr is not a terminal)')
    ns = vars(p.parse_args(argv))
    force, quiet = ns.pop('force'), ns.pop('no_progress')
    backend, address = ns.pop('backend'), ns.pop('ray_address')
    a = BCArgs(**ns)
    a.force = force  # type: ignore[attr-defined]  # not a training setting: not in bc_args
    a.no_progress = quiet  # type: ignore[attr-defined]  # nor is this
    a.backend, a.ray_address = backend, address  # type: ignore[attr-defined]  # nor these
    if a.smoke:
        a.episodes, a.duration, a.epochs = 2, 2.5, 2
    if a.student and not Path(a.student).is_file():
        p.error(f'--student {a.student}: no such checkpoint')
    if (why := check_backend(backend, address)) is not None:
        p.error(why)
    if (a.episodes < 1 or a.epochs < 1 or a.duration <= 0 or a.top_k < 1 or a.workers < 1
            or a.robots < 1):
        p.error('--episodes, --epochs, --top-k, --workers, --robots must be >= 1 and '
                '--duration > 0')
    if not all(math.isfinite(getattr(a, k)) for k in ('duration', 'lr', 'noise_std',
                                                      'duration_weight', 'max_minutes')):
        p.error('--duration, --lr, --noise-std, --duration-weight, --max-minutes must be finite')
    if a.collect_only and (a.train_only or a.export or a.export_from):
        p.error('--collect-only trains and exports nothing: not with --train-only, --export or '
                '--export-from')
    return a


def no_progress(args: BCArgs) -> bool:
    """--no-progress (set by parse; not a BCArgs field, so not recorded in bc_args)."""
    return bool(getattr(args, 'no_progress', False))


def checkpoint_name(args: BCArgs) -> str:
    return args.name or ('bc_cost_ablated' if args.ablate_cost else
                         'bc_duration_ablated' if args.fixed_duration else 'bc')


def check_outputs(args: BCArgs, out: Path) -> None:
    """Refuse (exit 2) to overwrite a trained checkpoint or an --export file."""
    if getattr(args, 'force', False) or args.collect_only:
        return
    paths = [] if args.export_from else [out / f'{checkpoint_name(args)}.pt']
    if args.export:
        paths.append(Path(args.export))
    refuse_existing([q for p in paths for q in (p, p.with_suffix('.md'))], what='checkpoint')


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = Path(args.out)
    check_outputs(args, out)
    out.mkdir(parents=True, exist_ok=True)
    stats: dict[str, Any] = {}
    if not args.train_only:
        stats = collect(args, out)
        print(json.dumps(stats))
        if args.collect_only:
            return 0
    elif (out / 'episodes.json').is_file():
        log = json.loads((out / 'episodes.json').read_text())
        if not args.export_from:  # --export-from: the checkpoint's own settings, below
            check_costmap(log, args, out)
        stats = log_stats(log)
    if not (out / 'demos.npz').is_file():
        print(f'pretrain_bc.py: error: no demonstrations in {out}', file=sys.stderr)
        return 2
    if args.export_from:  # only export an already trained checkpoint
        from gaitnet_planner.checkpoints import checkpoint_meta, load_gaitnet
        meta = checkpoint_meta(args.export_from)
        trained = trained_args(args, meta, out)
        path = export(trained, load_gaitnet(args.export_from), str(meta['data']),
                      dict(meta['metrics']), {k: meta[k] for k in ('costmap_sha256', 'bc_args')},
                      stats)
    else:
        path = train(args, out, stats)
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    # Through the importable module: Ray sends its functions by reference (fanout).
    from gaitnet_training.pretrain_bc import main as _main
    sys.exit(_main())
