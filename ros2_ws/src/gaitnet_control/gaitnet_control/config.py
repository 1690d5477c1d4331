"""The controller's modes, configuration and status (Controller and BatchController)."""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math

from gaitnet_common.constants import NUM_LEGS
import numpy as np

from gaitnet_control.legs import LegConfig
from gaitnet_control.mpc import SOLVERS, MpcConfig


class Mode(enum.Enum):
    STANDUP = 'STANDUP'
    STAND = 'STAND'
    WALK = 'WALK'
    DAMPING = 'DAMPING'


@dataclass
class ControllerConfig:
    """All controller parameters (SI units). Defaults are the project's tuned Go1 values."""

    control_dt: float = 0.001  # s, period of step() (= the physics step here)
    mpc_period_ticks: int = 25  # control ticks per MPC solve; MPC step dt = this * control_dt
    mpc_horizon: int = 10  # MPC steps (0.25 s at the defaults)
    # MPC state weights [roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz]; Cheetah's
    # values except larger roll/pitch, position and velocity weights suited to Go1's slow gaits.
    mpc_weights: tuple[float, ...] = (5.0, 5.0, 10.0, 10.0, 10.0, 50.0,
                                      0.1, 0.1, 0.3, 1.0, 1.0, 1.0)
    mpc_alpha: float = 1e-5  # force regularisation (about the equal weight split), 1/N^2
    mpc_prepare_solvers: bool = True  # set up all OSQP sizes at construction (no later stalls)
    mpc_solver: str = 'daqp'  # QP solver of the MPC (mpc.SOLVERS)
    mu: float = 0.4  # friction coefficient of the MPC's friction pyramid
    f_min: float = 0.0  # N, minimum stance normal force
    f_max: float = 150.0  # N, maximum stance normal force
    body_height: float = 0.28  # m, trunk origin above the terrain under the stance feet
    # m, how far a loaded foot sphere sinks into the ground (~1 mm with the stiff feet):
    # used to estimate the ground from the feet when no height map or function is known.
    contact_sink: float = 0.002
    position_lead_limit: float = 0.05  # m, how far the integrated xy target may lead the body
    yaw_lead_limit: float = 0.2  # rad, how far the integrated yaw target may lead the body
    # s without any leg in swing after which the body holds over its support (no steps
    # = no walking: the velocity command is not tracked until steps come again)
    idle_hold_time: float = 0.5
    # m, how far the xy target may then lead the centroid of the feet
    support_lead_limit: float = 0.05
    swing_height: float = 0.06  # m, swing apex above the higher of lift-off and target
    swing_kp: tuple[float, float, float] = (1000.0, 1000.0, 1000.0)  # N/m, Cartesian, world
    swing_kd: tuple[float, float, float] = (20.0, 20.0, 20.0)  # N*s/m, Cartesian, world
    swing_damping_compensation: float = 1.0  # share of the MJCF joint damping fed forward
    stance_joint_kd: float = 0.0  # N*m*s/rad, extra joint damping on stance legs
    # Stance hold (0, 0 = off): a horizontal Cartesian spring-damper pulling each stance foot
    # back to where it touched down, added to -J^T f. A loaded foot does not move, so it
    # adds ~nothing; an unloaded one (the MPC gives it no force) is no longer dragged along
    # by the body, which is how most evaluation failures ended without it (docs/RESULTS.md,
    # "The stance hold": key-cell survival 157 -> 196 of 200 for single_leg). Not tuned.
    stance_hold_kp: float = 400.0  # N/m
    stance_hold_kd: float = 20.0  # N*s/m
    # Contact-loss gate (0 = off, the default): a stance foot whose contact sensor has read
    # no contact for this long is 'unloaded', and lifting a loaded foot must then leave
    # three loaded (stance and contact) feet or a loaded diagonal pair, else the action is
    # rejected. Off because it costs the shipped GaitNet episodes: at 0.02 s on the key
    # cells (with the hold) it saves single_leg's but loses gaitnet_acyclic's
    # (docs/RESULTS.md, "Contact loss").
    contact_loss_time: float = 0.0  # s
    # Replan (off: measured worse, see the package README): the MPC plans no force for an
    # unloaded foot and the swing gains hold it at its stance spot, contact_reach below the
    # ground there unless that is a void, until it touches again or is stepped; at least
    # min_stance_legs stay in the MPC.
    contact_loss_replan: bool = False
    contact_reach: float = 0.01  # m below the ground an unloaded foot is pulled to
    contact_reach_max: float = 0.05  # m, ground lower than this under the spot: a void
    standup_duration: float = 0.5  # s, joint interpolation to the stand pose
    standup_kp: float = 100.0  # N*m/rad, joint PD during STANDUP
    standup_kd: float = 3.0  # N*m*s/rad, joint PD during STANDUP
    walk_settle_time: float = 0.5  # s in STAND before WALK is entered automatically
    # Staleness of the state (step(state_age, sim_age), notify_stale). The age that counts
    # is the age in sim time where the caller knows it (the state stream comes from a sim:
    # a frozen sim is a frozen world), else the wall age. Older than hold_timeout (either
    # clock): HOLD, the last command (MPC forces, PD targets) stays and the controller does
    # not advance. Older than stale_timeout: DAMPING (ros2_controllers' command timeouts
    # are of this order). With a sim age known, a wall age above stale_wall_timeout damps
    # too (the sim frozen that long, or gone).
    hold_timeout: float = 0.02  # s
    stale_timeout: float = 0.25  # s
    stale_wall_timeout: float = 1.0  # s
    tilt_limit: float = 0.8  # rad, |roll| or |pitch| beyond this -> DAMPING (latched)
    # MPC solves that fail in a row (each falls back to the static weight split) before the
    # controller damps (latched, as a tilt): 10 at the 25 ms MPC period is 0.25 s, the
    # stale_timeout. 0 = never damp for MPC failures.
    mpc_failure_limit: int = 10
    damping_kd: float = 2.0  # N*m*s/rad, joint damping in DAMPING mode
    max_offset: float = 0.25  # m, largest |dx|, |dy| of a footstep action
    min_duration: float = 0.1  # s, shortest swing of a footstep action
    max_duration: float = 0.3  # s, longest swing of a footstep action
    max_swing_legs: int = 2  # legs in swing at once
    min_stance_legs: int = 2  # legs that must stay in stance
    early_contact_phase: float = 0.6  # contact after this swing fraction ends the swing
    default_ground_height: float = 0.0  # m, target height when no height map is known
    torque_limit: float = 45.43  # N*m, |tau| clamp (also clamped to the MJCF ctrlrange)

    def __post_init__(self) -> None:
        _check_config(self)

    @property
    def mpc_dt(self) -> float:
        return self.mpc_period_ticks * self.control_dt

    def mpc_config(self) -> MpcConfig:
        return MpcConfig(horizon=self.mpc_horizon, dt=self.mpc_dt,
                         weights=tuple(self.mpc_weights), alpha=self.mpc_alpha, mu=self.mu,
                         f_min=self.f_min, f_max=self.f_max, solver=self.mpc_solver)

    def leg_config(self) -> LegConfig:
        return LegConfig(max_offset=self.max_offset, min_duration=self.min_duration,
                         max_duration=self.max_duration, max_swing_legs=self.max_swing_legs,
                         min_stance_legs=self.min_stance_legs,
                         early_contact_phase=self.early_contact_phase)


