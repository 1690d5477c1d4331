"""Survival of a policy walking on flat ground (issue check: the single-leg baseline, 20 s).

    python training/flat_survival.py --policy single_leg --seeds 20 --speed 0.05
    python training/flat_survival.py --policy gaitnet --seeds 5 --json results/flat.json

Each seed is one in-process episode (gaitnet_training.loop) on flat ground with a random
initial heading in +-init_yaw rad (the seed's only effect on flat ground: without it every
seed would be the same episode). Prints one line per episode and the survival; --json
writes the episodes and the summary. Exit 0 when the run completed (whatever the survival).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')


from gaitnet_training.loop import run_episode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--policy', default='single_leg')
    p.add_argument('--costmap', default='', help="cost-map checkpoint ('' = models/)")
    p.add_argument('--gaitnet', default='', help="GaitNet checkpoint ('' = models/)")
    p.add_argument('--seeds', type=int, default=20)
    p.add_argument('--first-seed', type=int, default=0)
    p.add_argument('--speed', type=float, default=0.05, help='forward command, m/s')
    p.add_argument('--duration', type=float, default=20.0)
    p.add_argument('--init-yaw', type=float, default=0.3, help='rad, random start heading')
    p.add_argument('--json', default='', help='write the results here')
    a = p.parse_args(argv)
    if a.seeds < 1 or a.duration <= 0 or a.init_yaw < 0:
        p.error('--seeds >= 1, --duration > 0, --init-yaw >= 0')

    from gaitnet_control.controller import Controller
    from gaitnet_planner.checkpoints import CheckpointError, default_model_path, file_digest
    from gaitnet_planner.policies import PlannerConfig, make_policy
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    import torch

    torch.set_num_threads(1)
    try:
        policy = make_policy(PlannerConfig(policy=a.policy, costmap_model=a.costmap,
                                           gaitnet_model=a.gaitnet))
    except (CheckpointError, ValueError) as exc:
        print(f'flat_survival.py: error: {exc}', file=sys.stderr)
        return 2
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat'), episode_duration=a.duration,
                           init_yaw_range=a.init_yaw))
    rows = []
    t0 = time.perf_counter()
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        r = run_episode(sim, Controller(), policy, a.speed, seed, a.duration,
                        terrain=TerrainConfig(kind='flat', seed=seed))
        rows.append({'seed': seed, 'survived': r.survived, 'reason': r.reason,
                     'time': round(r.time, 3), 'distance': round(r.distance, 4),
                     'steps': r.steps})
        print(f'seed {seed}: {r.reason} at {r.time:.2f} s, {r.steps} steps, '
              f'{r.distance:.2f} m', flush=True)
    survival = sum(r['survived'] for r in rows) / len(rows)
    costmap_file = Path(a.costmap or default_model_path('costmap'))
    if a.policy.startswith('gaitnet') and not a.costmap:
        from gaitnet_planner.policies import paired_costmap
        costmap_file = paired_costmap(a.gaitnet or default_model_path(a.policy))
    summary = {'policy': a.policy, 'costmap': costmap_file.name,
               'costmap_sha256': file_digest(costmap_file)[:12],
               'gaitnet': a.gaitnet, 'speed': a.speed, 'duration': a.duration,
               'init_yaw': a.init_yaw, 'episodes': len(rows), 'survival': survival,
               'wall_s': round(time.perf_counter() - t0, 1), 'episodes_detail': rows}
    print(f'{a.policy}: survived {sum(r["survived"] for r in rows)}/{len(rows)} '
          f'({100 * survival:.0f}%) of {a.duration:g} s on flat ground at {a.speed} m/s')
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(summary, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
