"""Vectorised in-process GaitNet training environment (thesis 3.4.2 and Appendix A).

N robots, each with its own Go1Sim (curriculum tile) and command, and one BatchController
row; one decision per robot every `decision_ticks` physics ticks (40 at 1 kHz = 25 Hz). The
batched rollout engine (gaitnet_training/rollout.py) runs every tick in the exact order of
gaitnet_training/loop.py (the ROS graph in lockstep):

    state = sim.state(); cmd = ctrl.step(state)
    at a planner tick: hm = sim.heightmap(); ctrl.update_heightmap(hm); status = ctrl.status()
                       -> observation; the policy decides; ctrl.submit_action(as_float32(a))
    sim.step(cmd); term = sim.termination()          # the episode ends at the first done tick

`observe` is the planner tick's first half (up to the status), `step(actions)` submits the
actions and runs the ticks up to the next planner tick's status, so one env step is one
decision. The cost maps and candidates of all robots are built in one batch
(gaitnet_planner.policies.candidates_batch) from the per-robot arrays.

Decisions in WALK only: after a reset the robot runs the controller's STANDUP -> STAND ->
WALK sequence (about 1 s, 25 planner ticks) with the same tick order but no policy call;
the first observation of an episode is the first planner tick in WALK. The warm-up counts
in the 20 s episode but gives no decisions: the policy has nothing to choose before WALK
(the controller rejects footsteps). `warm_start` (default) simulates it once per robot and
restores its end state for later episodes (see _Robot.reset): with short early-training
episodes the warm-up was ~1/3 of the rollout time.

Commands (A.3): u = [vx, vy, wz] uniform in (-0.2, 0.2) x (-0.2, 0.2) x (-0.4, 0.4),
resampled every U(2.5, 10) s (checked at planner ticks), zero with probability 0.05.

Rewards (A.1), evaluated on the state at the end of each decision step (Isaac Lab evaluates
its reward terms once per environment step, after the decimated physics steps). The
Isaac Lab definitions (isaaclab.envs.mdp.rewards and, for the foot slip, the Spot
locomotion task's foot_slip_penalty in isaaclab_tasks; read for the formulas, not copied):
    is_alive             = 1 - terminated              (terminated excludes time-outs)
    is_terminated        = terminated                  (failure terminations only)
    track_lin_vel_xy_exp = exp(-||u_xy - v_b,xy||^2 / std^2), std = sqrt(0.25)
    track_ang_vel_z_exp  = exp(-(u_wz - w_b,z)^2 / std^2),  std = sqrt(0.25)
    lin_vel_z_l2         = v_b,z^2
    ang_vel_xy_l2        = ||w_b,xy||^2
    flat_orientation_l2  = ||g_b,xy||^2  (gravity direction in the base frame)
    foot_slip            = sum over feet in contact of ||v_foot,xy|| (world frame; Isaac
                           Lab's term uses the norm, not its square)
    op_reward            = 1 when the chosen candidate is a footstep (not no-action)
Each term is multiplied by its weight and, like Isaac Lab's RewardManager, by the step
duration dt = 0.04 s (`scale_by_dt`), so the thesis weights keep their meaning: e.g. a
fall costs -200 * 0.04 = -8 and a surviving step earns at most (0.4 + 0.5 + 0.5) * 0.04.

Terminations (A.2) come from the sim (gaitnet_sim.terminations), with the thresholds of
`EnvConfig.protocol` (gaitnet_sim.protocol; 'thesis' by default, as the evaluation; the reset
randomisation of a protocol is the evaluation's alone, since robots here restore one
warmed-up start):
bad_orientation, root_height_below_minimum, foot_in_void (and physics_unstable) are
failures; time_out (20 s) and terrain_out_of_bounds are time-outs (the value is
bootstrapped from the terminal observation, which `step` returns for those robots).
One more failure, checked every tick: controller_damping, the controller's latched safety
stop (roll or pitch beyond its tilt_limit, 0.8 rad). The robot cannot walk again without a
reset, and without this term PPO found an absorbing state: a robot lying tilted at ~40 deg
(inside the project protocol's 1.0 rad bad_orientation limit, above its minimum height), where the
reward per step (the exp tracking kernels give ~0.93 for standing still at these small
commands) roughly equals the discounted termination penalty.

Curriculum: each robot has a terrain level (void density level / 9 * 40%). At the end of an
episode it is promoted when the episode did not fail and the base moved more than
`promote_fraction` of the commanded distance (integral of ||u_xy|| dt over the episode),
demoted on a failure, otherwise kept. Done robots are reset at once on a new random tile.
With `terrain='strip'` a robot walks the evaluation's strip instead of a tile (the same
levels set its void density; leaving its far end is the terrain_out_of_bounds time-out).

Workers: `workers > 1` runs the robots in that many processes (the physics and controller
part); the cost maps, candidates and networks stay in the main process.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
import math
import multiprocessing as mp
from multiprocessing.connection import Connection
import time
from typing import Any

from gaitnet_common.constants import (
    NO_ACTION,
    NUM_LEGS,
    PLANNER_PERIOD_TICKS,
    SWING_DURATION_RANGE,
)
from gaitnet_common.types import FootstepAction, HeightMap, RobotState
from gaitnet_control.batch_controller import BatchController
from gaitnet_control.controller import ControllerConfig, Mode
from gaitnet_planner.candidates import CandidateConfig, Candidates
from gaitnet_planner.networks import CostMapInference, CostMapModel, GaitNetObs
from gaitnet_planner.observations import XC_COMMAND, xc_from_arrays, xg_from_arrays
from gaitnet_planner.policies import (
    PlannerConfig,
    candidates_batch,
    footsteps_from_actions,
    make_obs,
    overlap_blocked,
)
from gaitnet_sim.protocol import protocol
from gaitnet_sim.sim import Go1Sim, SimConfig, SimSnapshot
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from gaitnet_training.rollout import TIMING_KEYS, Rollout

REWARD_TERMS: tuple[str, ...] = (
    'is_alive', 'track_lin_vel_xy_exp', 'track_ang_vel_z_exp', 'op_reward', 'is_terminated',
    'lin_vel_z_l2', 'ang_vel_xy_l2', 'flat_orientation_l2', 'foot_slip')
@dataclass
class RewardWeights:
    """Weights of the reward terms (thesis Table A.1)."""

    is_alive: float = 0.4  # reward for being alive
    track_lin_vel_xy_exp: float = 0.5  # xy velocity tracking
    track_ang_vel_z_exp: float = 0.5  # yaw rate tracking
    op_reward: float = -0.1  # penalty per footstep action taken
    is_terminated: float = -200.0  # failure termination penalty
    lin_vel_z_l2: float = -2.5  # vertical base velocity
    ang_vel_xy_l2: float = -0.1  # roll/pitch rate
    flat_orientation_l2: float = -8.0  # non-flat base
    foot_slip: float = -6.0  # horizontal speed of feet in contact

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, k) for k in REWARD_TERMS])


@dataclass
class CommandConfig:
    """UniformVelocityCommand (thesis A.3)."""

    vx_range: tuple[float, float] = (-0.2, 0.2)  # m/s
    vy_range: tuple[float, float] = (-0.2, 0.2)  # m/s
    wz_range: tuple[float, float] = (-0.4, 0.4)  # rad/s
    resample_range: tuple[float, float] = (2.5, 10.0)  # s between resamples
    zero_probability: float = 0.05  # probability that a sample is the zero command


# The strip evaluation's task: forward walking only (train_ppo --commands forward, bench_env).
FORWARD_COMMANDS = CommandConfig(vx_range=(0.05, 0.2), vy_range=(0.0, 0.0), wz_range=(0.0, 0.0))
# The strip evaluation's command itself (train_ppo --commands strip): one forward speed,
# never zero, held for the whole episode (the resample time is past any episode's end).
STRIP_COMMANDS = CommandConfig(vx_range=(0.05, 0.2), vy_range=(0.0, 0.0), wz_range=(0.0, 0.0),
                               resample_range=(1e6, 1e6), zero_probability=0.0)
TERRAIN_CHOICES = ('curriculum', 'strip', 'mixed')  # EnvConfig.terrain


@dataclass
class CurriculumConfig:
    """Terrain level curriculum (void density per level from TerrainConfig)."""

    enabled: bool = True  # False: every robot stays at start_level
    start_level: int = 0  # level of every robot at the start of training
    n_levels: int = 10  # curriculum levels (TerrainConfig.n_levels)
    promote_fraction: float = 0.5  # promote when moved > this share of the commanded distance


@dataclass
class EnvConfig:
    """Everything the vectorised environment needs (besides the cost-map model)."""

    num_envs: int = 8  # robots simulated in parallel
    seed: int = 0  # seeds terrains, commands and candidate noise
    # 'curriculum': the thesis' 4 x 4 m void tiles; 'strip': the evaluation's 1 m wide strip
    # (gaitnet_sim.terrain), its void density set by the level as a tile's (level / 9 * 40 %);
    # 'mixed': robots alternate, even ones on tiles under `commands`, odd ones on the strip
    # under STRIP_COMMANDS (robot_terrain, robot_commands)
    terrain: str = 'curriculum'
    decision_ticks: int = PLANNER_PERIOD_TICKS  # physics ticks per decision
    episode_duration: float = 20.0  # s, time_out (warm-up included)
    physics_dt: float = 0.001  # s, sim and controller tick
    scale_by_dt: bool = True  # multiply rewards by the decision period (Isaac Lab)
    tracking_std: float = math.sqrt(0.25)  # std of the exp tracking kernels
    max_warmup_s: float = 3.0  # s, give up on an episode that has not reached WALK by then
    warm_start: bool = True  # simulate the STANDUP/STAND warm-up once per robot, then restore
    top_k: int = 8  # candidates per leg (must match the GaitNet config)
    num_noaction: int = 1  # no-action rows (must match the GaitNet config)
    noise_std: float = 0.05  # cost-map exploration noise (candidates, costs span [0, 1])
    # m/s, the planner's overlap rule (PlannerConfig.overlap_min_speed, the deployed default):
    # no second leg lifts while one is in swing below this commanded planar speed; 0 = off.
    overlap_min_speed: float = PlannerConfig.overlap_min_speed
    workers: int = 1  # processes running the robots (1: in this process)
    # The controller's MPC QP solver (ControllerConfig.mpc_solver): 'daqp', the deployed
    # default, or 'osqp' (agrees within tests/control/test_mpc_solvers.py's bounds).
    mpc_solver: str = 'daqp'
    # The termination thresholds of an episode protocol (gaitnet_sim.protocol), the
    # evaluation's: 'thesis' (the thesis code's) or 'project' (the earlier, more lenient ones).
    protocol: str = 'thesis'
    rewards: RewardWeights = field(default_factory=RewardWeights)  # reward weights
    commands: CommandConfig = field(default_factory=CommandConfig)  # command sampling
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)  # terrain levels

    @property
    def decision_dt(self) -> float:
        return self.decision_ticks * self.physics_dt

    def robot_terrain(self, robot: int) -> str:
        """'curriculum' or 'strip': the terrain robot `robot` (its index in the env) walks."""
        if self.terrain not in TERRAIN_CHOICES:
            raise ValueError(f'terrain {self.terrain!r} is not one of {TERRAIN_CHOICES}')
        if self.terrain == 'mixed':
            return 'strip' if robot % 2 else 'curriculum'
        return self.terrain

    def robot_commands(self, robot: int) -> CommandConfig:
        """The command sampling of robot `robot`: `commands`, except a strip robot of a
        'mixed' env, which walks the strip evaluation's held forward speed (a copy of
        STRIP_COMMANDS): the strip is 1 m wide, so a turn or a side step would only walk it
        off the edge."""
        if self.terrain == 'mixed' and self.robot_terrain(robot) == 'strip':
            return replace(STRIP_COMMANDS)
        return self.commands

    def terrain_config(self, level: int, seed: int = 0, robot: int | None = None
                       ) -> TerrainConfig:
        """The terrain robot `robot` walks on at curriculum `level` (hole layout `seed`);
        a 'mixed' env needs the robot, the others ignore it."""
        if robot is None:
            if self.terrain == 'mixed':
                raise ValueError("a 'mixed' env's terrain depends on the robot: pass robot=")
            robot = 0
        kind = self.robot_terrain(robot)
        tile = TerrainConfig(kind='curriculum', level=level, n_levels=self.curriculum.n_levels,
                             seed=seed)
        if kind == 'curriculum':
            return tile
        return TerrainConfig(kind='strip', void_density=tile.density(), seed=seed)

    def candidate_config(self) -> CandidateConfig:
        return CandidateConfig(top_k=self.top_k, num_noaction=self.num_noaction,
                               noise=self.noise_std > 0, noise_std=self.noise_std)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# ----------------------------------------------------------------------------- rewards


def compute_reward_terms(lin_vel_b: np.ndarray, ang_vel_b: np.ndarray,
                         gravity_b: np.ndarray, u: np.ndarray, foot_vel_w: np.ndarray,
                         foot_contact: np.ndarray, acted: np.ndarray, terminated: np.ndarray,
                         std: float = math.sqrt(0.25)) -> np.ndarray:
    """Unweighted reward terms (N, len(REWARD_TERMS)) of N robots, order REWARD_TERMS.

    lin_vel_b, ang_vel_b (N, 3) base frame; gravity_b (N, 3) unit gravity in the base frame;
    u (N, 3) command; foot_vel_w (N, 4, 3) world; foot_contact (N, 4) bool; acted (N,) bool
    (a footstep was chosen); terminated (N,) bool (failure, not a time-out).
    """
    lin_vel_b = np.asarray(lin_vel_b, dtype=float)
    ang_vel_b = np.asarray(ang_vel_b, dtype=float)
    gravity_b = np.asarray(gravity_b, dtype=float)
    u = np.asarray(u, dtype=float)
    term = np.asarray(terminated, dtype=float)
    lin_err = np.sum(np.square(u[:, :2] - lin_vel_b[:, :2]), axis=1)
    ang_err = np.square(u[:, 2] - ang_vel_b[:, 2])
    slip = np.linalg.norm(np.asarray(foot_vel_w, dtype=float)[:, :, :2], axis=2)
    out = np.stack([
        1.0 - term,
        np.exp(-lin_err / std**2),
        np.exp(-ang_err / std**2),
        np.asarray(acted, dtype=float),
        term,
        np.square(lin_vel_b[:, 2]),
        np.sum(np.square(ang_vel_b[:, :2]), axis=1),
        np.sum(np.square(gravity_b[:, :2]), axis=1),
        np.sum(slip * np.asarray(foot_contact, dtype=float), axis=1),
    ], axis=1)
    return out


def weighted_reward(terms: np.ndarray, weights: RewardWeights, dt: float | None) -> np.ndarray:
    """(N,) total reward: sum of weight * term, times dt when dt is given (Isaac Lab)."""
    total = terms @ weights.as_array()
    return total * dt if dt is not None else total


def sample_command(rng: np.random.Generator, cfg: CommandConfig) -> np.ndarray:
    """One A.3 command [vx, vy, wz] (the zero command with cfg.zero_probability)."""
    u = np.array([rng.uniform(*cfg.vx_range), rng.uniform(*cfg.vy_range),
                  rng.uniform(*cfg.wz_range)])
    if rng.random() < cfg.zero_probability:
        u[:] = 0.0
    return u


def next_level(level: int, failed: bool, moved: float, commanded: float,
               cfg: CurriculumConfig) -> int:
    """Curriculum update at the end of an episode."""
    if not cfg.enabled:
        return level
    if failed:
        return max(level - 1, 0)
    if moved > cfg.promote_fraction * commanded:
        return min(level + 1, cfg.n_levels - 1)
    return level


# ----------------------------------------------------------------------------- robots


@dataclass
class RawObs:
    """Per-robot arrays of one planner tick (what the candidates and x_g are built from)."""

    xc: np.ndarray  # (n, 18) float32
    xg: np.ndarray  # (n, 25) float32
    valid: np.ndarray  # (n, 4, rows, cols) bool footholds
    in_swing: np.ndarray  # (n, 4) bool
    resolution: float  # m per heightmap cell

    @staticmethod
    def concat(parts: Sequence[RawObs]) -> RawObs:
        return RawObs(np.concatenate([p.xc for p in parts]),
                      np.concatenate([p.xg for p in parts]),
                      np.concatenate([p.valid for p in parts]),
                      np.concatenate([p.in_swing for p in parts]), parts[0].resolution)


@dataclass
class EpisodeRecord:
    """One finished episode."""

    ret: float  # sum of rewards
    length: int  # decisions
    survived: bool  # no failure termination
    reason: str  # termination reason
    level: int  # terrain level it ran on
    moved: float  # m, base xy displacement from the first decision
    commanded: float  # m, integral of ||u_xy|| over its decisions
    steps: int  # footstep actions chosen
    terrain: str = 'curriculum'  # 'curriculum' or 'strip' (EnvConfig.robot_terrain)


@dataclass
class GroupStep:
    """What a robot group returns from one step."""

    obs: RawObs  # next observations (after auto-reset for done robots)
    terminal: RawObs  # observations at the final state (meaningful where time_out)
    reward: np.ndarray  # (n,)
    terms: np.ndarray  # (n, n_terms) unweighted
    terminated: np.ndarray  # (n,) bool failures
    time_out: np.ndarray  # (n,) bool time-outs
    episodes: list[EpisodeRecord]
    levels: np.ndarray  # (n,) current levels
    timing: dict[str, float]  # s spent per stage since the last step
    ticks: int  # physics ticks run since the last step (warm-up included)


class _Robot:
    """One robot's episode book-keeping: command, curriculum level, RNG, returns. Its sim
    and controller row live in the group's rollout engine (row `i`)."""

    def __init__(self, cfg: EnvConfig, i: int, rng: np.random.Generator, level: int,
                 robot: int) -> None:
        self.i = i
        self.robot = robot  # the robot's index in the env (EnvConfig.robot_terrain)
        # Its command sampling, fixed for the env's life (cfg.commands as built).
        self.commands = cfg.robot_commands(robot)
        self.rng = rng
        self.level = level
        self.u = np.zeros(3)
        self.next_resample = 0.0
        self.state: RobotState | None = None  # at the robot's current planner tick
        self.hm: HeightMap | None = None
        self.in_swing = np.zeros(NUM_LEGS, dtype=bool)
        self.term_reason = ''
        # Sim + controller just before the first WALK planner tick (cfg.warm_start).
        self.warm: tuple[SimSnapshot, Any] | None = None
        self.start_xy = np.zeros(2)
        self.ep_return = 0.0
        self.ep_length = 0
        self.ep_steps = 0
        self.ep_commanded = 0.0

    def raw(self) -> tuple[np.ndarray, ...]:
        s, hm = self.state, self.hm
        valid = np.asarray(hm.valid, dtype=bool) & np.isfinite(hm.heights)
        return (s.foot_pos_base, s.base_pos[2], s.base_lin_vel, s.base_ang_vel, self.u.copy(),
                s.gravity_base, s.foot_contact, valid, self.in_swing.copy(), hm.resolution)