@dataclass
class ControllerStatus:
    """Snapshot of the controller for ControllerStatus messages, logs and tests."""

    tick: int
    mode: str
    mode_reason: str
    in_swing: np.ndarray  # (4,) bool
    swing_remaining: np.ndarray  # (4,) s
    swing_phase: np.ndarray  # (4,) 0..1, 0 in stance
    mpc_solve_ms: float  # build + solve of the last MPC
    mpc_solves: int
    mpc_failures: int  # solves that fell back to the static weight split
    accepted: int
    rejected: int
    last_reject_reason: str
    touchdowns: int
    landing_error_median: float  # m, horizontal, over the recorded touchdowns (nan if none)
    landing_error_p99: float  # m
    stance_forces: np.ndarray = field(default_factory=lambda: np.zeros((NUM_LEGS, 3)))
    holding: bool = False  # the last tick held the previous command (state too old)
    hold_events: int = 0  # holds begun (a fresh state ends one)
    damp_events: int = 0  # entries into DAMPING
    # events per cause: 'hold_wall' / 'hold_sim' (the clock whose age passed hold_timeout),
    # 'damp_stale_wall', 'damp_stale_sim', 'damp_nan_state', 'damp_tilt',
    # 'damp_nonfinite_command'
    event_causes: dict[str, int] = field(default_factory=dict)


