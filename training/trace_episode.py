"""Trace one evaluation episode decision by decision: why did this trial fail?

    python training/trace_episode.py --policy gaitnet --void-density 0.1 --velocity 0.1 \\
        --trial 10 --since 16

The episode is the one `evaluate.py` runs for that grid point and trial (same run seed, same
terrain and policy seed, a fresh controller), so a failure in results/*/results.csv can be
looked at here. One line per planner tick from --since on: base height, roll and pitch,
forward velocity, measured foot contacts, the controller's swing flags, each foot's distance
to the nearest void cell, and the decision (leg, offset, swing duration). The last line is the
episode's end (reason and time), which matches the results.csv row.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from evaluate import UsageError, build_policy, episode_seed, resolve_policy  # noqa: E402
from loop import run_episode  # noqa: E402

EDGE_SEARCH_M = 0.1  # feet farther than this from any void print as '>0.10'
EDGE_STEP_M = 0.0025  # radius step of the search, m


def roll_pitch_deg(q: np.ndarray) -> tuple[float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return math.degrees(roll), math.degrees(pitch)


def void_distance(terrain, x: float, y: float) -> float:
    """Distance (m, to EDGE_STEP_M) from (x, y) to the nearest void cell; inf past the search."""
    ang = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    for r in np.arange(0.0, EDGE_SEARCH_M, EDGE_STEP_M):
        if np.any(terrain.is_void(x + r * np.cos(ang), y + r * np.sin(ang))):
            return float(r)
    return math.inf


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--policy', required=True, help='as in evaluate.py')
    p.add_argument('--void-density', type=float, required=True)
    p.add_argument('--velocity', type=float, required=True, help='commanded vx, m/s')
    p.add_argument('--trial', type=int, required=True)
    p.add_argument('--seed', type=int, default=0, help='evaluate.py run seed (default 0)')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--since', type=float, default=0.0, help='first traced sim time, s')
    p.add_argument('--costmap', default='', help='cost-map checkpoint (default models/)')
    p.add_argument('--gaitnet', default='', help='GaitNet checkpoint (default models/)')
    args = p.parse_args(argv)
    if not 0.0 <= args.void_density <= 0.4:
        p.error(f'--void-density {args.void_density}: must be in [0, 0.4]')
    if args.trial < 0 or args.duration <= 0:
        p.error('--trial must be >= 0 and --duration > 0')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from gaitnet_common.constants import LEG_NAMES
    from gaitnet_control.controller import Controller
    from gaitnet_sim.sim import Go1Sim, SimConfig
    from gaitnet_sim.terrain import TerrainConfig
    import mujoco
    import torch

    torch.set_num_threads(1)
    try:
        spec = resolve_policy(args.policy, args.costmap, args.gaitnet)
    except UsageError as exc:
        print(f'trace_episode.py: {exc}', file=sys.stderr)
        return 2
    policy = build_policy(spec)
    seed = episode_seed(args.seed, args.void_density, args.velocity, args.trial)
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip'),
                           episode_duration=args.duration))
    print(f'{spec.name}: void density {args.void_density:g}, {args.velocity:g} m/s, trial '
          f'{args.trial} (episode seed {seed})')
    print('   t      z  roll pitch    vx  contact swing  void distance ' +
          ' '.join(f'{n:>5}' for n in LEG_NAMES) + '  -> decision')
    decide = policy.decide
    rot = np.zeros(9)

    def traced(state, hm, u, in_swing):
        d = decide(state, hm, u, in_swing)
        if state.time + 1e-9 >= args.since:
            roll, pitch = roll_pitch_deg(state.base_quat)
            mujoco.mju_quat2Mat(rot, state.base_quat)
            feet = state.base_pos + state.foot_pos_base @ rot.reshape(3, 3).T
            dist = [void_distance(sim.terrain, f[0], f[1]) for f in feet]
            a = d.action
            step = 'none' if a.leg < 0 else \
                f'{LEG_NAMES[a.leg]} ({a.dx:+.3f}, {a.dy:+.3f}) m in {a.duration:.3f} s'
            contact = ''.join(str(int(c)) for c in state.foot_contact)
            swing = ''.join(str(int(s)) for s in in_swing)
            edges = ' '.join('>0.10' if math.isinf(x) else f'{x:.3f}' for x in dist)
            print(f'{state.time:6.2f} {state.base_pos[2]:.3f} {roll:+5.1f} {pitch:+5.1f} '
                  f'{state.base_lin_vel[0]:+.2f}  {contact}    {swing}{" " * 17}{edges}'
                  f'  -> {step}', flush=True)
        return d

    policy.decide = traced
    terrain = TerrainConfig(kind='strip', void_density=args.void_density, seed=seed)
    r = run_episode(sim, Controller(), policy, args.velocity, seed, args.duration,
                    terrain=terrain)
    print(f'end: {r.reason} at {r.time:.3f} s, {r.distance:.3f} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
