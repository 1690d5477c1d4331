"""Planner core latency: one 25 Hz decision on one thread, and batched inference for PPO.

One decision = x_c/x_g -> 4 cost-map nets -> candidate post-processing -> GaitNet actor
(target p99 <= 2 ms). Weights are freshly initialised: latency does not depend on them.
The heightmap has ~20% void cells so the masking does real work.
"""

from __future__ import annotations

import os
import time

from gaitnet_common.types import HeightMap, RobotState
from gaitnet_planner.candidates import CandidateConfig, make_candidates, make_candidates_batch
from gaitnet_planner.networks import (
    CostMapInference,
    CostMapModel,
    GaitNetActorCritic,
    GaitNetActorInference,
    GaitNetConfig,
)
from gaitnet_planner.observations import build_xc, build_xg
from gaitnet_planner.policies import GaitNetPolicy, SingleLegPolicy, costmap_batch, make_obs
import numpy as np
import torch

from bench.harness import Results, summarize

N_DECISIONS = 3000  # timed single decisions per measurement
BATCH = 64  # robots per batched rollout step / PPO mini-batch
N_BATCH_STEPS = 200  # timed batched calls
N_IN_A_ROW = 500  # decisions of the back-to-back run


def _scene(seed: int = 0) -> tuple[RobotState, HeightMap]:
    rng = np.random.default_rng(seed)
    s = RobotState()
    s.base_pos[2] = 0.3
    s.base_lin_vel[:] = rng.normal(0, 0.1, 3)
    s.base_ang_vel[:] = rng.normal(0, 0.1, 3)
    s.foot_pos_base[:] = rng.normal(0, 0.1, (4, 3))
    s.foot_contact[:] = True
    # 12 cm voids on a 25x25 patch at 0.015 m: 8x8-cell blocks, about 20% of them missing.
    blocks = rng.random((4, 4, 4)) > 0.2
    valid = np.repeat(np.repeat(blocks, 8, axis=1), 8, axis=2)[:, :25, :25]
    hm = HeightMap(heights=np.zeros((4, 25, 25), np.float32), valid=valid,
                   centers=np.zeros((4, 2)), yaw=0.0, resolution=0.015)
    return s, hm


