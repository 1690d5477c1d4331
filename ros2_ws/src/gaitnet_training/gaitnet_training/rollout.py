"""The batched rollout engine: N robots (sim + controller) in lockstep, the tick order once.

Every in-process path (the evaluation loop, the PPO env, the cost-map collector and the
benches) runs this order, which is the ROS graph's in lockstep. For each robot, tick k:

    state = sim.state()                 # read()
    cmd = ctrl.step(state)              # control()
    at a planner tick:                  # the caller, between advance() calls
        hm = sim.heightmap(); ctrl.update_heightmap(hm)
        the policy decides; ctrl.submit_action(as_float32(a))  (starts at the next step)
    sim.step(cmd)                       # physics()
    term = sim.termination()            # terminate(): a done robot stops ticking

`Rollout.start(rows)` runs read + control of a robot's first tick and stops at the planner
point; `advance(n)` runs the rest of the tick (physics, termination) and n - 1 full ticks,
then read + control of the next tick, so it stops at the next planner point again: one
`advance(planner_period)` per decision. Robots that terminate stop (their `done` is set and
`term[i]` says why); the others go on.

The controller is one `BatchController` of all N robots: it steps the robots in one call
with array math over the batch. The sims are N `Go1Sim`s (each has its own terrain, so
its own MjModel) behind one `SimBatch`: their states are read into one `RobotStateBatch`,
their PD law runs as one array expression and their terminations as arrays; per robot
only the MjData copies and the MuJoCo step remain, and each robot's state is copied out
right after its step, in the same loop. (Reading the state right after the physics step,
before the termination check, changes nothing: the check only reads.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import time

from gaitnet_common.types import (
    FootstepAction,
    HeightMap,
    JointCommandBatch,
    RobotStateBatch,
    as_float32,
)
from gaitnet_control.batch_controller import DAMPING
from gaitnet_sim.sim import Go1Sim, SimBatch
from gaitnet_sim.terminations import RUNNING, Termination, termination_of
import numpy as np

# The controller's latched safety stop (roll or pitch beyond its tilt_limit) as a failure
# (the PPO env ends episodes on it; the evaluation does not, as the ROS graph does not).
CONTROLLER_DAMPING = Termination(terminated=True, reason='controller_damping')

TickHook = Callable[['Rollout', np.ndarray], None]
# Stages Rollout times (s, summed over calls; see take_timing). 'mpc' is the build + solve
# part of 'controller'; 'physics' includes the state readout after each step ('state' is
# the readout of start/observe only); 'heightmap', 'reset' and 'reward' are the callers'
# (the env's).
TIMING_KEYS: tuple[str, ...] = ('state', 'controller', 'mpc', 'heightmap', 'physics',
                                'termination', 'reset', 'reward')


class Rollout:
    """N sims and one batched controller of N robots, stepped in the graph's tick order."""

    def __init__(self, sims: Sequence[Go1Sim], ctrl, damping_ends: bool = False,
                 on_tick: TickHook | None = None) -> None:
        if ctrl.n != len(sims):
            raise ValueError(f'{len(sims)} sims need a controller of {len(sims)} robots, '
                             f'got {ctrl.n}')
        self.sims = list(sims)
        self.batch = SimBatch(self.sims)
        self.ctrl = ctrl
        self.n = len(self.sims)
        self.damping_ends = damping_ends
        self.on_tick = on_tick  # called after control() of every tick with the active rows
        self.states = RobotStateBatch.empty(self.n)
        self.cmds = JointCommandBatch.zeros(self.n)
        self.active = np.zeros(self.n, dtype=bool)  # robots that tick
        self.term: list[Termination] = [RUNNING] * self.n
        self.ticks = 0  # physics ticks run by all robots (a counter callers drain)
        self.ticks_of = np.zeros(self.n, dtype=np.int64)  # physics ticks per robot since start
        self.timing = dict.fromkeys(TIMING_KEYS, 0.0)

    def __len__(self) -> int:
        return self.n

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: robots whose episode ended (see term)."""
        return np.array([t.done for t in self.term])

    # -------------------------------------------------------------- the stages of a tick

    def read(self, rows: np.ndarray) -> None:
        """State of the listed robots into self.states."""
        t0 = time.perf_counter()
        self.batch.read(self.states, rows)
        self.timing['state'] += time.perf_counter() - t0

    def control(self, rows: np.ndarray) -> None:
        """One controller step of the listed robots; their commands into self.cmds."""
        t0 = time.perf_counter()
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        solves = self.ctrl.mpc_solves.copy()
        out = self.ctrl.step(self.states, active=mask)
        for name in ('q', 'qd', 'kp', 'kd', 'tau'):
            getattr(self.cmds, name)[rows] = getattr(out, name)[rows]
        solved = self.ctrl.mpc_solves != solves
        if solved.any():
            self.timing['mpc'] += float(self.ctrl.mpc_solve_ms[solved].sum()) * 1e-3
        self.timing['controller'] += time.perf_counter() - t0
        if self.on_tick is not None:
            self.on_tick(self, rows)

    def physics(self, rows: np.ndarray, read: bool = False) -> None:
        """Apply each listed robot's command for one physics step; with `read`, also read
        their new states into self.states (in the step's loop: SimBatch.step(read=))."""
        t0 = time.perf_counter()
        self.batch.step(self.cmds, rows, read=self.states if read else None)
        self.ticks += len(rows)
        self.ticks_of[rows] += 1
        self.timing['physics'] += time.perf_counter() - t0

    def take_timing(self) -> dict[str, float]:
        """Seconds per stage since the last call (then zeroed)."""
        out, self.timing = self.timing, dict.fromkeys(TIMING_KEYS, 0.0)
        return out

    def terminate(self, rows: np.ndarray) -> None:
        """Termination of the listed robots, whose state read() has just read; a done robot
        leaves `active`."""
        t0 = time.perf_counter()
        codes = self.batch.termination_codes(rows, read=self.states)
        damped = (codes == 0) & (self.ctrl.mode[rows] == DAMPING) if self.damping_ends else None
        for k in np.flatnonzero(codes != 0):
            self.term[rows[k]] = termination_of(codes[k])
        if damped is not None:
            for i in rows[damped]:
                self.term[i] = CONTROLLER_DAMPING
        self.active[rows[codes != 0]] = False
        if damped is not None:
            self.active[rows[damped]] = False
        self.timing['termination'] += time.perf_counter() - t0

    # -------------------------------------------------------------- episodes

    def start(self, rows: Sequence[int] | None = None, observe: bool = True) -> None:
        """Begin ticking the listed robots (default all) at their current sim state, and
        with `observe` run read + control of their first tick (the planner point). Reset
        (or restore) sims and controllers before."""
        rows = self._rows(rows)
        for i in rows:
            self.term[i] = RUNNING
        self.active[rows] = True
        self.ticks_of[rows] = 0
        if observe:
            self.observe(rows)

    def observe(self, rows: Sequence[int] | None = None) -> None:
        """Read + control of the active robots among rows: the first half of a tick, up to
        the planner point (after advance(..., final=True) or start(observe=False))."""
        live = self._live(rows)
        if live.size:
            self.read(live)
            self.control(live)

    def advance(self, n: int, rows: Sequence[int] | None = None, final: bool = False) -> None:
        """Finish the current tick of the active robots (among rows) and run n - 1 more,
        stopping after read + control of the n-th next tick (the next planner point), or,
        with `final`, right after the n-th physics step and termination (an episode's
        last tick: nothing reads or controls past it)."""
        if n < 1:
            raise ValueError(f'advance needs n >= 1 ticks, got {n}')
        for j in range(n):
            live = self._live(rows)
            if live.size == 0:
                return
            self.physics(live, read=True)
            self.terminate(live)
            if final and j == n - 1:
                return
            live = live[self.active[live]]
            if live.size:
                self.control(live)

    def heightmap(self, i: int) -> HeightMap:
        """Robot i's height map now, handed to its controller too (a planner tick)."""
        hm = self.sims[i].heightmap()
        self.ctrl.update_heightmap(i, hm)
        return hm

    def submit(self, i: int, action: FootstepAction) -> tuple[bool, str]:
        """Robot i's footstep action as a ROS message would carry it (float32 fields)."""
        return self.ctrl.submit_action(i, as_float32(action))

    def _rows(self, rows: Sequence[int] | None) -> np.ndarray:
        return np.arange(self.n) if rows is None else np.asarray(rows, dtype=np.int64)

    def _live(self, rows: Sequence[int] | None) -> np.ndarray:
        rows = self._rows(rows)
        return rows[self.active[rows]]


__all__ = ['CONTROLLER_DAMPING', 'Rollout', 'TIMING_KEYS', 'TickHook']