def _raw_obs(rows: Sequence[tuple[np.ndarray, ...]]) -> RawObs:
    cols = list(zip(*rows))
    xc = xc_from_arrays(np.stack(cols[0]), np.array(cols[1]), np.stack(cols[2]),
                        np.stack(cols[3]), np.stack(cols[4]))
    xg = xg_from_arrays(xc, np.stack(cols[5]), np.stack(cols[6]))
    return RawObs(xc, xg, np.stack(cols[7]), np.stack(cols[8]), float(cols[9][0]))


class RobotGroup:
    """Robots of one process: reset, observe, and step them under footstep actions, on the
    batched rollout engine (gaitnet_training/rollout.py, the graph's tick order)."""

    def __init__(self, cfg: EnvConfig, indices: Sequence[int],
                 levels: Sequence[int] | None = None) -> None:
        self.cfg = cfg
        self.indices = list(indices)
        start = cfg.curriculum.start_level
        levels = list(levels) if levels is not None else [start] * len(self.indices)
        self.robots = [_Robot(cfg, k, np.random.default_rng([cfg.seed, i, 7]), int(lv), i)
                       for k, (i, lv) in enumerate(zip(self.indices, levels))]
        termination = protocol(cfg.protocol).termination
        sims = [Go1Sim(SimConfig(physics_dt=cfg.physics_dt,
                                 episode_duration=cfg.episode_duration,
                                 terrain=cfg.terrain_config(r.level, robot=r.robot),
                                 termination=replace(termination))) for r in self.robots]
        ctrl = BatchController(len(sims), ControllerConfig(control_dt=cfg.physics_dt,
                                                           mpc_solver=cfg.mpc_solver))
        self.eng = Rollout(sims, ctrl, damping_ends=True)

    def _take_timing(self) -> dict[str, float]:
        return self.eng.take_timing()

    def _take_ticks(self) -> int:
        ticks, self.eng.ticks = self.eng.ticks, 0
        return ticks

    def _observe(self, rows: Sequence[int]) -> None:
        """Second half of a planner tick for the listed robots: state + controller step
        (Rollout.observe), then the height map to the controller and the swing flags."""
        eng = self.eng
        eng.observe(rows)
        t0 = time.perf_counter()
        in_swing = eng.ctrl.in_swing
        for i in rows:
            r = self.robots[i]
            r.hm = eng.heightmap(i)
            r.state = eng.states.row(i)
            r.in_swing = in_swing[i].copy()
        eng.timing['heightmap'] += time.perf_counter() - t0

    def _reset(self, rows: Sequence[int]) -> None:
        """New tile, new command, then the warm-up to the first planner tick in WALK, for
        the listed robots together.

        With cfg.warm_start the warm-up is simulated once per robot and later episodes
        restore its end state (sim + controller, just before the first WALK planner tick):
        the warm-up happens on the solid spawn platform with the command ignored (STAND),
        so it is the same on every tile up to the MPC solvers' warm start (last digits).
        """
        cfg, eng = self.cfg, self.eng
        t0 = time.perf_counter()
        max_ticks = int(round(cfg.max_warmup_s / cfg.physics_dt))
        todo = list(rows)
        while todo:
            warming = []
            for i in todo:
                r = self.robots[i]
                seed = int(r.rng.integers(2**31 - 1))
                eng.sims[i].reset(terrain=cfg.terrain_config(r.level, seed, r.robot))
                eng.ctrl.reset([i])
                r.u = sample_command(r.rng, r.commands)
                r.next_resample = float(r.rng.uniform(*r.commands.resample_range))
                if cfg.warm_start and r.warm is not None:
                    eng.sims[i].restore(r.warm[0])
                    eng.ctrl.restore(i, r.warm[1])
                eng.ctrl.set_command(i, r.u)
                eng.start([i], observe=False)
                if not (cfg.warm_start and r.warm is not None):
                    warming.append(i)
            restored = [i for i in todo if i not in warming]
            if restored:
                self._observe(restored)
            failed = []
            while warming:  # planner ticks until WALK, all warming robots together
                snaps = {i: (eng.sims[i].snapshot(), eng.ctrl.snapshot(i))
                         for i in warming} if cfg.warm_start else {}
                self._observe(warming)
                walking = [i for i in warming if eng.ctrl.mode_of(i) is Mode.WALK]
                for i in walking:
                    if cfg.warm_start:
                        self.robots[i].warm = snaps[i]
                warming = [i for i in warming if i not in walking]
                if not warming:
                    break
                eng.advance(cfg.decision_ticks, warming, final=True)
                over = [i for i in warming
                        if eng.term[i].done or eng.sims[i].tick > max_ticks]
                failed += over
                warming = [i for i in warming if i not in over]
            todo = failed  # an episode that fell or never reached WALK: a new one
        for i in rows:
            r = self.robots[i]
            r.start_xy = r.state.base_pos[:2].copy()
            r.ep_return = 0.0
            r.ep_length = 0
            r.ep_steps = 0
            r.ep_commanded = 0.0
        eng.timing['reset'] += time.perf_counter() - t0

    def reset(self) -> tuple[RawObs, np.ndarray]:
        self._reset(range(len(self.robots)))
        return _raw_obs([r.raw() for r in self.robots]), self.levels()

    def levels(self) -> np.ndarray:
        return np.array([r.level for r in self.robots], dtype=np.int64)

    def set_state(self, levels: Sequence[int], rng_states: Sequence[dict[str, Any]]) -> None:
        """Restore curriculum levels and RNG streams (resume); call reset() afterwards."""
        for r, lv, st in zip(self.robots, levels, rng_states):
            r.level = int(lv)
            r.rng.bit_generator.state = st

    def rng_states(self) -> list[dict[str, Any]]:
        return [r.rng.bit_generator.state for r in self.robots]

    def step(self, actions: Sequence[FootstepAction]) -> GroupStep:
        cfg, eng = self.cfg, self.eng
        n = len(self.robots)
        u_step = np.array([r.u for r in self.robots])
        acted = np.array([a.leg != NO_ACTION for a in actions], dtype=bool)
        if len(actions) != n:
            raise ValueError(f'{n} robots need {n} actions, got {len(actions)}')
        for i, a in enumerate(actions):
            eng.submit(i, a)
        eng.advance(cfg.decision_ticks, final=True)
        t0 = time.perf_counter()
        terminated = np.array([t.terminated for t in eng.term], dtype=bool)
        time_out = np.array([t.time_out for t in eng.term], dtype=bool)
        for i in np.flatnonzero(terminated | time_out):
            self.robots[i].term_reason = eng.term[i].reason or 'unknown'
        finals = [sim.state() for sim in eng.sims]
        foot_vel = np.stack([sim.foot_velocities() for sim in eng.sims])
        terms = compute_reward_terms(
            np.stack([s.base_lin_vel for s in finals]), np.stack([s.base_ang_vel for s in finals]),
            np.stack([s.gravity_base for s in finals]), u_step, foot_vel,
            np.stack([s.foot_contact for s in finals]), acted, terminated, cfg.tracking_std)
        reward = weighted_reward(terms, cfg.rewards, cfg.decision_dt if cfg.scale_by_dt else None)
        eng.timing['reward'] += time.perf_counter() - t0
        episodes: list[EpisodeRecord] = []
        terminal: dict[int, tuple[np.ndarray, ...]] = {}
        done_rows, going = [], []
        for i, r in enumerate(self.robots):
            r.ep_return += float(reward[i])
            r.ep_length += 1
            r.ep_steps += int(acted[i])
            r.ep_commanded += float(np.linalg.norm(u_step[i, :2])) * cfg.decision_dt
            if terminated[i] or time_out[i]:
                # Terminal observation (time-out bootstrap): the final state, no ctrl.step.
                r.state = finals[i]
                r.hm = eng.sims[i].heightmap()
                r.in_swing = eng.ctrl.in_swing[i].copy()
                terminal[i] = r.raw()
                moved = float(np.linalg.norm(finals[i].base_pos[:2] - r.start_xy))
                episodes.append(EpisodeRecord(
                    ret=r.ep_return, length=r.ep_length, survived=not terminated[i],
                    reason=r.term_reason, level=r.level, moved=moved,
                    commanded=r.ep_commanded, steps=r.ep_steps,
                    terrain=cfg.robot_terrain(r.robot)))
                r.level = next_level(r.level, bool(terminated[i]), moved, r.ep_commanded,
                                     cfg.curriculum)
                done_rows.append(i)
            else:
                if eng.sims[i].time >= r.next_resample:
                    r.u = sample_command(r.rng, r.commands)
                    eng.ctrl.set_command(i, r.u)
                    r.next_resample = eng.sims[i].time + float(
                        r.rng.uniform(*r.commands.resample_range))
                going.append(i)
        if going:
            self._observe(going)
        if done_rows:
            self._reset(done_rows)
        rows = [r.raw() for r in self.robots]
        terminal_rows = [terminal.get(i, rows[i]) for i in range(n)]
        return GroupStep(_raw_obs(rows), _raw_obs(terminal_rows), reward, terms, terminated,
                         time_out, episodes, self.levels(), self._take_timing(),
                         self._take_ticks())


