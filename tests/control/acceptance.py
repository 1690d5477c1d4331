"""Acceptance figures of the controller core (issue 4), measured on the MuJoCo sim.

Run from the repository root:

    S=ros2_ws/src; PYTHONPATH=$S/gaitnet_common:$S/gaitnet_sim:$S/gaitnet_control:tests/control \\
        .venv/bin/python tests/control/acceptance.py [--seconds 20] [--seeds 0,1,2] [--stiff-feet]

Prints: standing (contact and MPC normal force vs m g, height error, xy drift), the scripted
walking scenarios on flat ground and on 10 % void strips (survival, mean speed or turn rate
vs command), landing errors over all touchdowns, and the fault checks.
"""

from __future__ import annotations

import argparse
import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

from control_harness import make_sim, run_closed_loop, stiffen_feet, void_query  # noqa: E402
from gaitnet_common.types import FootstepAction  # noqa: E402
from gaitnet_control.controller import Controller, ControllerConfig, Mode  # noqa: E402
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner  # noqa: E402
import numpy as np  # noqa: E402

SCENARIOS = (  # name, pattern, swing s, u
    ('a crawl 0.05 m/s', 'crawl', 0.24, (0.05, 0.0, 0.0)),
    ('a crawl 0.10 m/s', 'crawl', 0.24, (0.10, 0.0, 0.0)),
    ('a crawl 0.20 m/s', 'crawl', 0.24, (0.20, 0.0, 0.0)),
    ('b diagonal 0.20 m/s', 'diagonal', 0.20, (0.20, 0.0, 0.0)),
    ('c turn 0.4 rad/s', 'crawl', 0.24, (0.0, 0.0, 0.4)),
)
SETTLE = 1.5  # s: stand-up + settle before the WALK measurements start
CONFIG = ControllerConfig()  # --stance-hold changes it


def standing(seconds: float) -> None:
    sim, ctrl = make_sim(), Controller(CONFIG)
    log = run_closed_loop(sim, ctrl, seconds + SETTLE)
    t = np.array(log.times)
    w = t >= SETTLE
    pos = np.array(log.base_pos)[w]
    weight = ctrl.kin.rigid_body.mass * 9.81
    contact = np.mean(np.array(log.contact_fz)[w])
    mpc = np.mean(np.array(log.mpc_fz)[w])
    drift = np.max(np.linalg.norm(pos[:, :2] - pos[0, :2], axis=1))
    print(f'standing {seconds:.0f} s (flat): m g = {weight:.2f} N')
    print(f'  contact normal sum (MuJoCo) mean {contact:.2f} N = {contact / weight:.4f} m g')
    print(f'  MPC fz sum mean {mpc:.2f} N = {mpc / weight:.4f} m g')
    print(f'  base height: target {ctrl.cfg.body_height:.3f} m, max |error| '
          f'{np.max(np.abs(pos[:, 2] - ctrl.cfg.body_height)) * 100:.2f} cm, '
          f'mean {np.mean(pos[:, 2]):.4f} m')
    print(f'  xy drift max {drift * 100:.2f} cm')


def walking(seconds: float, terrains: list[tuple[str, int]], stiff: bool) -> np.ndarray:
    errors = []
    print(f'walking scenarios, {seconds:.0f} s each (speed measured after {SETTLE + 1} s)')
    print(f'  {"scenario":<22}{"terrain":<14}{"result":<22}{"measured":>10}{"cmd":>7}'
          f'{"ratio":>7}{"steps":>7}{"land med":>10}{"p99":>8}{"mpc fail":>9}')
    for name, pattern, swing, u in SCENARIOS:
        for terrain, seed in terrains:
            sim = make_sim(terrain, 0.1 if terrain == 'strip' else 0.0, seed)
            ctrl = Controller(CONFIG)
            planner = ScriptedPlanner(ScriptedConfig(pattern=pattern, swing_duration=swing),
                                      void_query(sim))
            log = run_closed_loop(sim, ctrl, seconds, u=np.array(u), planner=planner,
                                  seed=seed, after_reset=stiffen_feet if stiff else None)
            t, pos = np.array(log.times), np.array(log.base_pos)
            yaw = np.unwrap(np.array(log.yaw))
            w = t >= SETTLE + 1.0
            if u[2] != 0.0:
                measured, cmd = (yaw[w][-1] - yaw[w][0]) / (t[w][-1] - t[w][0]), u[2]
            else:
                measured, cmd = (pos[w][-1, 0] - pos[w][0, 0]) / (t[w][-1] - t[w][0]), u[0]
            status = ctrl.status()
            errs = ctrl.legs.landing_errors()
            errors.extend(errs)
            result = (f'FELL {log.reason} {t[-1]:.1f}s' if log.terminated
                      else f'ok {seconds:.0f} s')
            label = f'{terrain}' + (f' s{seed}' if terrain == 'strip' else '')
            print(f'  {name:<22}{label:<14}{result:<22}{measured:>10.3f}{cmd:>7.2f}'
                  f'{measured / cmd:>7.2f}{status.touchdowns:>7d}'
                  f'{np.median(errs) * 100:>8.2f}cm{np.percentile(errs, 99) * 100:>6.2f}cm'
                  f'{status.mpc_failures:>9d}', flush=True)
    return np.array(errors)


