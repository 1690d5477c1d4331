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
from collections.abc import Callable
from dataclasses import dataclass, replace
import math
import sys
from typing import Any

from gaitnet_common.types import FootstepAction
from gaitnet_sim.protocol import PROTOCOLS
import numpy as np

from gaitnet_training.evaluation import runner
from gaitnet_training.evaluation.spec import (
    DEFAULT_SEED_SET,
    MAX_DENSITY,
    SEED_SETS,
    Task,
    UsageError,
    episode_seed,
    resolve_policy,
    run_seed,
)

EDGE_SEARCH_M = 0.1  # feet farther than this from any void print as '>0.10'
EDGE_STEP_M = 0.0025  # radius step of the search, m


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
    p.add_argument('--seed', default=DEFAULT_SEED_SET, metavar='NAME|N',
                   help=f'evaluate.py run seed: {", ".join(SEED_SETS)} or an integer '
                        f'(default {DEFAULT_SEED_SET}, as evaluate.py)')
    p.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    p.add_argument('--protocol', choices=tuple(PROTOCOLS), default='thesis',
                   help="as in evaluate.py: the folder's config.json protocol name (folders "
                        "without one ran 'project')")
    p.add_argument('--since', type=float, default=0.0, help='first traced sim time, s')
    p.add_argument('--costmap', default='', help='cost-map checkpoint (default models/)')
    p.add_argument('--gaitnet', default='', help='GaitNet checkpoint (default models/)')
    p.add_argument('--support-margin', type=float, default=None, metavar='M',
                   help="the planner's support filter, as in evaluate.py (default off)")
    p.add_argument('--overlap-min-speed', type=float, default=None, metavar='V',
                   help="the planner's overlap rule, as in evaluate.py (default: the "
                        "planner's; 0 = off)")
    p.add_argument('--stance-hold', default=None, metavar='KP,KD',
                   help="the controller's stance hold, as in evaluate.py")
    p.add_argument('--contact-loss', default=None, metavar='S',
                   help="the controller's contact-loss time, as in evaluate.py")
    args = p.parse_args(argv)
    try:
        args.seed = run_seed(args.seed)
    except UsageError as exc:
        p.error(str(exc))
    cap = MAX_DENSITY[args.protocol]
    if not 0.0 <= args.void_density <= cap:
        p.error(f'--void-density {args.void_density}: must be in [0, {cap}] with --protocol '
                f'{args.protocol}')
    if args.trial < 0 or args.duration <= 0:
        p.error('--trial must be >= 0 and --duration > 0')
    return args


@dataclass
class Tick:
    """The robot at one planner tick (or at the episode's end), as traced."""

    t: float  # s, sim time
    z: float  # m, base height
    roll: float  # deg
    pitch: float  # deg
    vx: float  # m/s, base frame
    contact: np.ndarray  # (4,) bool, measured foot contacts
    in_swing: np.ndarray  # (4,) bool, the controller's swing flags
    feet: np.ndarray  # (4, 3) world foot positions, m
    void_dist: list[float]  # per foot, m to the nearest void (inf past EDGE_SEARCH_M)
    action: FootstepAction | None  # the decision of this tick (None at the end)


def make_tick(state, in_swing: np.ndarray, terrain, action: FootstepAction | None) -> Tick:
    from gaitnet_common.geometry import mat_to_rpy, quat_to_mat

    rot = quat_to_mat(state.base_quat)
    feet = state.base_pos + state.foot_pos_base @ rot.T
    roll, pitch = np.degrees(mat_to_rpy(rot)[:2])
    return Tick(float(state.time), float(state.base_pos[2]), float(roll), float(pitch),
                float(state.base_lin_vel[0]), np.asarray(state.foot_contact, dtype=bool).copy(),
                np.asarray(in_swing, dtype=bool).copy(), feet,
                [void_distance(terrain, f[0], f[1]) for f in feet], action)


def run_traced(spec, void_density: float, velocity: float, trial: int, seed: int = 0,
               duration: float = 20.0, since: float = 0.0,
               on_tick: Callable[[Tick], None] | None = None) -> tuple[Any, Tick, int]:
    """Run evaluate.py's episode for (void density, velocity, trial) with `spec`'s policy.

    on_tick(tick) is called at every planner tick from `since` on. Returns the EpisodeResult,
    the Tick of the final state (the end of the episode) and the episode seed.
    """
    runner.init_worker(spec, duration)  # the evaluation's sim, policy and episode code
    sim, policy = runner.WORKER['sim'], runner.WORKER['policy']
    controller = runner.WORKER['make_controller']()
    ep_seed = episode_seed(seed, void_density, velocity, trial)
    decide = policy.decide

    def traced(state, hm, u, in_swing):
        d = decide(state, hm, u, in_swing)
        if on_tick is not None and state.time + 1e-9 >= since:
            on_tick(make_tick(state, in_swing, sim.terrain, d.action))
        return d

    policy.decide = traced
    result = runner.run_task_episode(
        Task(void_density, velocity, trial, ep_seed), controller)
    end = make_tick(sim.state(), controller.legs.in_swing(), sim.terrain, None)
    return result, end, ep_seed


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from gaitnet_common.constants import LEG_NAMES
    import torch

    torch.set_num_threads(1)
    try:
        spec = resolve_policy(args.policy, args.costmap, args.gaitnet)
    except UsageError as exc:
        print(f'trace_episode.py: {exc}', file=sys.stderr)
        return 2
    spec = replace(spec, protocol=args.protocol)
    if args.support_margin is not None:
        spec = replace(spec, support_margin=args.support_margin)
    try:
        spec = spec.with_overlap_min_speed(args.overlap_min_speed)
        spec = spec.with_controller(args.stance_hold, args.contact_loss)
    except UsageError as exc:
        print(f'trace_episode.py: {exc}', file=sys.stderr)
        return 2
    seed = episode_seed(args.seed, args.void_density, args.velocity, args.trial)
    print(f'{spec.name}: void density {args.void_density:g}, {args.velocity:g} m/s, trial '
          f'{args.trial} (episode seed {seed})')
    print('   t      z  roll pitch    vx  contact swing  void distance ' +
          ' '.join(f'{n:>5}' for n in LEG_NAMES) + '  -> decision')

    def show(k: Tick) -> None:
        a = k.action
        step = 'none' if a.leg < 0 else \
            f'{LEG_NAMES[a.leg]} ({a.dx:+.3f}, {a.dy:+.3f}) m in {a.duration:.3f} s'
        contact = ''.join(str(int(c)) for c in k.contact)
        swing = ''.join(str(int(s)) for s in k.in_swing)
        edges = ' '.join('>0.10' if math.isinf(x) else f'{x:.3f}' for x in k.void_dist)
        print(f'{k.t:6.2f} {k.z:.3f} {k.roll:+5.1f} {k.pitch:+5.1f} {k.vx:+.2f}  {contact}    '
              f'{swing}{" " * 17}{edges}  -> {step}', flush=True)

    r, _, _ = run_traced(spec, args.void_density, args.velocity, args.trial, args.seed,
                         args.duration, args.since, show)
    print(f'end: {r.reason} at {r.time:.3f} s, {r.distance:.3f} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
