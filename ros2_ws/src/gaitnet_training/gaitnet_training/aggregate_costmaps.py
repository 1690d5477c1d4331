"""Cost-map data from the states a policy visits (DAgger-style aggregation, flat ground).

The tree search of collect_costmaps.py only expands the best outcomes, so its states stay
near the nominal stance. The single-leg baseline then drifts out of that distribution (the
front feet fall behind their hips) where the net's maps are wrong: labelled by the same
100 rollouts, such a state's best step is a front foot while the net ranks a rear foot
first, so the baseline steps the rear legs until it tips over (~18 s on flat at 0.05 m/s).

This script runs a policy (default the single-leg baseline with the current
models/costmap.pt) on flat ground and, every `label_every` planner ticks with no leg in
swing, labels the visited state exactly as collect_costmaps.py labels a tree node
(run_iteration on a collect_costmaps.Collector: 4 legs x 25 cells, same rollouts, factors
and normalisation, from a snapshot of the state) and writes it as a sample to the same
dataset folder, so `train_costmap.py --data DIR` trains on both. The rollouts run on the
collector's own sims, so the episode continues undisturbed. Commands: half the episodes the
evaluation's forward commands U(0.05, 0.2) m/s, half the thesis' random commands.

    python training/aggregate_costmaps.py --data data/costmaps --budget-minutes 40
    python training/aggregate_costmaps.py --data data/costmaps --budget-minutes 20 --resume

Shards are OUT/w<worker>_s<n>/ (worker default 100, so they never collide with the tree
search's workers 0..N-1) and OUT/w<worker>_state.pkl (a collect_costmaps SearchState:
counters and collection time, which train_costmap.py reports). Sample meta: tree = episode
index (the validation split keeps an episode's samples together), node = sample index,
parent -1, depth = planner tick of the state, branch -1.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import signal
import sys
import time
from typing import Any

from gaitnet_common.constants import PLANNER_RATE_HZ
import numpy as np

from gaitnet_training import collect_costmaps as cc
from gaitnet_training.loop import run_episode


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--data', required=True, help='dataset folder (collect_costmaps --out)')
    p.add_argument('--policy', default='single_leg', help='planner policy to follow')
    p.add_argument('--costmap', default='', help="cost-map checkpoint ('' = models/)")
    p.add_argument('--budget-minutes', type=float, default=30.0)
    p.add_argument('--samples', type=int, default=0, help='stop after this many (0 = budget)')
    p.add_argument('--label-every', type=int, default=10,
                   help='planner ticks between labelled states (10 = 0.4 s)')
    p.add_argument('--duration', type=float, default=20.0, help='s per episode')
    p.add_argument('--worker', type=int, default=100, help='shard/worker id (>= 100)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--resume', action='store_true')
    p.add_argument('--smoke', action='store_true', help='1 sample, short rollouts')
    a = p.parse_args(argv)
    if a.worker < 100:
        p.error('--worker must be >= 100 (0..99 are the tree search workers)')
    if a.label_every < 1 or a.duration <= 0:
        p.error('--label-every must be >= 1 and --duration > 0')
    return a


def main(argv: list[str] | None = None) -> int:
    from gaitnet_control.controller import Controller, ControllerConfig
    from gaitnet_planner.policies import PlannerConfig, make_policy
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    import torch

    a = parse(argv)
    torch.set_num_threads(1)
    out = Path(a.data)
    out.mkdir(parents=True, exist_ok=True)
    rollout_args = cc.Args(out=str(out), resume=a.resume, smoke=a.smoke)
    if a.smoke:
        rollout_args.swing_duration, rollout_args.settle = 0.1, 0.02
        a.samples = a.samples or 1
    st = cc.load_or_init_state(out, a.worker, rollout_args)
    policy = make_policy(PlannerConfig(policy=a.policy, costmap_model=a.costmap))
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat'), episode_duration=a.duration))
    col = cc.Collector()  # the labelling rollouts' engine (the policy's sim is not touched)
    writer = cc.ShardWriter(out, st)
    stop = {'flag': False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    t0 = time.monotonic()
    new = 0
    period = int(round(1.0 / (PLANNER_RATE_HZ * sim.cfg.physics_dt)))

    def done() -> bool:
        return (stop['flag'] or time.monotonic() - t0 > 60 * a.budget_minutes
                or bool(a.samples and new >= a.samples))

    while not done():
        episode = st.next_tree
        st.next_tree += 1
        rng = np.random.default_rng([a.seed, a.worker, episode])
        u = (np.array([rng.uniform(0.05, 0.2), 0.0, 0.0]) if episode % 2 == 0
             else cc.random_u(rng))
        ctrl = Controller(ControllerConfig())
        last_label = -10**9

        def label(k: int, state: Any, hm: Any, status: Any) -> bool:
            """Label the policy's state at this planner tick when it is due (WALK, all feet
            down): the tree's rollouts from a snapshot of it, on the collector's engine."""
            nonlocal last_label, new
            if done():  # a signal or the budget since the last planner tick: no more labels
                return True
            tick = k // period
            if (ctrl.mode.value == 'WALK' and not np.any(status.in_swing)
                    and tick - last_label >= a.label_every):
                last_label = tick
                t_it = time.monotonic()
                snap = cc.snapshot(sim, ctrl)
                node = cc.Node(st.next_node, episode, -1, tick, -1, u.copy(), snap)
                st.next_node += 1
                sample, _ = cc.run_iteration(col, st, node, rollout_args)
                st.iterations += 1
                if sample is None:
                    st.dropped += 1
                else:
                    meta = [a.worker, episode, node.id, -1, tick, sample['fallen'], -1]
                    writer.write(cc.SAMPLE_TOPIC, cc.pack_sample(
                        sample['xc'], sample['maps'], sample['raw'], sample['factors'], meta))
                    st.samples += 1
                    new += 1
                st.collect_seconds += time.monotonic() - t_it
                if new and new % rollout_args.shard_iterations == 0 and sample is not None:
                    writer.close()
                    cc.save_state(out, st)
            return done()

        result = run_episode(sim, ctrl, policy, u, episode, a.duration,
                             planner_rate_hz=PLANNER_RATE_HZ,
                             terrain=TerrainConfig(kind='flat', seed=episode), on_plan=label)
        print(f'episode {episode}: u {np.round(u, 3)}, {result.reason} at {result.time:.1f} s;'
              f' {st.samples} samples in total', flush=True)
    writer.close()
    cc.save_state(out, st)
    rate = st.samples / max(st.collect_seconds, 1e-9) * 60.0
    print(f'aggregate_costmaps: {new} new samples ({st.samples} from worker {a.worker}), '
          f'{rate:.2f} samples/min of labelling', flush=True)
    return 0 if math.isfinite(rate) else 1


if __name__ == '__main__':
    sys.exit(main())
