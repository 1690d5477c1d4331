"""PPO environment throughput: decisions per second of training/gaitnet_env.py.

One decision = 40 ticks of the 1 kHz sim + controller for every robot, then the heightmap
scan, cost maps, candidates and the reward. The policy is the shipped GaitNet (sampling, as
in a PPO rollout) on forward commands at curriculum level 3 (13 % voids), the setting of
the PPO fine-tune in docs/ppo_training.md. One process (`workers = 1`), 8 robots, so the
figure is per core; `--workers W` scales it by up to W on a free machine.

Reported: wall time per decision step of all robots (percentiles), decisions per second
and the per-stage share of the rollout time (the env's own timers; the MPC's share is
part of the controller's); then one PPO update (8 epochs x 4 mini-batches) of a rollout of
UPDATE_DECISIONS decisions made from the observations just collected, on 1 and on 2 torch
threads (the update runs while the rollout workers wait).
"""

from __future__ import annotations

from pathlib import Path
import sys
import time

from gaitnet_planner.checkpoints import default_model_path, load_costmap, load_gaitnet
import numpy as np
import torch

from bench.harness import Results, summarize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'training'))

from gaitnet_env import FORWARD_COMMANDS, EnvConfig, GaitNetVecEnv  # noqa: E402
from ppo import PPO, PPOConfig, RolloutStorage  # noqa: E402

NUM_ENVS = 8  # robots in the one process
WARMUP_STEPS = 10  # decision steps before timing (first planner ticks, caches)
STEPS = 100  # timed decision steps (x NUM_ENVS decisions)
UPDATE_DECISIONS = 1024  # rollout size of the timed PPO update (the fine-tune's 16 x 64)
UPDATE_REPEATS = 3  # timed updates per thread count


def run(results: Results) -> None:
    torch.set_num_threads(1)
    model = load_gaitnet(default_model_path('gaitnet'))
    cfg = EnvConfig(num_envs=NUM_ENVS, seed=0, top_k=model.cfg.top_k, workers=1,
                    commands=FORWARD_COMMANDS)
    cfg.curriculum.start_level = 3
    env = GaitNetVecEnv(cfg, load_costmap(default_model_path('costmap')))
    gen = torch.Generator().manual_seed(0)
    obs = env.reset()
    seen = []  # observations for the update benchmark
    samples = np.empty(STEPS)
    t_net = 0.0
    for i in range(WARMUP_STEPS + STEPS):
        if i == WARMUP_STEPS:
            env.take_timing()
            t_net = 0.0
        t0 = time.perf_counter()
        with torch.no_grad():
            res = model.act(obs, generator=gen)
        t1 = time.perf_counter()
        seen.append((obs, res))
        obs = env.step(res.action.numpy()).obs
        t2 = time.perf_counter()
        if i >= WARMUP_STEPS:
            samples[i - WARMUP_STEPS] = (t2 - t0) * 1e3
            t_net += t1 - t0
    timing, ticks = env.take_timing()
    env.close()
    total = samples.sum() / 1e3
    shares = {k: f'{v / total:.0%}' for k, v in sorted(timing.items(), key=lambda kv: -kv[1])
              if v / total >= 0.01}
    if 'mpc' in shares:  # the env times the MPC inside the controller's step
        shares['controller_of_which_mpc'] = shares.pop('mpc')
    shares['network'] = f'{t_net / total:.0%}'
    results.add(summarize(f'ppo env: {NUM_ENVS} robots, one decision step', samples, 'ms',
                          **shares))
    rate = NUM_ENVS * STEPS / total
    results.add(summarize('ppo env: decisions per second (1 process)', np.array([rate]),
                          '1/s', ticks_per_s=round(ticks / total), target=1000))
    _bench_update(results, model, seen)


def _bench_update(results: Results, model: torch.nn.Module, seen: list) -> None:
    """PPO update time of an UPDATE_DECISIONS rollout, 1 vs 2 torch threads."""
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
        results.add(summarize(f'ppo update: {steps * NUM_ENVS} decisions, {threads} thread(s)',
                              times, 's'))
    torch.set_num_threads(1)
    model.load_state_dict(state)
