"""The in-process closed loop: sim + controller + footstep policy, N episodes side by side.

`run_episodes` (and `run_episode`, one robot) drive the batched rollout engine
(gaitnet_training.rollout), which runs the exact per-tick order of the ROS graph in lockstep, so
the two paths feed the controller identical numbers (actions go through `as_float32`, like
a ROS message). For each robot:

    ctrl.set_command(u)                                   # once, at the start
    for tick k = 0, 1, ...:
        state = sim.state()
        cmd = ctrl.step(state)
        if k % planner_period_ticks == 0:                 # 25 Hz at 1 kHz physics
            hm = sim.heightmap()
            ctrl.update_heightmap(hm)
            status = ctrl.status()
            decision = policy.decide(state, hm, u, status.in_swing)
            ctrl.submit_action(as_float32(decision.action))   # starts at the next step()
        sim.step(cmd)
        term = sim.termination()                          # stop when term.done

The controller walks by itself (STANDUP -> STAND -> WALK, about 1 s); actions submitted
before WALK are rejected by it and counted in `EpisodeResult.rejected_not_walking`.

A policy is any object with `decide(state, heightmap, u, in_swing)` returning something with
an `.action` (a FootstepAction) and optionally `reset(seed)`: the planner's
SingleLegPolicy/GaitNetPolicy, or gaitnet_planner.scripted_policy.ScriptedPolicy (the
controller's scripted crawl as a non-learning reference; the ROS planner node's
`policy: scripted` runs the same class).

Determinism: the sim resets exactly, but a reused Controller keeps its OSQP solvers'
warm start and adapted rho from the previous episode, which changes the result in the
last digits and, over 20 s, sometimes the outcome. Pass a fresh Controller per episode for
results that do not depend on what ran before (training/evaluate.py does).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
import time
from typing import Any, Protocol

from gaitnet_common.constants import NO_ACTION, NUM_LEGS, PLANNER_RATE_HZ
from gaitnet_common.types import HeightMap, RobotState, as_float32
from gaitnet_control.controller import Controller
from gaitnet_sim.sim import Go1Sim
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from gaitnet_training.rollout import Rollout

NOT_WALKING = 'controller is not in WALK mode'
PlanHook = Callable[[int, RobotState, HeightMap, Any], bool]


class EpisodePolicy(Protocol):
    """What the loop needs from a policy (gaitnet_planner.policies.Policy satisfies it)."""

    def decide(self, state: RobotState, heightmap: HeightMap, u: np.ndarray,
               in_swing: np.ndarray) -> Any:
        """Return an object with an `.action` FootstepAction."""


@dataclass
class SwingRecord:
    """One swing of one leg, as the controller ran it."""

    leg: int
    start: float  # s, sim time of lift-off
    duration: float  # s, lift-off to touchdown (early contact shortens it)


@dataclass
class EpisodeResult:
    """What one episode produced."""

    seed: int
    survived: bool  # the full duration without a failure termination
    reason: str  # termination reason; 'time_out' when it ran the full duration
    time: float  # s of sim time run
    distance: float  # m, x progress of the base from the start
    mean_speed: float  # m/s, x progress per second over the WALK part (nan if never walked)
    walk_start: float  # s, sim time WALK was entered (nan if never)
    steps: int  # accepted footstep actions
    decisions: int  # planner calls
    rejected: dict[str, int]  # rejected actions by reason (WALK-mode rejections included)
    rejected_not_walking: int  # actions rejected because the controller was not in WALK
    swings: list[SwingRecord]  # completed swings
    landing_errors: list[float]  # m, horizontal touchdown errors of the episode
    wall_time: float  # s of wall-clock time (run side by side: the batch's / its size)
    ticks: int  # physics ticks run
    trajectory: np.ndarray | None = None  # (T, nq) qpos every record_every ticks
    trajectory_dt: float = 0.0  # s between trajectory rows
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def swing_durations(self) -> list[float]:
        return [s.duration for s in self.swings]

    @property
    def steps_per_second(self) -> float:
        """Accepted footstep actions per second of walking (the thesis' cadence)."""
        walking = self.time - self.walk_start
        if not math.isfinite(walking) or walking <= 0.0:
            return 0.0
        return self.steps / walking

    @property
    def realtime_factor(self) -> float:
        """Sim seconds per wall-clock second."""
        return self.time / self.wall_time if self.wall_time > 0.0 else math.inf


class _SwingTracker:
    """Records the finished swings of N robots from the controller's (N, 4) in-swing flags,
    read every tick: a swing starts in the ctrl.step() of the tick whose state time is its
    start, and ends in the step that clears its flag (a leg cannot end one swing and start
    the next in one step: actions for a leg in swing are rejected)."""

    def __init__(self, n: int) -> None:
        self.in_swing = np.zeros((n, NUM_LEGS), dtype=bool)
        self.starts = np.zeros((n, NUM_LEGS))
        self.records: list[list[SwingRecord]] = [[] for _ in range(n)]

    def update(self, rows: np.ndarray, in_swing: np.ndarray, now: np.ndarray) -> None:
        changed = in_swing[rows] != self.in_swing[rows]
        if not changed.any():
            return
        for r, leg in zip(*np.nonzero(changed)):
            i = rows[r]
            if self.in_swing[i, leg]:
                self.records[i].append(SwingRecord(int(leg), float(self.starts[i, leg]),
                                                   float(now[i] - self.starts[i, leg])))
            else:
                self.starts[i, leg] = now[i]
            self.in_swing[i, leg] = not self.in_swing[i, leg]


def run_episode(sim: Go1Sim, controller: Controller, policy: EpisodePolicy, u: Any,
                seed: int, duration: float | None = None, record: bool = False,
                record_every: int = 20, planner_rate_hz: float = PLANNER_RATE_HZ,
                terrain: TerrainConfig | None = None,
                on_plan: PlanHook | None = None) -> EpisodeResult:
    """Run one episode with terrain seed `seed` (terrain: a new terrain config, else the
    sim's current one): `run_episodes` with one robot.

    u: [vx, vy, wz] velocity command (a scalar is vx). duration: s, default the sim's
    episode_duration (the sim's own time_out also ends it). record: keep qpos every
    `record_every` ticks for rendering. The policy is reset with `seed` when it has reset().
    on_plan(k, state, heightmap, status): called at every planner tick before the policy
    decides (training/aggregate_costmaps.py labels states there); returning True ends the
    episode with reason 'stopped', which is not a failure.
    """
    hook = None if on_plan is None else (lambda _i, *args: on_plan(*args))
    return run_episodes([sim], controller.batch, [policy], [u], [seed],
                        duration, record, record_every, planner_rate_hz,
                        None if terrain is None else [terrain], hook)[0]


def run_episodes(sims: Sequence[Go1Sim], ctrl: Any, policies: Sequence[EpisodePolicy],
                 us: Sequence[Any], seeds: Sequence[int], duration: float | None = None,
                 record: bool = False, record_every: int = 20,
                 planner_rate_hz: float = PLANNER_RATE_HZ,
                 terrains: Sequence[TerrainConfig] | None = None,
                 on_plan: PlanHook | None = None) -> list[EpisodeResult]:
    """Run N episodes side by side on the batched engine (gaitnet_training.rollout): robot i
    has sims[i], row i of the batched controller `ctrl`, policies[i], command us[i] and
    terrain seed seeds[i] (terrains[i]: a new terrain config for it). Each episode is what
    it would be alone (the robots share nothing), so the results equal N run_episode calls
    with fresh controllers. Arguments as run_episode's; on_plan is called with the robot
    index first: on_plan(i, k, state, heightmap, status)."""
    n = len(sims)
    if not (len(policies) == len(us) == len(seeds) == n) or ctrl.n != n:
        raise ValueError('sims, ctrl, policies, us and seeds need one entry per robot')
    cmds = []
    for u in us:
        u = np.array([float(u), 0.0, 0.0]) if np.ndim(u) == 0 else np.asarray(u, dtype=float)
        if u.shape != (3,):
            raise ValueError(f'u must be a scalar vx or [vx, vy, wz], got shape {u.shape}')
        cmds.append(u)
    dt = sims[0].cfg.physics_dt
    duration = sims[0].cfg.episode_duration if duration is None else float(duration)
    max_ticks = int(round(duration / dt))
    if max_ticks < 1:
        raise ValueError(f'duration {duration} s is shorter than one physics tick')
    period = int(round(1.0 / (planner_rate_hz * dt)))
    if period < 1:
        raise ValueError(f'planner rate {planner_rate_hz} Hz exceeds the physics rate')

    wall0 = time.perf_counter()
    starts = []
    for i, sim in enumerate(sims):
        starts.append(sim.reset(seeds[i], terrain=None if terrains is None else terrains[i]))
    ctrl.reset()
    for i in range(n):
        ctrl.touchdowns(i).clear()  # landing errors of this episode only
        if not ctrl.set_command(i, cmds[i]):
            raise ValueError(f'the controller rejected the command {cmds[i]}')
        if hasattr(policies[i], 'reset'):
            policies[i].reset(seeds[i])
    tracker = _SwingTracker(n)
    walk_start = np.full(n, math.nan)
    walk_x = np.full(n, math.nan)
    frames: list[list[np.ndarray]] = [[] for _ in range(n)]

    def on_tick(eng: Rollout, rows: np.ndarray) -> None:
        st = eng.states
        for i in rows:
            if math.isnan(walk_start[i]) and ctrl.mode_of(i).value == 'WALK':
                walk_start[i], walk_x[i] = st.time[i], float(st.base_pos[i, 0])
        tracker.update(rows, ctrl.in_swing, st.time)
        if record:
            for i in rows:
                if eng.ticks_of[i] % record_every == 0:
                    frames[i].append(eng.sims[i].data.qpos.copy())

    eng = Rollout(sims, ctrl, on_tick=on_tick)
    rejected: list[Counter[str]] = [Counter() for _ in range(n)]
    steps = np.zeros(n, dtype=np.int64)
    decisions = np.zeros(n, dtype=np.int64)
    stopped = np.zeros(n, dtype=bool)
    eng.start()
    k = 0  # ticks run (every robot still running has run the same)
    while True:
        for i in np.flatnonzero(eng.active):  # a planner tick: k is a multiple of period
            hm = eng.heightmap(i)
            status = ctrl.status(i)
            state = eng.states.row(i)
            if on_plan is not None and on_plan(i, k, state, hm, status):
                stopped[i] = True
                eng.active[i] = False
                continue
            decision = policies[i].decide(state, hm, cmds[i], status.in_swing)
            action = as_float32(decision.action)
            decisions[i] += 1
            ok, why = eng.submit(i, action)
            if action.leg != NO_ACTION:
                if ok:
                    steps[i] += 1
                else:
                    rejected[i][why] += 1
        if not eng.active.any():
            break
        n_ticks = min(period, max_ticks - k)
        final = k + n_ticks >= max_ticks  # the last tick of the duration is a physics one
        eng.advance(n_ticks, final=final)
        k += n_ticks
        if final:
            break
    wall = time.perf_counter() - wall0
    results = []
    for i, sim in enumerate(sims):
        term = eng.term[i]
        failed = bool(term.done) and term.reason != 'time_out'
        if stopped[i]:
            reason = 'stopped'
        elif term.done:
            reason = term.reason or 'unknown'
        else:
            reason = 'time_out'
        end = sim.state()
        x_end = float(end.base_pos[0])
        walked = end.time - walk_start[i]
        mean_speed = (x_end - walk_x[i]) / walked if walked > 0.0 else math.nan
        results.append(EpisodeResult(
            seed=int(seeds[i]), survived=not failed, reason=reason, time=end.time,
            distance=x_end - float(starts[i].base_pos[0]), mean_speed=mean_speed,
            walk_start=float(walk_start[i]), steps=int(steps[i]),
            decisions=int(decisions[i]), rejected=dict(rejected[i]),
            rejected_not_walking=rejected[i].get(NOT_WALKING, 0), swings=tracker.records[i],
            landing_errors=[float(e) for e in ctrl.landing_errors(i)],
            wall_time=wall / n, ticks=int(eng.ticks_of[i]),
            trajectory=np.array(frames[i]) if record else None,
            trajectory_dt=record_every * dt if record else 0.0))
    return results


__all__ = ['EpisodePolicy', 'EpisodeResult', 'PLANNER_RATE_HZ', 'PlanHook', 'SwingRecord',
           'run_episode', 'run_episodes']
