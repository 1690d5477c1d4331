"""Controller core timings: MPC build + solve, and the 1 kHz tick without the MPC.

Both are measured inside a closed loop on the MuJoCo sim (Go1Sim, flat ground), with the
scripted planner walking diagonal pairs at 0.2 m/s (two legs in swing, the largest variety
of QP sizes), after a standing phase; plus the standing QP on its own (120 variables).

MPC solvers, side by side in one run on QPs recorded from closed-loop episodes
(bench/mpc_episodes.py, >= 1,000 QPs): single-robot build + solve with OSQP and with DAQP,
each episode replayed through a fresh ConvexMpc, and their p50/p99 ratios; then
`solve_many` over 64 recorded problems (64 robots) against 64 single-robot solves.
"""

from __future__ import annotations

import dataclasses
import time

from gaitnet_control.controller import Controller, ControllerConfig
from gaitnet_control.kinematics import Kinematics
from gaitnet_control.mpc import SOLVERS, ConvexMpc, solve_many
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from bench.harness import Results, summarize
from bench.mpc_episodes import record_mpc_problems


def _walk_timings(seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sim = Go1Sim(SimConfig(physics_dt=0.001, terrain=TerrainConfig(kind='flat')))
    ctrl = Controller()
    planner = ScriptedPlanner(ScriptedConfig(pattern='diagonal', swing_duration=0.2))
    u = np.array([0.2, 0.0, 0.0])
    state = sim.reset(0)
    ctrl.set_command(u)
    mpc_ms, tick_us, mpc_tick_us = [], [], []
    for i in range(int(seconds / 0.001)):
        if i % 40 == 0:
            ctrl.submit_action(planner(state, u, ctrl.status()))
        solves = ctrl.mpc_solves
        t0 = time.perf_counter()
        cmd = ctrl.step(state)
        dt = (time.perf_counter() - t0) * 1e6
        if ctrl.mode.value in ('STAND', 'WALK'):
            if ctrl.mpc_solves != solves:
                mpc_ms.append(ctrl.mpc_solve_ms)
                mpc_tick_us.append(dt)
            else:
                tick_us.append(dt)
        sim.step(cmd)
        state = sim.state()
    return np.array(mpc_ms), np.array(tick_us), np.array(mpc_tick_us)


def run(results: Results) -> None:
    mpc_ms, tick_us, mpc_tick_us = _walk_timings(8.0)
    results.add(summarize('control/mpc_build_solve_walk', mpc_ms, 'ms',
                          target_p99='2 ms', solves=len(mpc_ms)))
    results.add(summarize('control/tick_without_mpc', tick_us, 'us', target_p99='300 us'))
    results.add(summarize('control/tick_with_mpc', mpc_tick_us, 'us'))

    ctrl = Controller()
    sim = Go1Sim(SimConfig(physics_dt=0.001, terrain=TerrainConfig(kind='flat')))
    state = sim.reset(0)
    for _ in range(1000):  # stand up and settle
        sim.step(ctrl.step(state))
        state = sim.state()
    results.time('control/mpc_build_solve_stand (120 vars)',
                 lambda: ctrl._solve_mpc(state), n=500, unit='ms')
    _solver_timings(results)


def _solver_timings(results: Results) -> None:
    recorded = record_mpc_problems()
    rb = Kinematics().rigid_body
    base = ControllerConfig().mpc_config()
    cfgs = {s: dataclasses.replace(base, solver=s) for s in SOLVERS}
    total = {s: [] for s in SOLVERS}
    for ep in recorded:  # both solvers per problem, in turn: the same load on both
        mpcs = {s: ConvexMpc(c, rb.mass, rb.inertia_base) for s, c in cfgs.items()}
        for m in mpcs.values():
            m.prepare()
        for p in ep.problems:
            for s, m in mpcs.items():
                t0 = time.perf_counter()
                m.solve(p)
                total[s].append((time.perf_counter() - t0) * 1e3)
    rows = {s: results.add(summarize(f'control/mpc_recorded_{s}', np.array(t), 'ms',
                                     qps=len(t)))
            for s, t in total.items()}
    o, d = rows['osqp'], rows['daqp']
    print(f'  ratio osqp/daqp build+solve: p50 {o.p50 / d.p50:.2f}x, p99 {o.p99 / d.p99:.2f}x '
          '(target p99 >= 3x)', flush=True)

    # 64 robots, each one recorded problem: solve_many vs 64 single-robot solves.
    problems = [p for ep in recorded for p in ep.problems][::17][:64]
    for s, c in cfgs.items():
        single, batch = [], []
        for _ in range(15):
            robots = [ConvexMpc(c, rb.mass, rb.inertia_base) for _ in problems]
            t0 = time.perf_counter()
            for m, p in zip(robots, problems, strict=True):
                m.solve(p)
            single.append((time.perf_counter() - t0) * 1e3 / len(problems))
            robots = [ConvexMpc(c, rb.mass, rb.inertia_base) for _ in problems]
            t0 = time.perf_counter()
            solve_many(robots, problems)
            batch.append((time.perf_counter() - t0) * 1e3 / len(problems))
        a = results.add(summarize(f'control/mpc_single_{s} (per robot, 64)', np.array(single),
                                  'ms'))
        b = results.add(summarize(f'control/mpc_solve_many_{s} (per robot, N=64)',
                                  np.array(batch), 'ms'))
        print(f'  {s}: solve_many per robot / single solve = {b.p50 / a.p50:.2f} (p50)',
              flush=True)
    # Against OSQP as a robot runs it: warm-started through its episode (the recorded
    # replay above), not the fresh solvers of the 64-robot rows (their set-up is timed).
    daqp_batch = results.measurements[-1]
    print(f'  daqp solve_many per robot / osqp single solve (warm, recorded p50) = '
          f'{daqp_batch.p50 / o.p50:.2f} (p50; target <= 0.20); / daqp single solve (recorded '
          f'p50) = {daqp_batch.p50 / d.p50:.2f}', flush=True)
