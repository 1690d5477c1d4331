"""Decisions per second of the PPO env in one process, and its physics floor (bench_env).

    python bench/env_rate.py --training training --robots 16 --steps 20 [--workers 2]

Runs as a script so that bench_env can time another commit's env the same way: it imports
the env of the tree whose training/ folder --training names (bench.harness.training_module)
and the ROS packages from PYTHONPATH (bench_env points both at a git worktree of the old
commit). Prints one JSON line:
    rate       decisions per second of GaitNetVecEnv.step (sampling GaitNet, forward
               commands, curriculum level 3, as docs/ppo_training.md's fine-tune)
    shares     each stage's share of the timed wall time (the env's own timers)
    floor      with --floor: decisions per second of the same sims doing only physics
               (sim.step with the command held) + state readout, from the states the env
               reached, 40 ticks per decision; None otherwise
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--training', type=Path, required=True, help='the training/ folder to time')
    p.add_argument('--robots', type=int, required=True, help='robots in the env')
    p.add_argument('--steps', type=int, required=True, help='timed decision steps')
    p.add_argument('--warmup', type=int, default=12,
                   help='untimed decision steps first (a batch sets up its OSQP solvers at '
                        "each problem size's first use: 3 steps left ~40 %% of the 16-robot "
                        'rate in set-ups)')
    p.add_argument('--workers', type=int, default=1, help='env worker processes')
    p.add_argument('--floor', action='store_true', help='also time the physics floor')
    p.add_argument('--mpc-solver', default='', help="EnvConfig.mpc_solver ('' = default)")
    a = p.parse_args(argv)
    if a.robots < 1 or a.steps < 1 or a.warmup < 0 or a.workers < 1:
        p.error('--robots, --steps and --workers must be >= 1, --warmup >= 0')
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import numpy as np
    import torch

    from bench.harness import training_module

    torch.set_num_threads(1)
    envs = training_module(a.training, 'env')
    from gaitnet_planner.checkpoints import default_model_path, load_costmap, load_gaitnet

    model = load_gaitnet(default_model_path('gaitnet'))
    cfg = envs.EnvConfig(num_envs=a.robots, seed=0, top_k=model.cfg.top_k,
                         workers=a.workers, commands=envs.FORWARD_COMMANDS)
    cfg.curriculum.start_level = 3
    if a.mpc_solver:
        cfg.mpc_solver = a.mpc_solver
    env = envs.GaitNetVecEnv(cfg, load_costmap(default_model_path('costmap')))
    gen = torch.Generator().manual_seed(0)
    obs = env.reset()
    total = 0.0
    for i in range(a.warmup + a.steps):
        if i == a.warmup:
            env.take_timing()
        t0 = time.perf_counter()
        with torch.no_grad():
            res = model.act(obs, generator=gen)
        obs = env.step(res.action.numpy()).obs
        if i >= a.warmup:
            total += time.perf_counter() - t0
    timing, ticks = env.take_timing()
    shares = {k: round(v / total, 3) for k, v in timing.items() if v / total >= 0.005}
    floor = _floor(env, cfg.decision_ticks) if a.floor and a.workers == 1 else None
    env.close()
    print(json.dumps({'rate': a.robots * a.steps / total, 'shares': shares,
                      'ticks_per_s': ticks / total, 'floor': floor,
                      'robots': a.robots, 'workers': a.workers}))
    del np
    return 0


def _floor(env, decision_ticks: int, reps: int = 3) -> float:
    """Decisions/s of physics + state readout alone on the env's sims, from their states."""
    group = env.groups[0]
    sims = group.eng.sims if hasattr(group, 'eng') else [r.sim for r in group.robots]
    snaps = [s.snapshot() for s in sims]
    best = 0.0
    for _ in range(reps):
        for s, snap in zip(sims, snaps):
            s.restore(snap)
        t0 = time.perf_counter()
        for _ in range(decision_ticks):
            for s in sims:
                s.step(None)
                s.state()
        best = max(best, len(sims) / (time.perf_counter() - t0))
    return best


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