# Range rules of ControllerConfig: (fields, lowest, highest, whether lowest itself is allowed).
_NONNEGATIVE = ('mpc_alpha', 'contact_sink', 'position_lead_limit', 'yaw_lead_limit',
                'idle_hold_time', 'support_lead_limit', 'swing_height',
                'swing_damping_compensation', 'stance_joint_kd', 'stance_hold_kp',
                'stance_hold_kd', 'contact_loss_time', 'contact_reach', 'contact_reach_max',
                'standup_kp', 'standup_kd', 'walk_settle_time', 'damping_kd', 'max_offset',
                'early_contact_phase', 'f_min')
_POSITIVE = ('control_dt', 'mu', 'body_height', 'standup_duration', 'hold_timeout',
             'stale_timeout', 'stale_wall_timeout', 'min_duration', 'torque_limit')


def _finite_number(value: object) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool) and math.isfinite(value))


def _check_config(cfg: ControllerConfig) -> None:
    """Raise ValueError naming the first field of `cfg` that is out of its range."""
    for name in ('mpc_period_ticks', 'mpc_horizon', 'max_swing_legs', 'min_stance_legs',
                 'mpc_failure_limit'):
        value = getattr(cfg, name)
        if not _finite_number(value) or int(value) != value:
            raise ValueError(f'{name} must be an integer, got {value!r}')
    if cfg.mpc_period_ticks < 1 or cfg.mpc_horizon < 1:
        raise ValueError('control_dt, mpc_period_ticks and mpc_horizon must be positive, got '
                         f'{cfg.mpc_period_ticks} and {cfg.mpc_horizon}')
    for name in _POSITIVE:
        value = getattr(cfg, name)
        if not _finite_number(value) or value <= 0:
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    for name in _NONNEGATIVE:
        value = getattr(cfg, name)
        if not _finite_number(value) or value < 0:
            raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
    if not _finite_number(cfg.default_ground_height):
        raise ValueError('default_ground_height must be finite, got '
                         f'{cfg.default_ground_height!r}')
    if not cfg.hold_timeout < cfg.stale_timeout <= cfg.stale_wall_timeout:
        raise ValueError('the staleness timeouts need hold_timeout < stale_timeout <= '
                         f'stale_wall_timeout, got {cfg.hold_timeout!r}, '
                         f'{cfg.stale_timeout!r}, {cfg.stale_wall_timeout!r}')
    if cfg.mpc_failure_limit < 0:
        raise ValueError(f'mpc_failure_limit must be >= 0, got {cfg.mpc_failure_limit}')
    if not 0.0 < cfg.tilt_limit < math.pi:
        raise ValueError(f'tilt_limit must be in (0, pi) rad, got {cfg.tilt_limit!r}')
    if not _finite_number(cfg.f_max) or cfg.f_max <= cfg.f_min:
        raise ValueError(f'f_max must be finite and > f_min ({cfg.f_min}), got {cfg.f_max!r}')
    if not _finite_number(cfg.max_duration) or cfg.max_duration < cfg.min_duration:
        raise ValueError(f'max_duration must be finite and >= min_duration '
                         f'({cfg.min_duration}), got {cfg.max_duration!r}')
    for name, size in (('mpc_weights', 12), ('swing_kp', 3), ('swing_kd', 3)):
        values = tuple(getattr(cfg, name))
        if len(values) != size:
            raise ValueError(f'{name} needs {size} entries, got {len(values)}')
        if not all(_finite_number(v) and v >= 0 for v in values):
            raise ValueError(f'{name} must be finite numbers >= 0, got {values}')
    if not 1 <= cfg.max_swing_legs <= NUM_LEGS:
        raise ValueError(f'max_swing_legs must be in 1..{NUM_LEGS}, got {cfg.max_swing_legs}')
    if not 0 <= cfg.min_stance_legs < NUM_LEGS:
        raise ValueError(f'min_stance_legs must be in 0..{NUM_LEGS - 1}, '
                         f'got {cfg.min_stance_legs}')
    for name in ('mpc_prepare_solvers', 'contact_loss_replan'):
        if not isinstance(getattr(cfg, name), bool):
            raise ValueError(f'{name} must be a bool, got {getattr(cfg, name)!r}')
    if cfg.mpc_solver not in SOLVERS:
        raise ValueError(f'mpc_solver {cfg.mpc_solver!r} unknown; choices: {", ".join(SOLVERS)}')
