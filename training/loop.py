"""The in-process closed loop: sim + controller + footstep policy, one episode at a time.

`run_episode` runs the exact per-tick order of the ROS graph in lockstep, so the two paths
feed the controller identical numbers (actions go through `as_float32`, like a ROS message):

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
from collections.abc import Callable
from dataclasses import dataclass, field
import math
import time
from typing import Any, Protocol

from gaitnet_common.constants import NO_ACTION, NUM_LEGS
from gaitnet_common.ros_io import as_float32
from gaitnet_common.types import HeightMap, RobotState
from gaitnet_control.controller import Controller
from gaitnet_sim.sim import Go1Sim
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

PLANNER_RATE_HZ = 25.0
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
    wall_time: float  # s of wall-clock time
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
    """Watches the controller's leg state machine every tick and records finished swings."""

    def __init__(self) -> None:
        self.current: list[Any] = [None] * NUM_LEGS
        self.starts = [0.0] * NUM_LEGS
        self.records: list[SwingRecord] = []

    def update(self, swings: list[Any], now: float) -> None:
        for leg in range(NUM_LEGS):
            swing = swings[leg]
            if swing is self.current[leg]:
                continue
            if self.current[leg] is not None:
                self.records.append(SwingRecord(leg, self.starts[leg], now - self.starts[leg]))
            self.current[leg] = swing
            # The swing was started inside ctrl.step() of the tick whose state time is `now`.
            self.starts[leg] = now


def run_episode(sim: Go1Sim, controller: Controller, policy: EpisodePolicy, u: Any,
                seed: int, duration: float | None = None, record: bool = False,
                record_every: int = 20, planner_rate_hz: float = PLANNER_RATE_HZ,
                terrain: TerrainConfig | None = None,
                on_plan: PlanHook | None = None) -> EpisodeResult:
    """Run one episode with terrain seed `seed` (terrain: a new terrain config, else the
    sim's current one).

    u: [vx, vy, wz] velocity command (a scalar is vx). duration: s, default the sim's
    episode_duration (the sim's own time_out also ends it). record: keep qpos every
    `record_every` ticks for rendering. The policy is reset with `seed` when it has reset().
    on_plan(k, state, heightmap, status): called at every planner tick before the policy
    decides (training/aggregate_costmaps.py labels states there); returning True ends the
    episode with reason 'stopped', which is not a failure.
    """
    u = np.array([float(u), 0.0, 0.0]) if np.ndim(u) == 0 else np.asarray(u, dtype=float)
    if u.shape != (3,):
        raise ValueError(f'u must be a scalar vx or [vx, vy, wz], got shape {u.shape}')
    dt = sim.cfg.physics_dt
    duration = sim.cfg.episode_duration if duration is None else float(duration)
    max_ticks = int(round(duration / dt))
    if max_ticks < 1:
        raise ValueError(f'duration {duration} s is shorter than one physics tick')
    period = int(round(1.0 / (planner_rate_hz * dt)))
    if period < 1:
        raise ValueError(f'planner rate {planner_rate_hz} Hz exceeds the physics rate')

    wall0 = time.perf_counter()
    start = sim.reset(seed, terrain=terrain)
    controller.reset()
    controller.legs.touchdowns.clear()  # landing errors of this episode only
    if not controller.set_command(u):
        raise ValueError(f'the controller rejected the command {u}')
    if hasattr(policy, 'reset'):
        policy.reset(seed)
    x0 = float(start.base_pos[0])
    tracker = _SwingTracker()
    rejected: Counter[str] = Counter()
    steps = decisions = 0
    walk_start = math.nan
    walk_x = math.nan
    frames: list[np.ndarray] = []
    reason = 'time_out'
    failed = False
    k = 0
    while k < max_ticks:
        state = sim.state()
        cmd = controller.step(state)
        if math.isnan(walk_start) and controller.mode.value == 'WALK':
            walk_start, walk_x = state.time, float(state.base_pos[0])
        tracker.update(controller.legs.swings, state.time)
        if k % period == 0:
            hm = sim.heightmap()
            controller.update_heightmap(hm)
            status = controller.status()
            if on_plan is not None and on_plan(k, state, hm, status):
                reason = 'stopped'
                break
            decision = policy.decide(state, hm, u, status.in_swing)
            action = as_float32(decision.action)
            decisions += 1
            ok, why = controller.submit_action(action)
            if action.leg != NO_ACTION:
                if ok:
                    steps += 1
                else:
                    rejected[why] += 1
        if record and k % record_every == 0:
            frames.append(sim.data.qpos.copy())
        sim.step(cmd)
        k += 1
        term = sim.termination()
        if term.done:
            reason = term.reason or 'unknown'
            # terrain_out_of_bounds is a time-out for training but a failure here (left the
            # strip before the duration); a time_out only comes at the sim's own duration.
            failed = term.reason != 'time_out'
            break
    end = sim.state()
    if k >= max_ticks and not failed:
        reason = 'time_out'
    x_end = float(end.base_pos[0])
    walked = end.time - walk_start
    mean_speed = (x_end - walk_x) / walked if walked > 0.0 else math.nan
    result = EpisodeResult(
        seed=int(seed), survived=not failed, reason=reason, time=end.time,
        distance=x_end - x0, mean_speed=mean_speed, walk_start=walk_start, steps=steps,
        decisions=decisions, rejected=dict(rejected),
        rejected_not_walking=rejected.get(NOT_WALKING, 0), swings=tracker.records,
        landing_errors=[float(e) for e in controller.legs.landing_errors()],
        wall_time=time.perf_counter() - wall0, ticks=k,
        trajectory=np.array(frames) if record else None,
        trajectory_dt=record_every * dt if record else 0.0)
    return result


__all__ = ['EpisodePolicy', 'EpisodeResult', 'PLANNER_RATE_HZ', 'PlanHook', 'SwingRecord',
           'run_episode']
