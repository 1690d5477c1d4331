"""The controller's modes, configuration and status (Controller and BatchController)."""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math

from gaitnet_common.constants import MAX_SWING_LEGS, NUM_LEGS, SWING_DURATION_RANGE
from gaitnet_common.guard import HEIGHTMAP_MAX_ABS_HEIGHT
from gaitnet_common.params import check_ranges, param
import numpy as np

from gaitnet_control.legs import LegConfig
from gaitnet_control.mpc import SOLVERS, MpcConfig
from gaitnet_control.swing import SwingGains


class Mode(enum.Enum):
    STANDUP = 'STANDUP'
    STAND = 'STAND'
    WALK = 'WALK'
    DAMPING = 'DAMPING'


@dataclass
class ControllerConfig:
    """All controller parameters (SI units). Defaults are the project's tuned Go1 values.

    The one place of every default, description and range: the sub-configs of the parts
    (mpc_config(), leg_config(), swing_gains()) are built from these fields and have no
    defaults of their own for them.
    """

    control_dt: float = param(0.001, 's, period of step() (= the physics step here)',
                              lo=0.0, lo_open=True)
    mpc_period_ticks: int = param(25, 'control ticks per MPC solve; MPC step dt = this * '
                                  'control_dt', lo=1)
    mpc_horizon: int = param(10, 'MPC steps (0.25 s at the defaults)', lo=1)
    mpc_weights: tuple[float, ...] = param(
        (5.0, 5.0, 10.0, 10.0, 10.0, 50.0, 0.1, 0.1, 0.3, 1.0, 1.0, 1.0),
        "MPC state weights [roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz]: Cheetah's "
        "values except larger roll/pitch, position and velocity weights suited to Go1's "
        'slow gaits', lo=0.0, constraint='12 entries')
    mpc_alpha: float = param(1e-5, '1/N^2, MPC force regularisation (about the equal weight '
                             'split)', lo=0.0)
    mpc_prepare_solvers: bool = param(True, 'set up the QP solver of every problem size at '
                                      'construction (no later stalls)')
    mpc_solver: str = param('daqp', 'QP solver of the MPC', choices=SOLVERS)
    mu: float = param(0.4, "friction coefficient of the MPC's friction pyramid", lo=0.0,
                      lo_open=True)
    f_min: float = param(0.0, 'N, minimum stance normal force', lo=0.0)
    f_max: float = param(150.0, 'N, maximum stance normal force', lo=0.0, lo_open=True,
                         constraint='> f_min')
    body_height: float = param(0.28, 'm, trunk origin above the terrain under the stance '
                               'feet', lo=0.0, lo_open=True)
    contact_sink: float = param(
        0.002, 'm, how far a loaded foot sphere sinks into the ground (~1 mm with the stiff '
        'feet): used to estimate the ground from the feet when no height map or function '
        'is known', lo=0.0)
    position_lead_limit: float = param(0.05, 'm, how far the integrated xy target may lead '
                                       'the body', lo=0.0)
    yaw_lead_limit: float = param(0.2, 'rad, how far the integrated yaw target may lead the '
                                  'body', lo=0.0)
    idle_hold_time: float = param(
        0.5, 's without any leg in swing after which the body holds over its support (no '
        'steps = no walking: the velocity command is not tracked until steps come again)',
        lo=0.0)
    support_lead_limit: float = param(0.05, 'm, how far the xy target may then lead the '
                                      'centroid of the feet', lo=0.0)
    swing_height: float = param(0.06, 'm, swing apex above the higher of lift-off and '
                                'target', lo=0.0)
    swing_kp: tuple[float, float, float] = param(
        (1000.0, 1000.0, 1000.0), 'N/m, Cartesian swing-foot stiffness along world x, y, z',
        lo=0.0, constraint='3 entries')
    swing_kd: tuple[float, float, float] = param(
        (20.0, 20.0, 20.0), 'N*s/m, Cartesian swing-foot damping along world x, y, z',
        lo=0.0, constraint='3 entries')
    swing_damping_compensation: float = param(1.0, 'share of the MJCF joint damping fed '
                                              'forward on swing legs', lo=0.0)
    stance_joint_kd: float = param(0.0, 'N*m*s/rad, extra joint damping on stance legs',
                                   lo=0.0)
    # Stance hold (0, 0 = off): a horizontal Cartesian spring-damper pulling each stance foot
    # back to where it touched down, added to -J^T f. A loaded foot does not move, so it
    # adds ~nothing; an unloaded one (the MPC gives it no force) is no longer dragged along
    # by the body, which is how most evaluation failures ended without it (docs/RESULTS.md,
    # "The stance hold": key-cell survival 157 -> 196 of 200 for single_leg). Not tuned.
    stance_hold_kp: float = param(400.0, 'N/m, stance hold: horizontal spring pulling a '
                                  'stance foot back to its touchdown spot (0 = off)', lo=0.0)
    stance_hold_kd: float = param(20.0, 'N*s/m, stance hold damping (0 = off)', lo=0.0)
    # Contact-loss gate (0 = off, the default): a stance foot whose contact sensor has read
    # no contact for this long is 'unloaded', and lifting a loaded foot must then leave
    # three loaded (stance and contact) feet or a loaded diagonal pair, else the action is
    # rejected. Off because it costs the shipped GaitNet episodes: at 0.02 s on the key
    # cells (with the hold) it saves single_leg's but loses gaitnet_acyclic's
    # (docs/RESULTS.md, "Contact loss").
    contact_loss_time: float = param(0.0, 's without contact after which a stance foot '
                                     'counts as unloaded (contact-loss gate; 0 = off)', lo=0.0)
    # Replan (off: measured worse, see the package README): the MPC plans no force for an
    # unloaded foot and the swing gains hold it at its stance spot, contact_reach below the
    # ground there unless that is a void, until it touches again or is stepped; at least
    # min_stance_legs stay in the MPC.
    contact_loss_replan: bool = param(False, 'replan without unloaded feet (the MPC gives '
                                      'them no force; the swing gains hold them)')
    contact_reach: float = param(0.01, 'm below the ground an unloaded foot is pulled to',
                                 lo=0.0)
    contact_reach_max: float = param(0.05, 'm, ground lower than this under the spot: a '
                                     'void', lo=0.0)
    standup_duration: float = param(0.5, 's, joint interpolation to the stand pose', lo=0.0,
                                    lo_open=True)
    standup_kp: float = param(100.0, 'N*m/rad, joint PD stiffness during STANDUP', lo=0.0)
    standup_kd: float = param(3.0, 'N*m*s/rad, joint PD damping during STANDUP', lo=0.0)
    walk_settle_time: float = param(0.5, 's in STAND before WALK is entered automatically',
                                    lo=0.0)
    # Staleness of the state (step(state_age, sim_age), notify_stale). The age that counts
    # is the age in sim time where the caller knows it (the state stream comes from a sim:
    # a frozen sim is a frozen world), else the wall age. Older than hold_timeout (either
    # clock): HOLD, the last command (MPC forces, PD targets) stays and the controller does
    # not advance. Older than stale_timeout: DAMPING (ros2_controllers' command timeouts
    # are of this order). With a sim age known, a wall age above stale_wall_timeout damps
    # too (the sim frozen that long, or gone).
    hold_timeout: float = param(0.02, 's, a state older than this: HOLD the last command',
                                lo=0.0, lo_open=True, constraint='< stale_timeout')
    stale_timeout: float = param(0.25, 's, a state older than this: DAMPING', lo=0.0,
                                 lo_open=True, constraint='<= stale_wall_timeout')
    stale_wall_timeout: float = param(1.0, 's of wall time, with a sim age known: DAMPING',
                                      lo=0.0, lo_open=True)
    tilt_limit: float = param(0.8, 'rad, |roll| or |pitch| beyond this -> DAMPING (latched)',
                              lo=0.0, hi=math.pi, lo_open=True, hi_open=True)
    # 10 at the 25 ms MPC period is 0.25 s, the stale_timeout.
    mpc_failure_limit: int = param(
        10, 'MPC solves failing in a row (each falls back to the static weight split) '
        'before the controller damps (latched); 0 = never', lo=0)
    damping_kd: float = param(2.0, 'N*m*s/rad, joint damping in DAMPING mode', lo=0.0)
    max_offset: float = param(0.25, 'm, largest |dx|, |dy| of a footstep action from the '
                              'nominal foot position', lo=0.0)
    min_duration: float = param(SWING_DURATION_RANGE[0], 's, shortest swing of a footstep '
                                'action', lo=0.0, lo_open=True)
    max_duration: float = param(SWING_DURATION_RANGE[1], 's, longest swing of a footstep '
                                'action', lo=0.0, lo_open=True, constraint='>= min_duration')
    max_swing_legs: int = param(MAX_SWING_LEGS, 'legs in swing at once', lo=1, hi=NUM_LEGS)
    min_stance_legs: int = param(2, 'legs that must stay in stance', lo=0, hi=NUM_LEGS - 1)
    early_contact_phase: float = param(0.6, 'contact after this swing fraction ends the swing '
                                       '(> 1: never)', lo=0.0)
    default_ground_height: float = param(
        0.0, 'm, target height when no height map is known', lo=-HEIGHTMAP_MAX_ABS_HEIGHT,
        hi=HEIGHTMAP_MAX_ABS_HEIGHT)
    torque_limit: float = param(45.43, 'N*m, |tau| clamp on every joint (also clamped to the '
                                'MJCF ctrlrange)', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        _check_config(self)

    @property
    def mpc_dt(self) -> float:
        return self.mpc_period_ticks * self.control_dt

    def mpc_config(self) -> MpcConfig:
        return MpcConfig(horizon=self.mpc_horizon, dt=self.mpc_dt,
                         weights=tuple(self.mpc_weights), alpha=self.mpc_alpha, mu=self.mu,
                         f_min=self.f_min, f_max=self.f_max, solver=self.mpc_solver)

    def swing_gains(self) -> SwingGains:
        return SwingGains(kp=tuple(self.swing_kp), kd=tuple(self.swing_kd))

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
    # 'hold_mpc' (a failed MPC solve kept the forces in force), 'static_split_mpc' (a failed
    # solve with the stance changed: the static split), 'damp_stale_wall', 'damp_stale_sim',
    # 'damp_nan_state', 'damp_tilt', 'damp_nonfinite_command', 'damp_mpc'
    event_causes: dict[str, int] = field(default_factory=dict)


def _check_config(cfg: ControllerConfig) -> None:
    """Raise ValueError naming the first field of `cfg` that is out of its range (the
    fields' param() ranges, then the rules between fields)."""
    check_ranges(cfg)
    if not cfg.hold_timeout < cfg.stale_timeout <= cfg.stale_wall_timeout:
        raise ValueError('the staleness timeouts need hold_timeout < stale_timeout <= '
                         f'stale_wall_timeout, got {cfg.hold_timeout!r}, '
                         f'{cfg.stale_timeout!r}, {cfg.stale_wall_timeout!r}')
    if cfg.f_max <= cfg.f_min:
        raise ValueError(f'f_max must be finite and > f_min ({cfg.f_min}), got {cfg.f_max!r}')
    if cfg.max_duration < cfg.min_duration:
        raise ValueError(f'max_duration must be finite and >= min_duration '
                         f'({cfg.min_duration}), got {cfg.max_duration!r}')
    for name, size in (('mpc_weights', 12), ('swing_kp', 3), ('swing_kd', 3)):
        if len(tuple(getattr(cfg, name))) != size:
            raise ValueError(f'{name} needs {size} entries, got {len(tuple(getattr(cfg, name)))}')
    for name in ('mpc_prepare_solvers', 'contact_loss_replan'):
        if not isinstance(getattr(cfg, name), bool):
            raise ValueError(f'{name} must be a bool, got {getattr(cfg, name)!r}')
