"""MPC problems recorded from real closed-loop episodes (sim + controller + scripted planner).

`record_mpc_problems()` runs a fixed set of short episodes on the MuJoCo sim (diagonal and
single-leg patterns; flat ground and the void strip; forward, turning and lateral commands)
and returns every `MpcProblem` the controller passed to `solve_many`, per episode and
in call order (so a replay sees the same warm-start sequence as the episode did). Used by
tests/control/test_mpc_solvers.py (agreement of the QP solvers) and bench/bench_control.py.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

from gaitnet_control import batch_controller
from gaitnet_control.controller import Controller
from gaitnet_control.mpc import MpcProblem, solve_many
from gaitnet_planner.scripted import ScriptedConfig
from gaitnet_planner.scripted_policy import ScriptedPolicy
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_training.loop import run_episode


@dataclass(frozen=True)
class Episode:
    """One recorded episode's set-up."""

    pattern: str  # ScriptedConfig.pattern ('diagonal', 'crawl' = single-leg, 'free')
    terrain: str  # 'flat' or 'strip' (the void strip, at void_density)
    u: tuple[float, float, float]  # [vx, vy, wz] command
    duration: float  # s
    void_density: float = 0.0
    seed: int = 0


EPISODES = (
    Episode('diagonal', 'flat', (0.2, 0.0, 0.0), 5.0),
    Episode('crawl', 'strip', (0.2, 0.0, 0.0), 6.0, void_density=0.2, seed=1),
    Episode('diagonal', 'flat', (0.1, 0.0, 0.4), 5.0),
    Episode('crawl', 'flat', (0.0, 0.1, 0.0), 5.0),
    Episode('diagonal', 'strip', (0.25, 0.0, 0.0), 5.0, void_density=0.3, seed=2),
)


@dataclass
class RecordedEpisode:
    episode: Episode
    problems: list[MpcProblem]
    survived: bool
    reason: str


def record_mpc_problems(episodes: tuple[Episode, ...] = EPISODES) -> list[RecordedEpisode]:
    """Run the episodes and capture each MpcProblem the controller hands to solve_many."""
    out = []
    for ep in episodes:
        problems: list[MpcProblem] = []
        ctrl = Controller()

        def recording(mpcs, batch, _log=problems):
            _log.extend(copy.deepcopy(list(batch)))
            return solve_many(mpcs, batch)

        terrain = TerrainConfig(kind=ep.terrain, void_density=ep.void_density, seed=ep.seed)
        sim = Go1Sim(SimConfig(physics_dt=0.001, terrain=terrain))
        policy = ScriptedPolicy(ScriptedConfig(pattern=ep.pattern, swing_duration=0.2))
        batch_controller.solve_many = recording  # the controller's MPC calls, this episode
        try:
            res = run_episode(sim, ctrl, policy, list(ep.u), seed=ep.seed,
                              duration=ep.duration)
        finally:
            batch_controller.solve_many = solve_many
        out.append(RecordedEpisode(ep, problems, res.survived, res.reason))
    return out


def all_problems(recorded: list[RecordedEpisode]) -> list[MpcProblem]:
    return [p for r in recorded for p in r.problems]


__all__ = ['EPISODES', 'Episode', 'RecordedEpisode', 'all_problems',
           'record_mpc_problems']
