"""Parity of the controller with an older version of it, over closed-loop episodes.

`python -m bench.parity_controller [--old-src PATH] [--duration S] [--policy NAME]` runs the
same episodes (run_episode, evaluate.py's strip terrain and episode seeds, 5 void densities
x 4 speeds) twice, in two processes: once with the gaitnet_control package at --old-src
(default /tmp/oldctrl/ros2_ws/src/gaitnet_control, a worktree of commit 971c442:
`git worktree add /tmp/oldctrl 971c442`) first on PYTHONPATH and that worktree's per-robot
gaitnet_training/loop.py, once with this tree's (the batched engine at N = 1). With
`--mpc current` (the default) the old package runs with this tree's mpc.py, so that only the
controller differs; `--mpc old` runs the old package as it is. It prints per episode whether
survival, termination reason and footstep counts agree, and the largest qpos difference over
the first 2 s and over the whole episode (every 10th tick).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

import numpy as np

DENSITIES = (0.0, 0.1, 0.2, 0.3, 0.4)
VELOCITIES = (0.05, 0.1, 0.15, 0.2)
EARLY_TICKS = 2000  # 2 s at 1 kHz, compared tick by tick


def _worker(out: Path, duration: float, policy_name: str, training: Path) -> None:
    import gaitnet_control
    from gaitnet_control.controller import Controller
    from gaitnet_planner.policies import PlannerConfig, make_policy
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    import torch

    from bench.harness import training_module

    episode_seed = training_module(training, 'evaluation.spec').episode_seed
    run_episode = training_module(training, 'loop').run_episode

    torch.set_num_threads(1)
    print(f'controller package: {Path(gaitnet_control.__file__).parent}', flush=True)
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip'), episode_duration=duration))
    policy = make_policy(PlannerConfig(policy=policy_name) if policy_name else PlannerConfig())
    rows, arrays = [], {}
    for d in DENSITIES:
        for v in VELOCITIES:
            seed = episode_seed(0, d, v, 0)
            terrain = TerrainConfig(kind='strip', void_density=d, seed=seed)
            r = run_episode(sim, Controller(), policy, v, seed, duration, record=True,
                            record_every=1, terrain=terrain)
            key = f'{d:.1f}_{v:.2f}'
            rows.append({'key': key, 'seed': seed, 'survived': r.survived, 'reason': r.reason,
                         'steps': r.steps, 'decisions': r.decisions, 'swings': len(r.swings),
                         'touchdowns': len(r.landing_errors), 'ticks': r.ticks,
                         'distance': r.distance, 'wall': r.wall_time})
            arrays[f'early_{key}'] = r.trajectory[:EARLY_TICKS]
            arrays[f'all_{key}'] = r.trajectory[::10]
            print(f'{key} seed {seed}: survived {r.survived} ({r.reason}), steps {r.steps}, '
                  f'{r.wall_time:.1f} s', flush=True)
    np.savez(out, rows=json.dumps(rows), **arrays)


def _launch(which: str, out: Path, args: argparse.Namespace, old_src: Path) -> subprocess.Popen:
    env = dict(os.environ)
    training = Path(__file__).parents[1] / 'training'
    if which == 'old':
        env['PYTHONPATH'] = f'{old_src}{os.pathsep}{env.get("PYTHONPATH", "")}'
        # The old per-robot loop (and its evaluate.py seeds) beside the old controller.
        training = Path(args.old_src).parents[2] / 'training'
    cmd = [sys.executable, '-m', 'bench.parity_controller', '--worker', str(out),
           '--duration', str(args.duration), '--policy', args.policy, '--training',
           str(training)]
    log = open(out.with_suffix('.log'), 'w')  # noqa: SIM115 (closed with the process)
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            cwd=Path(__file__).parents[1])


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--old-src', default='/tmp/oldctrl/ros2_ws/src/gaitnet_control',
                   help='directory holding the old gaitnet_control package')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--policy', default='', help="planner policy (default: PlannerConfig's)")
    p.add_argument('--mpc', choices=('current', 'old'), default='current',
                   help="the old controller with this tree's mpc.py (current) or its own")
    p.add_argument('--worker', default='', help=argparse.SUPPRESS)
    p.add_argument('--training', default='', help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        _worker(Path(args.worker), args.duration, args.policy, Path(args.training))
        return 0
    if not (Path(args.old_src) / 'gaitnet_control' / 'controller.py').exists():
        print(f'no old gaitnet_control under {args.old_src} (git worktree add /tmp/oldctrl '
              '971c442)', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        old_src = Path(args.old_src)
        if args.mpc == 'current':
            old_src = Path(tmp) / 'old_src'
            shutil.copytree(Path(args.old_src) / 'gaitnet_control', old_src / 'gaitnet_control')
            shutil.copy(Path(__file__).parents[1] / 'ros2_ws/src/gaitnet_control/'
                        'gaitnet_control/mpc.py', old_src / 'gaitnet_control' / 'mpc.py')
        outs = {w: Path(tmp) / f'{w}.npz' for w in ('old', 'new')}
        procs = {w: _launch(w, outs[w], args, old_src) for w in outs}
        for w, proc in procs.items():
            if proc.wait() != 0:
                print(outs[w].with_suffix('.log').read_text(), file=sys.stderr)
                print(f'the {w} run failed', file=sys.stderr)
                return 1
        for w in outs:
            print(f'{w}: {outs[w].with_suffix(".log").read_text().splitlines()[0]}')
        print(f'mpc.py of the old run: {args.mpc}; episodes of {args.duration:g} s')
        old, new = (np.load(outs[w]) for w in ('old', 'new'))
        rows_old, rows_new = json.loads(str(old['rows'])), json.loads(str(new['rows']))
        same = 0
        worst_early = worst_all = 0.0
        print(f'{"episode":<10} {"seed":>11} {"survived":>9} {"steps":>11} {"swings":>11} '
              f'{"max|dq| 2 s":>12} {"max|dq| all":>12}')
        for a, b in zip(rows_old, rows_new, strict=True):
            key = a['key']
            early = float(np.abs(old[f'early_{key}'] - new[f'early_{key}']).max())
            n = min(len(old[f'all_{key}']), len(new[f'all_{key}']))
            whole = float(np.abs(old[f'all_{key}'][:n] - new[f'all_{key}'][:n]).max())
            worst_early, worst_all = max(worst_early, early), max(worst_all, whole)
            agree = all(a[k] == b[k] for k in ('survived', 'reason', 'steps', 'decisions',
                                                'swings', 'touchdowns', 'ticks'))
            same += agree
            print(f'{key:<10} {a["seed"]:>11} {a["survived"]!s:>4}/{b["survived"]!s:<5}'
                  f'{a["steps"]:>5}/{b["steps"]:<5} {a["swings"]:>5}/{b["swings"]:<5} '
                  f'{early:12.3e} {whole:12.3e}{"" if agree else "  DIFFERS"}')
        print(f'{same}/{len(rows_old)} episodes agree (survival, reason, steps, decisions, '
              f'swings, touchdowns, ticks); survived old {sum(r["survived"] for r in rows_old)}'
              f', new {sum(r["survived"] for r in rows_new)}; max |qpos difference| '
              f'{worst_early:.3e} over the first 2 s, {worst_all:.3e} over whole episodes')
        wall_old = sum(r['wall'] for r in rows_old)
        wall_new = sum(r['wall'] for r in rows_new)
        print(f'episode wall time (the two runs side by side, indicative): old {wall_old:.0f} s'
              f', new {wall_new:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
