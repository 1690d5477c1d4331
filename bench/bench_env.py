"""PPO environment throughput: decisions per second of gaitnet_training/env.py.

One decision = 40 ticks of the 1 kHz sim + controller for every robot, then the heightmap
scan, cost maps, candidates and the reward. The policy is the shipped GaitNet (sampling, as
in a PPO rollout) on forward commands at curriculum level 3 (13 % voids), the setting of
the PPO fine-tune in docs/ppo_training.md.

Reported, side by side in one run (each in its own process, bench/env_rate.py):
- for N = 1, 16 and 64 robots in one process: decisions per second, the stage shares, and
  the ratio to the physics floor of the same sims (physics + state readout only, from the
  states the env reached);
- the largest N again with the MPC on OSQP (EnvConfig.mpc_solver, train_ppo --mpc-solver;
  the default is DAQP);
- 64 robots in 2 worker processes;
- the old per-robot path (the env of commit OLD_COMMIT, checked out into a temporary git
  worktree) at OLD_ROBOTS robots, with its floor, and the new path's ratio to it; then
  GAITNET_BENCH_ENV_PAIRS (default 2) more runs of the old path and of the largest N,
  alternating, and the ratio of the medians;
then one PPO update (8 epochs x 4 mini-batches) of a rollout of UPDATE_DECISIONS decisions
made from observations collected in this process, on 1 and on 2 torch threads, and its
share of an iteration at the measured 64-robot rate.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
import time

from gaitnet_planner.checkpoints import default_model_path, load_costmap, load_gaitnet
from gaitnet_training.env import FORWARD_COMMANDS, EnvConfig, GaitNetVecEnv
from gaitnet_training.ppo import PPO, PPOConfig, RolloutStorage
import numpy as np
import torch

from bench.harness import Results, old_checkout, run_json, summarize

ROOT = Path(__file__).resolve().parents[1]

BATCHES = {1: 40, 16: 8, 64: 4}  # robots in one process -> timed decision steps
WORKER_RUN = (64, 2, 4)  # robots, worker processes, timed steps
ALT_SOLVER = 'osqp'  # EnvConfig.mpc_solver of one more run at the largest N
OLD_COMMIT = '971c442'  # main before the batched engine: one Controller per robot
OLD_ROBOTS, OLD_STEPS = 16, 8
NUM_ENVS = 8  # robots collecting the observations of the update benchmark
STEPS = 16  # decision steps collected for it (x NUM_ENVS)
UPDATE_DECISIONS = 1024  # rollout size of the timed PPO update (the fine-tune's 16 x 64)
UPDATE_REPEATS = 3  # timed updates per thread count
RATE_TIMEOUT_S = 1800  # one env_rate run
WARMUP = 12  # untimed decision steps of each env_rate run (OSQP set-ups at first use)
PAIRS = int(os.environ.get('GAITNET_BENCH_ENV_PAIRS', '2'))  # extra old/new runs, alternating


def run(results: Results) -> None:
    new = {}
    for n, steps in BATCHES.items():
        new[n] = _rate(ROOT, n, steps, floor=True)
        _report(results, f'ppo env (new): {n} robots, 1 process', new[n])
    n = max(BATCHES)
    alt = _rate(ROOT, n, BATCHES[n], floor=True, solver=ALT_SOLVER)
    _report(results, f'ppo env (new, mpc {ALT_SOLVER}): {n} robots, 1 process', alt)
    robots, workers, steps = WORKER_RUN
    par = _rate(ROOT, robots, steps, workers=workers)
    one = new.get(robots)
    results.add(summarize(f'ppo env (new): {robots} robots, {workers} processes',
                          np.array([par['rate']]), '1/s',
                          vs_1_process=f'{par["rate"] / one["rate"]:.2f}x' if one else 'n/a'))
    with old_checkout(ROOT, OLD_COMMIT) as checkout:
        if checkout is not None:
            tree, env = checkout
            old = _rate(tree, OLD_ROBOTS, OLD_STEPS, floor=True, env=env)
            _report(results, f'ppo env (old {OLD_COMMIT}): {OLD_ROBOTS} robots, 1 process',
                    old)
            for n, r in new.items():
                results.add(summarize(f'ppo env: new {n} robots vs old, per process',
                                      np.array([r['rate'] / old['rate']]), 'x',
                                      target='>= 5x'))
            _interleaved(results, tree, env, new[max(new)], old)
    rate64 = new[max(new)]['rate']
    _bench_update(results, rate64)


def _report(results: Results, name: str, r: dict) -> None:
    floor = r.get('floor')
    extra = {k: f'{v:.0%}' for k, v in sorted(r['shares'].items(), key=lambda kv: -kv[1])}
    if floor:
        extra = {'floor_per_s': round(floor, 1), 'of_floor': f'{r["rate"] / floor:.0%}',
                 **extra}
    results.add(summarize(name, np.array([r['rate']]), '1/s', **extra))


def _rate(root: Path, robots: int, steps: int, workers: int = 1, floor: bool = False,
          env: dict | None = None, solver: str = '') -> dict:
    cmd = [sys.executable, str(ROOT / 'bench' / 'env_rate.py'), '--training',
           str(root / 'training'), '--robots', str(robots), '--steps', str(steps),
           '--workers', str(workers), '--warmup', str(WARMUP)] + (['--floor'] if floor else [])
    if solver:
        cmd += ['--mpc-solver', solver]
    return run_json(cmd, env, RATE_TIMEOUT_S)


def _interleaved(results: Results, tree: Path, env: dict, new: dict, old: dict) -> None:
    """The headline ratio (largest N vs the old path) again over PAIRS more runs of each,
    old and new alternating: this machine's speed drifts by tens of % between runs a few
    minutes apart, so the ratio of medians over alternating runs is the figure to quote."""
    n = max(BATCHES)
    news, olds = [new['rate']], [old['rate']]
    for _ in range(PAIRS):
        olds.append(_rate(tree, OLD_ROBOTS, OLD_STEPS, env=env)['rate'])
        news.append(_rate(ROOT, n, BATCHES[n])['rate'])
    ratio = float(np.median(news) / np.median(olds))
    results.add(summarize(f'ppo env: new {n} robots vs old, medians of {len(news)} '
                          'alternating runs', np.array([ratio]), 'x', target='>= 5x',
                          new=[round(r, 1) for r in news], old=[round(r, 1) for r in olds]))


def _collect() -> tuple[torch.nn.Module, list]:
    """Observations and actions of a short in-process rollout, for the update benchmark."""
    torch.set_num_threads(1)
    model = load_gaitnet(default_model_path('gaitnet'))
    cfg = EnvConfig(num_envs=NUM_ENVS, seed=0, top_k=model.cfg.top_k, workers=1,
                    commands=FORWARD_COMMANDS)
    cfg.curriculum.start_level = 3
    env = GaitNetVecEnv(cfg, load_costmap(default_model_path('costmap')))
    gen = torch.Generator().manual_seed(0)
    obs = env.reset()
    seen = []
    for _ in range(STEPS):
        with torch.no_grad():
            res = model.act(obs, generator=gen)
        seen.append((obs, res))
        obs = env.step(res.action.numpy()).obs
    env.close()
    return model, seen


def _bench_update(results: Results, rate: float) -> None:
    """PPO update time of an UPDATE_DECISIONS rollout, 1 vs 2 torch threads, and its share
    of an iteration that collects the rollout at `rate` decisions/s."""
    model, seen = _collect()
    steps = max(1, UPDATE_DECISIONS // NUM_ENVS)
    obs0 = seen[0][0]
    storage = RolloutStorage(steps, NUM_ENVS, obs0.candidates.shape[1], obs0.xg.shape[1],
                             obs0.candidates.shape[2])
    gen = torch.Generator().manual_seed(1)
    for t in range(steps):
        obs, res = seen[t % len(seen)]
        storage.add(obs, res.action, res.log_prob, res.value,
                    torch.randn(NUM_ENVS, generator=gen), torch.zeros(NUM_ENVS, dtype=bool),
                    torch.zeros(NUM_ENVS))
    storage.compute_returns(torch.zeros(NUM_ENVS), 0.99, 0.95)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        times = np.empty(UPDATE_REPEATS)
        for i in range(UPDATE_REPEATS):
            model.load_state_dict(state)
            ppo = PPO(model, PPOConfig(), torch.Generator().manual_seed(2))
            t0 = time.perf_counter()
            ppo.update(storage)
            times[i] = time.perf_counter() - t0
        decisions = steps * NUM_ENVS
        collect = decisions / rate
        results.add(summarize(f'ppo update: {decisions} decisions, {threads} thread(s)',
                              times, 's', share_of_iteration=(
                                  f'{np.median(times) / (np.median(times) + collect):.0%}'),
                              target='<= 25%'))
    torch.set_num_threads(1)
    model.load_state_dict(state)
