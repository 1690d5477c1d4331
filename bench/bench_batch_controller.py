"""Controller tick cost per robot without the MPC: the single-robot Controller against
BatchController at N = 1, 16 and 64, side by side in one run.

Every variant steps its robots (flat ground, the scripted crawl at 0.1 m/s, from a stand-up)
through the same ticks; the time of each step() minus the time spent in the MPC (problem
assembly and solve) is the tick cost; divided by N it is the cost per robot. When the
controller of commit 971c442 is checked out (`git worktree add /tmp/oldctrl 971c442`, or
GAITNET_OLD_CONTROL=<its ros2_ws/src/gaitnet_control>), its Controller runs too, as
`old Controller`, loaded from a renamed copy of its package.
"""

from __future__ import annotations

from collections.abc import Callable
import importlib
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

from gaitnet_common.types import RobotStateBatch
from gaitnet_control.batch_controller import BatchController
from gaitnet_control.config import ControllerConfig
from gaitnet_control.controller import Controller
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from bench.harness import Results, summarize

WARMUP_TICKS = 1100  # stand-up and stand: WALK from 1.0 s
TICKS = 600  # measured walking ticks
U = np.array([0.1, 0.0, 0.0])
OLD_SRC = Path(os.environ.get('GAITNET_OLD_CONTROL', '/tmp/oldctrl/ros2_ws/src/gaitnet_control'))


def _old_controller_class() -> type | None:
    """The Controller of the package at OLD_SRC, imported as gaitnet_control_old."""
    src = OLD_SRC / 'gaitnet_control'
    if not (src / 'controller.py').exists():
        return None
    tmp = Path(tempfile.mkdtemp()) / 'gaitnet_control_old'
    tmp.mkdir()
    for f in src.glob('*.py'):
        text = f.read_text().replace('gaitnet_control.', 'gaitnet_control_old.')
        (tmp / f.name).write_text(text)
    sys.path.insert(0, str(tmp.parent))
    return importlib.import_module('gaitnet_control_old.controller').Controller


class _Timer:
    """Wraps a method to add its wall time to `spent`."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.spent = 0.0

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        out = self.fn(*args)
        self.spent += time.perf_counter() - t0
        return out


def _sims(n: int) -> list[Go1Sim]:
    sims = [Go1Sim(SimConfig(physics_dt=0.001, terrain=TerrainConfig(kind='flat')))
            for _ in range(n)]
    for s in sims:
        s.reset(0)
    return sims


def _planner() -> ScriptedPlanner:
    return ScriptedPlanner(ScriptedConfig(pattern='crawl', swing_duration=0.2))


class _Single:
    """One single-robot controller (`make()`) on its own sim."""

    def __init__(self, make: Callable[[], Any]) -> None:
        self.n = 1
        self.sim = _sims(1)[0]
        self.ctrl = make()
        inner = self.ctrl.batch if hasattr(self.ctrl, 'batch') else self.ctrl
        name = 'solve_mpc' if hasattr(self.ctrl, 'batch') else '_solve_mpc'
        self.timer = _Timer(getattr(inner, name))
        setattr(inner, name, self.timer)  # the step calls it through the instance
        self.planner = _planner()
        self.ctrl.set_command(U)
        self.state = self.sim.state()

    def tick(self, k: int) -> float:
        if k % 40 == 0:
            self.ctrl.submit_action(self.planner(self.state, U, self.ctrl.status()))
        spent = self.timer.spent
        t0 = time.perf_counter()
        cmd = self.ctrl.step(self.state)
        dt = time.perf_counter() - t0 - (self.timer.spent - spent)
        self.sim.step(cmd)
        self.state = self.sim.state()
        return dt


class _Batch:
    """A BatchController of n robots, each on its own sim."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.sims = _sims(n)
        self.ctrl = BatchController(n, ControllerConfig())
        self.timer = _Timer(self.ctrl.solve_mpc)
        self.ctrl.solve_mpc = self.timer
        self.planners = [_planner() for _ in range(n)]
        self.states = RobotStateBatch.stack([s.state() for s in self.sims])
        for i in range(n):
            self.ctrl.set_command(i, U)

    def tick(self, k: int) -> float:
        ctrl, states = self.ctrl, self.states
        if k % 40 == 0:
            for i in range(self.n):
                ctrl.submit_action(i, self.planners[i](states.row(i), U, ctrl.status(i)))
        spent = self.timer.spent
        t0 = time.perf_counter()
        cmds = ctrl.step(states)
        dt = time.perf_counter() - t0 - (self.timer.spent - spent)
        for i, s in enumerate(self.sims):
            s.step(cmds.row(i))
            states.set_row(i, s.state())
        return dt


def run(results: Results) -> None:
    t0 = time.perf_counter()
    BatchController(64, ControllerConfig())
    results.add(summarize('batch_controller/construct_n64', np.array([time.perf_counter() - t0]),
                          's'))
    t0 = time.perf_counter()
    Controller()
    results.add(summarize('batch_controller/construct_controller (prepared solvers)',
                          np.array([time.perf_counter() - t0]), 's'))
    variants: dict[str, Any] = {}
    old = _old_controller_class()
    if old is not None:
        variants['old Controller'] = _Single(old)
    variants['Controller (N=1 view)'] = _Single(Controller)
    for n in (1, 16, 64):
        variants[f'BatchController N={n}'] = _Batch(n)
    # All variants advance tick by tick in one loop (in turn, the order rotating), so that
    # the load of the machine weighs on each alike.
    costs: dict[str, list[float]] = {name: [] for name in variants}
    names = list(variants)
    for k in range(WARMUP_TICKS + TICKS):
        shift = k % len(names)
        for name in names[shift:] + names[:shift]:
            v = variants[name]
            dt = v.tick(k)
            if k >= WARMUP_TICKS:
                costs[name].append(dt * 1e6 / v.n)
    means = {}
    for name in names:
        m = results.add(summarize(f'batch_controller/{name}, per robot',
                                  np.array(costs[name]), 'us'))
        means[name] = m.p50
    base_name = names[0]
    print(f'median tick cost per robot without the MPC, {base_name} / each: '
          + ', '.join(f'{k}: {means[base_name] / v:.2f}x' for k, v in means.items()),
          flush=True)