# ----------------------------------------------------------------------------- workers


def _worker_main(conn: Connection, cfg: EnvConfig, indices: list[int]) -> None:
    group = RobotGroup(cfg, indices)
    while True:
        cmd, arg = conn.recv()
        if cmd == 'step':
            conn.send(group.step(arg))
        elif cmd == 'reset':
            conn.send(group.reset())
        elif cmd == 'set_state':
            group.set_state(*arg)
            conn.send(None)
        elif cmd == 'rng_states':
            conn.send(group.rng_states())
        elif cmd == 'close':
            conn.send(None)
            return


class _RemoteGroup:
    """A RobotGroup in a child process (same methods, blocking calls split in two)."""

    def __init__(self, cfg: EnvConfig, indices: list[int]) -> None:
        ctx = mp.get_context('fork')
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, cfg, indices), daemon=True)
        self.proc.start()
        self.indices = indices

    def send(self, cmd: str, arg: Any = None) -> None:
        self.conn.send((cmd, arg))

    def recv(self) -> Any:
        return self.conn.recv()

    def close(self) -> None:
        try:
            self.send('close')
            self.recv()
        except (BrokenPipeError, EOFError):
            pass
        self.proc.join(timeout=5)


# ----------------------------------------------------------------------------- the env


@dataclass
class EnvStep:
    """The result of GaitNetVecEnv.step."""

    obs: GaitNetObs  # next observations (the new episode's first one for done robots)
    reward: np.ndarray  # (N,) float
    terminated: np.ndarray  # (N,) bool failures
    time_out: np.ndarray  # (N,) bool time-outs (bootstrap from terminal_obs)
    terminal_obs: GaitNetObs | None  # observations at the final state of time-out robots
    terminal_index: np.ndarray  # (M,) robots of terminal_obs rows
    terms: np.ndarray  # (N, n_terms) unweighted reward terms
    episodes: list[EpisodeRecord]  # episodes finished in this step
    info: dict[str, Any]  # candidates, levels, timing


