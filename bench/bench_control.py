"""Controller core timings: MPC build + solve, and the 1 kHz tick without the MPC.

Both are measured inside a closed loop on the MuJoCo sim (Go1Sim, flat ground), with the
scripted planner walking diagonal pairs at 0.2 m/s (two legs in swing, the largest variety
of QP sizes), after a standing phase; plus the standing QP on its own (120 variables).
"""

from __future__ import annotations

import time

from gaitnet_control.controller import Controller
from gaitnet_control.scripted import ScriptedConfig, ScriptedPlanner
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from bench.harness import Results, summarize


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