def run(results: Results) -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    state, hm = _scene()
    u = np.array([0.1, 0.0, 0.1])
    swing = np.zeros(4, dtype=bool)
    costmap = CostMapModel().eval()
    gaitnet = GaitNetActorCritic(GaitNetConfig(top_k=8)).eval()

    policy = GaitNetPolicy(costmap, gaitnet, seed=0)
    for _ in range(50):
        policy.decide(state, hm, u, swing)
    samples = np.empty(N_DECISIONS)
    for i in range(N_DECISIONS):
        t = time.perf_counter()
        policy.decide(state, hm, u, swing)
        samples[i] = (time.perf_counter() - t) * 1e6
    # min and the load average tell a busy machine (scheduling stalls in p99) from slow code.
    headline = results.add(summarize(
        'planner.decision gaitnet top_k=8 (1 thread)', samples, 'us', target_p99_us=2000,
        min_us=round(float(samples.min()), 1), load_avg_1min=round(os.getloadavg()[0], 2)))
    # Control: a pure busy-wait as long as the median decision. Its tail is the machine's
    # scheduling (other processes, steal), not planner code; compare its p99 with the above.
    wait_s = headline.p50 * 1e-6

    def busy_wait() -> None:
        t_end = time.perf_counter() + wait_s
        while time.perf_counter() < t_end:
            pass

    results.time('planner.control busy-wait of the median decision', busy_wait,
                 n=N_DECISIONS, warmup=0)
    big = GaitNetActorCritic(GaitNetConfig(top_k=16)).eval()
    policy16 = GaitNetPolicy(costmap, big, seed=0)
    results.time('planner.decision gaitnet top_k=16 (1 thread)',
                 lambda: policy16.decide(state, hm, u, swing), n=N_DECISIONS, warmup=50)
    single = SingleLegPolicy(costmap)
    results.time('planner.decision single_leg (1 thread)',
                 lambda: single.decide(state, hm, u, swing), n=N_DECISIONS, warmup=50)

    # Stages of one decision, as GaitNetPolicy runs them (numpy snapshots), then the torch
    # modules on the same single-robot batch for comparison (the training path).
    xc, xg = build_xc(state, u), build_xg(state, u)
    fast_costmap, fast_actor = CostMapInference(costmap), GaitNetActorInference(gaitnet)
    maps = fast_costmap(xc)
    rng = np.random.default_rng(0)
    cfg = CandidateConfig()
    cands = make_candidates(maps, hm, swing, rng, cfg)
    feats, noaction = cands.features()[None], cands.noaction[None]
    results.time('planner.stage x_c + x_g', lambda: (build_xc(state, u), build_xg(state, u)),
                 n=N_DECISIONS)
    results.time('planner.stage cost-map nets (numpy)', lambda: fast_costmap(xc), n=N_DECISIONS)
    results.time('planner.stage candidates', lambda: make_candidates(maps, hm, swing, rng, cfg),
                 n=N_DECISIONS)

    def actor_np() -> None:
        logits, durations = fast_actor.outputs(xg[None], feats, noaction)
        fast_actor.choose(logits, durations, noaction)

    results.time('planner.stage gaitnet actor + argmax (numpy)', actor_np, n=N_DECISIONS)
    results.time('planner.stage cost-map nets (torch)', lambda: costmap_batch(costmap, xc[None]),
                 n=N_DECISIONS)
    obs = make_obs(xg, cands)

    def actor_torch() -> None:
        with torch.inference_mode():
            gaitnet.act(obs, deterministic=True, with_value=False)

    results.time('planner.stage gaitnet actor + argmax (torch)', actor_torch, n=N_DECISIONS)

    # Batched inference for PPO rollouts: N robots, one step each (actor + critic).
    xcs = np.repeat(xc[None], BATCH, 0)
    xgs = np.repeat(xg[None], BATCH, 0)
    valid = np.repeat(hm.valid[None], BATCH, 0)
    swings = np.zeros((BATCH, 4), dtype=bool)

    def rollout_step() -> None:
        m = costmap_batch(costmap, xcs)
        c = make_candidates_batch(m, valid, hm.resolution, swings, rng, CandidateConfig())
        with torch.inference_mode():
            gaitnet.act(make_obs(xgs, c), deterministic=False, with_value=True)

    m = results.time(f'planner.batch rollout step N={BATCH} (1 thread)', rollout_step,
                     n=N_BATCH_STEPS, unit='ms')
    m.extra['decisions_per_s'] = round(BATCH / (m.p50 * 1e-3))

    batch = make_obs(xgs, make_candidates_batch(costmap_batch(costmap, xcs), valid,
                                                hm.resolution, swings, rng, CandidateConfig()))
    action = gaitnet.act(batch).action.detach()
    train = GaitNetActorCritic(GaitNetConfig(top_k=8))

    def update() -> None:
        log_prob, entropy, value = train.evaluate(batch, action)
        (log_prob.mean() + entropy.mean() + value.mean()).backward()

    m = results.time(f'planner.batch PPO evaluate+backward N={BATCH} (1 thread)', update,
                     n=N_BATCH_STEPS, unit='ms')
    m.extra['samples_per_s'] = round(BATCH / (m.p50 * 1e-3))

    # Wall-clock of a 25 Hz loop's worth of decisions, as the node would run them.
    t0 = time.perf_counter()
    samples = np.empty(N_IN_A_ROW)
    for i in range(N_IN_A_ROW):
        t = time.perf_counter()
        policy.decide(state, hm, u, swing)
        samples[i] = (time.perf_counter() - t) * 1e6
    results.add(summarize(f'planner.decision gaitnet ({N_IN_A_ROW} in a row)', samples, 'us',
                          total_ms=round((time.perf_counter() - t0) * 1e3, 1)))