class GaitNetVecEnv:
    """N robots stepped together; observations are batched GaitNet inputs."""

    def __init__(self, cfg: EnvConfig, costmap: CostMapModel) -> None:
        self.cfg = cfg
        # The cost maps are frozen during GaitNet training: a numpy snapshot is faster.
        self.costmap = CostMapInference(costmap.eval())
        self.cand_cfg = cfg.candidate_config()
        self.noise_rng = np.random.default_rng([cfg.seed, 99])
        n = cfg.num_envs
        workers = max(1, min(cfg.workers, n))
        chunks = [list(c) for c in np.array_split(np.arange(n), workers)]
        if workers == 1:
            self.groups: list[RobotGroup | _RemoteGroup] = [RobotGroup(cfg, chunks[0])]
        else:
            self.groups = [_RemoteGroup(cfg, [int(i) for i in c]) for c in chunks]
        self.timing = dict.fromkeys(TIMING_KEYS + ('candidates',), 0.0)
        self.candidates: Candidates | None = None
        self.ticks = 0  # physics ticks run by every robot since the last take_timing()
        self.levels = np.full(n, cfg.curriculum.start_level, dtype=np.int64)

    @property
    def num_envs(self) -> int:
        return self.cfg.num_envs

    def _call(self, cmd: str, args: Sequence[Any] | None = None) -> list[Any]:
        args = list(args) if args is not None else [None] * len(self.groups)
        if isinstance(self.groups[0], RobotGroup):
            g = self.groups[0]
            if cmd == 'step':
                return [g.step(args[0])]
            if cmd == 'reset':
                return [g.reset()]
            if cmd == 'set_state':
                return [g.set_state(*args[0])]
            return [g.rng_states()]
        for g, a in zip(self.groups, args):
            g.send(cmd, a)
        return [g.recv() for g in self.groups]

    def _obs(self, raw: RawObs, keep: bool) -> tuple[GaitNetObs, Candidates]:
        t0 = time.perf_counter()
        blocked = overlap_blocked(raw.xc[:, XC_COMMAND], raw.in_swing,
                                  self.cfg.overlap_min_speed)
        _, cands = candidates_batch(self.costmap, raw.xc, raw.valid, raw.resolution,
                                    raw.in_swing, self.noise_rng, self.cand_cfg, blocked)
        obs = make_obs(raw.xg, cands)
        self.timing['candidates'] += time.perf_counter() - t0
        if keep:
            self.candidates = cands
        return obs, cands

    def reset(self) -> GaitNetObs:
        """Reset every robot (warm-up to WALK) and return the first observations."""
        parts = self._call('reset')
        self.levels = np.concatenate([p[1] for p in parts])
        return self._obs(RawObs.concat([p[0] for p in parts]), keep=True)[0]

    def get_state(self) -> dict[str, Any]:
        """Curriculum levels and RNG streams (for --resume)."""
        rng = [s for part in self._call('rng_states') for s in part]
        return {'levels': self.levels.tolist(), 'robot_rng': rng,
                'noise_rng': self.noise_rng.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore get_state(); call reset() afterwards (robots restart their episodes)."""
        levels = list(state['levels'])
        rng = list(state['robot_rng'])
        args = [([levels[i] for i in g.indices], [rng[i] for i in g.indices])
                for g in self.groups]
        self._call('set_state', args)
        self.levels = np.array(levels, dtype=np.int64)
        self.noise_rng.bit_generator.state = state['noise_rng']

    def step(self, action: np.ndarray) -> EnvStep:
        """Apply (N, 2) actions [candidate index, duration] to the current candidates."""
        if self.candidates is None:
            raise RuntimeError('call reset() first')
        steps = footsteps_from_actions(self.candidates, np.asarray(action), None,
                                       SWING_DURATION_RANGE)
        parts = self._call('step', [[steps[i] for i in g.indices] for g in self.groups])
        obs_raw = RawObs.concat([p.obs for p in parts])
        term_raw = RawObs.concat([p.terminal for p in parts])
        reward = np.concatenate([p.reward for p in parts])
        terminated = np.concatenate([p.terminated for p in parts])
        time_out = np.concatenate([p.time_out for p in parts])
        self.levels = np.concatenate([p.levels for p in parts])
        for p in parts:
            for k, v in p.timing.items():
                self.timing[k] += v / len(parts)  # wall time of parallel groups
        obs, _ = self._obs(obs_raw, keep=True)
        idx = np.flatnonzero(time_out)
        terminal_obs = None
        if idx.size:
            sub = RawObs(term_raw.xc[idx], term_raw.xg[idx], term_raw.valid[idx],
                         term_raw.in_swing[idx], term_raw.resolution)
            terminal_obs = self._obs(sub, keep=False)[0]
        episodes = [e for p in parts for e in p.episodes]
        self.ticks += sum(p.ticks for p in parts)
        return EnvStep(obs, reward, terminated, time_out, terminal_obs, idx,
                       np.concatenate([p.terms for p in parts]), episodes,
                       {'levels': self.levels.copy()})

    def take_timing(self) -> tuple[dict[str, float], int]:
        """Seconds per stage and physics ticks since the last call (then zeroed).

        Stages: state readout, controller step (MPC included; 'mpc' is its build + solve
        part), heightmap scan + update + status, physics (sim.step), termination checks,
        reward readout, candidates (cost maps + post-processing). 'reset' is inclusive: it
        contains the warm-up ticks' stages too. With workers the robot stages are the mean
        over the worker processes (they run at the same time).
        """
        out, ticks = self.timing, self.ticks
        self.timing = dict.fromkeys(TIMING_KEYS + ('candidates',), 0.0)
        self.ticks = 0
        return out, ticks

    def close(self) -> None:
        for g in self.groups:
            if isinstance(g, _RemoteGroup):
                g.close()
        self.groups = []


__all__ = ['CommandConfig', 'CurriculumConfig', 'EnvConfig', 'EnvStep', 'EpisodeRecord',
           'FORWARD_COMMANDS', 'GaitNetVecEnv', 'REWARD_TERMS', 'RewardWeights', 'RobotGroup',
           'STRIP_COMMANDS', 'TERRAIN_CHOICES',
           'compute_reward_terms', 'next_level', 'sample_command', 'weighted_reward']