def faults() -> None:
    sim, ctrl = make_sim(), Controller(CONFIG)
    state = sim.reset(0)

    def run(n: int, age: float = 0.0) -> None:
        nonlocal state
        for _ in range(n):
            sim.step(ctrl.step(state, age))
            state = sim.state()

    run(1200)
    z0 = state.base_pos[2]
    print('faults:')
    ok = ctrl.submit_action(FootstepAction(leg=0, dx=0.03, duration=0.25))
    run(5)
    checks = [
        ('leg in swing', FootstepAction(leg=0, duration=0.2)),
        ('third leg', None),
        ('NaN dx', FootstepAction(leg=1, dx=float('nan'), duration=0.2)),
        ('duration 0.35 s', FootstepAction(leg=1, duration=0.35)),
        ('duration 0.05 s', FootstepAction(leg=1, duration=0.05)),
    ]
    print(f'  FL swing accepted: {ok}')
    for label, action in checks:
        if action is None:
            print(f'  second leg RR: {ctrl.submit_action(FootstepAction(leg=3, duration=0.25))}')
            run(1)
            action = FootstepAction(leg=1, duration=0.2)
        print(f'  {label}: {ctrl.submit_action(action)}')
    run(500)
    s = ctrl.status()
    print(f'  counters accepted {s.accepted} rejected {s.rejected}; mode {s.mode}; '
          f'height change {abs(state.base_pos[2] - z0) * 100:.2f} cm')
    run(100, age=0.1)
    print(f'  after 100 ms of stale state: mode {ctrl.mode.value} ({ctrl.mode_reason}), '
          f'base z {state.base_pos[2]:.3f} m')
    run(1)
    print(f'  state resumes: mode {ctrl.mode.value} ({ctrl.mode_reason})')
    run(1500)
    print(f'  1.5 s later: mode {ctrl.mode.value}, base z {state.base_pos[2]:.3f} m '
          f'(target {ctrl.cfg.body_height} m), stands again: {ctrl.mode is Mode.WALK}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--seeds', default='0,1,2', help='strip terrain seeds')
    parser.add_argument('--stiff-feet', action='store_true',
                        help='diagnostic: stiff foot contact (see control_harness)')
    parser.add_argument('--skip-flat', action='store_true')
    parser.add_argument('--stance-hold', default='', metavar='KP,KD',
                        help="the controller's stance hold gains (default: ControllerConfig's)")
    args = parser.parse_args()
    global CONFIG
    if args.stance_hold:
        kp, kd = (float(v) for v in args.stance_hold.split(','))
        CONFIG = ControllerConfig(stance_hold_kp=kp, stance_hold_kd=kd)
    standing(10.0)
    terrains = [] if args.skip_flat else [('flat', 0)]
    terrains += [('strip', int(s)) for s in args.seeds.split(',') if s]
    errors = walking(args.seconds, terrains, args.stiff_feet)
    print(f'landing error over {errors.size} touchdowns: median {np.median(errors) * 100:.2f} '
          f'cm, p99 {np.percentile(errors, 99) * 100:.2f} cm')
    faults()


if __name__ == '__main__':
    main()
