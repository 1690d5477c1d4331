"""The controller core over a batch: N robots stepped at once with array math.

Every robot has its own state (rows of (N,) / (N, 4) arrays), its own kinematics data and its
own ConvexMpc (its own OSQP warm starts), so robot i of a batch computes exactly what a
batch of one given robot i's inputs computes. `Controller` (controller.py) is the N = 1 view
used by the ROS node, the in-process loops and the tests: there is one controller.

Call order (per robot i where it says so), every control tick:

    ctrl = BatchController(n, ControllerConfig())
    ctrl.set_command(i, u)                # whenever robot i's velocity command changes
    ctrl.update_heightmap(i, hm)          # whenever a new HeightMap arrives (25 Hz)
    ok, why = ctrl.submit_action(i, a)    # whenever the planner decides (25 Hz)
    cmds = ctrl.step(states, state_age, active)   # every tick, all robots (or `active` ones)

Modes, per robot (the same rules as for one):

- STANDUP: joint PD targets move smoothly from the pose at entry to the stand pose over
  `standup_duration`; then STAND.
- STAND: MPC balance on four feet at `body_height`, velocity command ignored; after
  `walk_settle_time` the controller enters WALK by itself.
- WALK: footstep actions accepted; the MPC tracks the velocity command.
- DAMPING: no feed-forward, joint damping only. Entered on a stale state (age above
  `stale_timeout`, or `notify_stale()` that long), a state with NaN/inf, or roll/pitch
  beyond `tilt_limit`. Stale/NaN damping ends with the next fresh finite state
  (-> STANDUP); tilt damping is latched at once and until `reset()` (the robot has fallen).

Staleness: the age of a state counts in sim time where the caller knows it (`sim_age`: the
stream comes from a sim, and a frozen sim is a frozen world), else in wall time
(`state_age`). A state older than `hold_timeout` on either clock is a HOLD: the robot's
previous command (MPC forces, PD targets) stays, its controller does not advance, and a hold
event is counted with its cause; older than `stale_timeout` it is DAMPING, as is a wall age
above `stale_wall_timeout` with a sim age known. A fresh state ends a hold.

Time base: a step advances the robot's timers (mode time, swings, contact loss, idle hold),
its commanded targets and its MPC countdown by the ticks between this state and the one it
last stepped on (1 when it sees every state; at most hold_timeout's ticks), so a caller that
skips states, such as a realtime node behind the sim, keeps to sim time.

MPC off the tick (`set_mpc_deferred(True)`, the realtime ROS node): a due solve is not run
in step() but left as the robot's newest `MpcRequest` (its problem built at that tick);
the caller solves it elsewhere with `solve_many([ctrl.mpcs[i]], [req.problem])` and hands
the result back with `apply_mpc_result(req, result)`, which the next step uses. A result for
an older episode or mode epoch (reset, DAMPING, STANDUP since the request) is dropped.

Stance legs: tau = -J^T f with the MPC's world force (held between solves, Jacobian of the
current tick), plus the stance hold: J^T of a horizontal spring-damper force towards the
foot's touchdown spot. Swing legs: Cartesian PD on the swing trajectory plus the leg's gravity
torque. Every output is clamped to the actuator limits and is never NaN.

Per-robot Python runs only where it is rare: mode changes, action submission, swing starts
and touchdowns, the MPC problems of the robots due for a solve, status(). The kinematics are
MuJoCo's (mj_kinematics, mj_jacSite, mj_rne) per robot.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import copy
from dataclasses import dataclass, field, replace
import math
from typing import Any

from gaitnet_common.constants import (
    FOOT_RADIUS,
    JOINTS_PER_LEG,
    LEG_NAMES,
    NO_ACTION,
    NUM_JOINTS,
    NUM_LEGS,
    STAND_JOINT_POS,
)
from gaitnet_common.geometry import heightmap_cells, yaw_rotation
from gaitnet_common.types import (
    FootstepAction,
    HeightMap,
    JointCommand,
    JointCommandBatch,
    RobotStateBatch,
)
import numpy as np

from gaitnet_control.batch_kinematics import BatchKinematics
from gaitnet_control.config import ControllerConfig, ControllerStatus, Mode
from gaitnet_control.kinematics import Kinematics, lift_keeps_support
from gaitnet_control.legs import LegBatch
from gaitnet_control.mpc import GRAVITY, NX, ConvexMpc, MpcProblem, MpcResult, solve_many
from gaitnet_control.swing import swing_force, swing_reference

MODES = (Mode.STANDUP, Mode.STAND, Mode.WALK, Mode.DAMPING)  # mode codes 0..3
STANDUP, STAND, WALK, DAMPING = range(4)
# DAMPING reasons that a fresh state does not end (a reset does): a tilt, failing MPC.
LATCHED = ('tilt', 'mpc failed')
_CODE = {m: k for k, m in enumerate(MODES)}
# Per-robot arrays of the controller that evolve (a snapshot copies row i of each); the
# kinematics outputs are included so that a restored robot reads as it did.
_ROW_ARRAYS = ('mode', 'mode_time', 'entry_q', 'entry_set', 'tick', 'mpc_countdown', 'u',
               'forces', 'hold', 'no_contact', 'unloaded', 'p_des', 'p_des_set', 'held',
               'idle', 'yaw_des', 'mpc_solve_ms', 'mpc_solves', 'mpc_failures',
               'mpc_fail_streak',
               'input_rejects', 'cmd_q', 'cmd_qd', 'cmd_kp', 'cmd_kd', 'cmd_tau',
               'foot_pos', 'foot_vel', 'leg_jac', 'leg_gravity', 'rot', 'rpy', 'holding',
               'hold_events', 'damp_events', 'mpc_epoch', 'last_time')


def _sel(rows: np.ndarray, n: int) -> np.ndarray | slice:
    """Index of robots `rows` (ascending) of n: a slice when they are all (cheaper)."""
    return slice(None) if rows.size == n else rows


@dataclass
class ControllerSnapshot:
    """Everything of one robot's controller that evolves, to continue it later
    (BatchController.snapshot / restore). The MPC solvers' warm starts are not in it."""

    arrays: dict[str, np.ndarray]
    leg_arrays: dict[str, np.ndarray]
    mode_reason: str
    last_reject_reason: str
    pending: list[FootstepAction]
    touchdowns: list[Any]
    heightmap: HeightMap | None
    height_fn: Callable[[float, float], float] | None
    event_causes: dict[str, int] = field(default_factory=dict)


@dataclass
class MpcRequest:
    """A deferred MPC solve: robot `robot`'s problem built at its controller tick `tick`."""

    robot: int
    tick: int
    epoch: int  # the robot's mpc_epoch at the request
    problem: MpcProblem
    time: float = math.nan  # s, the time of the state it was built on


class BatchController:
    """N robots' controllers stepped together; robot i is row i of every array."""

    def __init__(self, n: int, cfg: ControllerConfig | None = None,
                 prepare_solvers: bool | None = None) -> None:
        """prepare_solvers: set up every OSQP size at construction (None: the config's
        mpc_prepare_solvers for N = 1, off for a batch, whose solvers are set up at their
        first use; results are the same either way)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f'n must be a positive integer, got {n!r}')
        self.n = n = int(n)
        self.cfg = cfg = cfg or ControllerConfig()
        first = Kinematics()
        self.kins = [first] + [Kinematics(first.model) for _ in range(n - 1)]
        rb = first.rigid_body
        self.rigid_body = rb
        if prepare_solvers is None:
            prepare_solvers = cfg.mpc_prepare_solvers and n == 1
        self.mpcs = [ConvexMpc(cfg.mpc_config(), rb.mass, rb.inertia_base) for _ in range(n)]
        if prepare_solvers:
            for mpc in self.mpcs:
                mpc.prepare()
        self.legs = LegBatch(n, cfg.leg_config())
        self.swing_gains = cfg.swing_gains()
        ctrl_range = np.abs(first.model.actuator_ctrlrange).min(axis=1)
        self.torque_limit = np.minimum(ctrl_range, cfg.torque_limit)
        self._stand_q = np.array(STAND_JOINT_POS, dtype=float)
        # The MJCF's passive joint damping, cancelled along the swing (feed-forward).
        self._joint_damping = first.joint_damping * cfg.swing_damping_compensation
        self._leg_damping = self._joint_damping.reshape(NUM_LEGS, JOINTS_PER_LEG)
        self._swing_reg = 1e-4 * np.eye(3)  # regularises the swing legs' J^T J
        # Kinematics outputs, written for every robot by the closed-form BatchKinematics
        # (equal to MuJoCo's to 1e-9, tests/control/test_batch_kinematics.py); each robot's
        # Kinematics object views its rows (Controller.kin) and gives the rigid-body model.
        self.batch_kin = bk = BatchKinematics(n, first.model)
        self.foot_pos, self.foot_vel, self.leg_jac = bk.foot_pos, bk.foot_vel, bk.leg_jac
        self.leg_gravity, self.rot, self.rpy = bk.leg_gravity, bk.rot, bk.rpy
        for i, kin in enumerate(self.kins):
            kin.foot_pos, kin.foot_vel = self.foot_pos[i], self.foot_vel[i]
            kin.leg_jac, kin.leg_gravity = self.leg_jac[i], self.leg_gravity[i]
            kin.rot, kin.rpy = self.rot[i], self.rpy[i]
        # Controller state.
        self.mode = np.zeros(n, dtype=np.int8)
        self.mode_reason = ['reset'] * n
        self.mode_time = np.zeros(n)
        self.entry_q = np.zeros((n, NUM_JOINTS))  # joint pose at STANDUP entry
        self.entry_set = np.zeros(n, dtype=bool)
        self.tick = np.zeros(n, dtype=np.int64)
        self.mpc_countdown = np.zeros(n, dtype=np.int64)
        self.u = np.zeros((n, 3))
        self.pending: list[list[FootstepAction]] = [[] for _ in range(n)]
        self.forces = np.zeros((n, NUM_LEGS, 3))  # MPC world force of each stance foot
        # World spot each stance foot is held to: taken at its first stance tick (touchdown or
        # stand), nan while it swings.
        self.hold = np.full((n, NUM_LEGS, 3), np.nan)
        self.no_contact = np.zeros((n, NUM_LEGS))  # s each foot has read no contact
        self.unloaded = np.zeros((n, NUM_LEGS), dtype=bool)  # stance feet without contact
        self.p_des = np.zeros((n, 2))  # integrated xy target (valid where p_des_set)
        self.p_des_set = np.zeros(n, dtype=bool)
        self.held = np.zeros(n, dtype=bool)  # idle hold on: no steps, body over its support
        self.idle = np.zeros(n)  # s without a leg in swing
        self.yaw_des = np.zeros(n)
        self.heightmaps: list[HeightMap | None] = [None] * n
        self.height_fns: list[Callable[[float, float], float] | None] = [None] * n
        self.mpc_solve_ms = np.zeros(n)
        self.mpc_solves = np.zeros(n, dtype=np.int64)
        self.mpc_failures = np.zeros(n, dtype=np.int64)
        self.mpc_fail_streak = np.zeros(n, dtype=np.int64)  # failed solves in a row
        self.input_rejects = np.zeros(n, dtype=np.int64)
        # The last command of each robot (an inactive robot's row is its previous command).
        self.cmd_q = np.zeros((n, NUM_JOINTS))
        self.cmd_qd = np.zeros((n, NUM_JOINTS))
        self.cmd_kp = np.zeros((n, NUM_JOINTS))
        self.cmd_kd = np.zeros((n, NUM_JOINTS))
        self.cmd_tau = np.zeros((n, NUM_JOINTS))
        # Staleness events (kept over reset(), like the action counters).
        self.holding = np.zeros(n, dtype=bool)
        self.hold_events = np.zeros(n, dtype=np.int64)
        self.damp_events = np.zeros(n, dtype=np.int64)
        self.event_causes: list[dict[str, int]] = [{} for _ in range(n)]
        # Deferred MPC: the newest request per robot; the epoch bumps on reset and on
        # DAMPING/STANDUP entry so that a late result of an earlier epoch is dropped.
        self.mpc_deferred = False
        self.mpc_requests: list[MpcRequest | None] = [None] * n
        self.mpc_epoch = np.zeros(n, dtype=np.int64)
        # The time base follows the states: a step advances timers and targets by the ticks
        # since the previous state (1 when every state is seen; at most hold_timeout's ticks),
        # so a caller that skips states (a realtime node behind the sim) keeps sim time.
        self.last_time = np.full(n, np.nan)  # time of the previous state stepped on
        self.dt_ticks = np.ones(n, dtype=np.int64)
        self.dt = np.full(n, cfg.control_dt)
        self._max_dt_ticks = max(1, int(round(cfg.hold_timeout / cfg.control_dt)))
        self.reset()

    # ------------------------------------------------------------------ per-robot views

    @property
    def in_swing(self) -> np.ndarray:
        """(N, 4) bool, legs in swing."""
        return self.legs.in_swing

    @property
    def swing_count(self) -> np.ndarray:
        """(N, 4) swings started per leg (changes when a swing starts)."""
        return self.legs.swing_count

    @property
    def swing_start_time(self) -> np.ndarray:
        """(N, 4) state time of each leg's latest lift-off, s."""
        return self.legs.swing_start_time

    def touchdowns(self, i: int) -> deque:
        """Robot i's recorded touchdowns (legs.Touchdown), oldest first."""
        return self.legs.touchdowns[i]

    def landing_errors(self, i: int) -> np.ndarray:
        """Robot i's horizontal landing errors over its recorded touchdowns, m."""
        return self.legs.landing_errors(i)

    def mode_of(self, i: int) -> Mode:
        return MODES[self.mode[i]]

    def status(self, i: int) -> ControllerStatus:
        errors = self.legs.landing_errors(i)
        legs = self.legs
        in_swing = legs.in_swing[i].copy()
        phase = np.where(in_swing, np.minimum(legs.elapsed[i] / legs.duration[i], 1.0), 0.0)
        remaining = np.where(in_swing, np.maximum(legs.duration[i] - legs.elapsed[i], 0.0),
                             0.0)
        return ControllerStatus(
            tick=int(self.tick[i]), mode=MODES[self.mode[i]].value,
            mode_reason=self.mode_reason[i], in_swing=in_swing, swing_remaining=remaining,
            swing_phase=phase, mpc_solve_ms=float(self.mpc_solve_ms[i]),
            mpc_solves=int(self.mpc_solves[i]), mpc_failures=int(self.mpc_failures[i]),
            accepted=int(legs.accepted[i]), rejected=int(legs.rejected[i]),
            last_reject_reason=legs.last_reject_reason[i], touchdowns=len(errors),
            landing_error_median=float(np.median(errors)) if errors.size else math.nan,
            landing_error_p99=float(np.percentile(errors, 99)) if errors.size else math.nan,
            stance_forces=self.forces[i].copy(), holding=bool(self.holding[i]),
            hold_events=int(self.hold_events[i]), damp_events=int(self.damp_events[i]),
            event_causes=dict(self.event_causes[i]))

    # ------------------------------------------------------------------ inputs

    def _rows(self, which: Any) -> np.ndarray:
        if which is None:
            return np.arange(self.n)
        rows = np.atleast_1d(np.asarray(which))
        if rows.dtype == bool:
            if rows.shape != (self.n,):
                raise ValueError(f'a mask of robots needs shape ({self.n},), got {rows.shape}')
            return np.flatnonzero(rows)
        if rows.size and (rows.min() < 0 or rows.max() >= self.n):
            raise ValueError(f'robot index out of range 0..{self.n - 1}: {rows.tolist()}')
        return rows.astype(np.int64)

    def reset(self, which: Any = None) -> None:
        """Robots `which` (indices or an (N,) mask; default all) back to STANDUP with all
        legs in stance (call after their sims reset). Counters of accepted/rejected actions
        and the touchdown history are kept, as are height functions."""
        rows = self._rows(which)
        self.mode[rows] = STANDUP
        for i in rows:
            self.mode_reason[i] = 'reset'
            self.pending[i].clear()
            self.heightmaps[i] = None
        self.mode_time[rows] = 0.0
        self.entry_set[rows] = False
        self.tick[rows] = 0
        self.mpc_countdown[rows] = 0
        self.u[rows] = 0.0
        self.legs.reset(rows)
        self.forces[rows] = 0.0
        self.hold[rows] = np.nan
        self.no_contact[rows] = 0.0
        self.unloaded[rows] = False
        self.p_des_set[rows] = False
        self.held[rows] = False
        self.idle[rows] = 0.0
        self.yaw_des[rows] = 0.0
        self.mpc_solve_ms[rows] = 0.0
        self.mpc_solves[rows] = 0
        self.mpc_failures[rows] = 0
        self.mpc_fail_streak[rows] = 0
        self.input_rejects[rows] = 0
        self.holding[rows] = False
        self.last_time[rows] = np.nan
        self.mpc_epoch[rows] += 1
        for i in rows:
            self.mpc_requests[i] = None

    def set_command(self, i: int, u: np.ndarray) -> bool:
        """Velocity command [vx, vy, wz] in the yaw-aligned base frame; False if rejected."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            self.input_rejects[i] += 1
            return False
        self.u[i] = u
        return True

    def set_height_function(self, i: int, fn: Callable[[float, float], float] | None) -> None:
        """Terrain height at world (x, y) for robot i's swing targets; overrides its map."""
        self.height_fns[i] = fn

    def update_heightmap(self, i: int, hm: HeightMap) -> bool:
        """Robot i's latest per-leg terrain patches for swing target heights; False if
        rejected."""
        if not (np.all(np.isfinite(hm.centers)) and math.isfinite(hm.yaw)
                and math.isfinite(hm.resolution) and hm.resolution > 0):
            self.input_rejects[i] += 1
            return False
        self.heightmaps[i] = hm
        return True

    def submit_action(self, i: int, action: FootstepAction) -> tuple[bool, str]:
        """Validate robot i's footstep action; a valid one starts at its next step()."""
        if action.leg == NO_ACTION and not isinstance(action.leg, bool):
            return True, 'no action'
        pending = tuple(a.leg for a in self.pending[i])
        reason = self.legs.check(i, action, self.mode[i] == WALK, pending)
        if reason is None:
            reason = self._support_after_lift(i, action.leg, pending)
        self.legs.record(i, reason)
        if reason is not None:
            return False, reason
        self.pending[i].append(action)
        return True, 'accepted'

    def _support_after_lift(self, i: int, leg: int, pending: tuple[int, ...]) -> str | None:
        """With the contact-loss rule on, lifting a loaded foot must leave three loaded
        (stance and in contact) feet, or two on a diagonal; None if it does (or the foot is
        unloaded: re-stepping it takes no support away), else the reason."""
        if self.cfg.contact_loss_time <= 0.0 or self.unloaded[i, leg]:
            return None
        loaded = ~self.legs.in_swing[i] & ~self.unloaded[i]
        loaded[list(pending)] = False
        if lift_keeps_support(leg, loaded):
            return None
        loaded[leg] = False
        feet = np.flatnonzero(loaded).tolist()
        unloaded = [LEG_NAMES[k] for k in np.flatnonzero(self.unloaded[i])]
        return (f'lifting {LEG_NAMES[leg]} would leave only '
                f'{", ".join(LEG_NAMES[k] for k in feet) or "no foot"} loaded '
                f'(unloaded: {", ".join(unloaded) or "none"})')

    def notify_stale(self, i: int, age: float = math.inf,
                     sim_age: float = math.nan) -> JointCommand:
        """Tell robot i's controller no fresh state arrived for `age` s of wall time
        (`sim_age` s of sim time, nan = unknown); returns the command to apply: the held
        previous one or, past the stale timeout, damping (the staleness rules above)."""
        hold, damp = self._staleness(np.array([float(age)]), np.array([float(sim_age)]))
        if damp[0] is not None:
            self._enter(i, DAMPING, damp[0][1], damp[0][0])
            self._damp(np.array([i]))
        elif hold[0] is not None:
            self._hold(i, hold[0])
        return self._command_row(i)

    def _staleness(self, age: np.ndarray, sim_age: np.ndarray | None
                   ) -> tuple[list[str | None], list[tuple[str, str] | None]]:
        """Per robot: the hold cause (None: no hold) and the damping (cause, reason) (None:
        no damping) of states `age` s old on the wall clock and `sim_age` s in sim time
        (None or nan: unknown)."""
        cfg = self.cfg
        n = age.size
        holds: list[str | None] = [None] * n
        damps: list[tuple[str, str] | None] = [None] * n
        if not ((age > cfg.hold_timeout).any()
                or (sim_age is not None and (sim_age > cfg.hold_timeout).any())):
            return holds, damps  # the common case: every state fresh (nan compares False)
        if sim_age is None:
            sim_age = np.full(n, math.nan)
        for i in range(n):
            wall, sim = float(age[i]), float(sim_age[i])
            known = not math.isnan(sim)
            if known and sim > cfg.stale_timeout:
                damps[i] = ('damp_stale_sim', f'state stale ({sim:.3f} s of sim time)')
            elif wall > (cfg.stale_wall_timeout if known else cfg.stale_timeout):
                damps[i] = ('damp_stale_wall', f'state stale ({wall:.3f} s)')
            elif known and sim > cfg.hold_timeout:
                holds[i] = 'hold_sim'
            elif wall > cfg.hold_timeout:
                holds[i] = 'hold_wall'
        return holds, damps

    def _hold(self, i: int, cause: str) -> None:
        """Robot i holds its previous command (counted once per hold, by cause)."""
        if not self.holding[i]:
            self.holding[i] = True
            self.hold_events[i] += 1
            self._count(i, cause)

    def _count(self, i: int, cause: str) -> None:
        causes = self.event_causes[i]
        causes[cause] = causes.get(cause, 0) + 1

    # ------------------------------------------------------------------ snapshots

    def snapshot(self, i: int) -> ControllerSnapshot:
        """Everything of robot i's controller that evolves (copies). The MPC solvers are not
        in it: OSQP cannot hand its iterate back (see restore)."""
        return ControllerSnapshot(
            arrays={k: np.copy(getattr(self, k)[i]) for k in _ROW_ARRAYS},
            leg_arrays={k: np.copy(getattr(self.legs, k)[i]) for k in LegBatch.ROW_ARRAYS},
            mode_reason=self.mode_reason[i],
            last_reject_reason=self.legs.last_reject_reason[i],
            pending=[replace(a) for a in self.pending[i]],
            touchdowns=list(self.legs.touchdowns[i]),
            heightmap=self.heightmaps[i], height_fn=self.height_fns[i],
            event_causes=dict(self.event_causes[i]))

    def restore(self, i: int, snap: ControllerSnapshot, fresh_solvers: bool = False) -> None:
        """Robot i continues from `snap` (taken from any robot of any BatchController of the
        same config). Its MPC solvers keep their warm starts, or with fresh_solvers are new
        (no warm start, OSQP's initial rho; set up at first use), so that what follows
        depends on the snapshot alone: every restore of one snapshot with fresh_solvers
        then steps bit-identically (given the same states)."""
        epoch = int(self.mpc_epoch[i])
        for k, v in snap.arrays.items():
            getattr(self, k)[i] = v
        # A deferred solve still in flight from before the restore must not apply to it.
        self.mpc_epoch[i] = max(epoch, int(self.mpc_epoch[i])) + 1
        for k, v in snap.leg_arrays.items():
            getattr(self.legs, k)[i] = v
        self.mode_reason[i] = snap.mode_reason
        self.legs.last_reject_reason[i] = snap.last_reject_reason
        self.pending[i] = [replace(a) for a in snap.pending]
        self.legs.touchdowns[i].clear()
        self.legs.touchdowns[i].extend(snap.touchdowns)
        self.heightmaps[i] = snap.heightmap
        self.height_fns[i] = snap.height_fn
        self.event_causes[i] = dict(snap.event_causes)
        self.mpc_requests[i] = None
        if fresh_solvers:
            rb = self.rigid_body
            self.mpcs[i] = ConvexMpc(self.cfg.mpc_config(), rb.mass, rb.inertia_base)

    def copy_snapshot(self, snap: ControllerSnapshot) -> ControllerSnapshot:
        """A deep copy of `snap` (height map and height function shared)."""
        return ControllerSnapshot(
            arrays={k: v.copy() for k, v in snap.arrays.items()},
            leg_arrays={k: v.copy() for k, v in snap.leg_arrays.items()},
            mode_reason=snap.mode_reason, last_reject_reason=snap.last_reject_reason,
            pending=[replace(a) for a in snap.pending], touchdowns=copy.copy(snap.touchdowns),
            heightmap=snap.heightmap, height_fn=snap.height_fn,
            event_causes=dict(snap.event_causes))

    # ------------------------------------------------------------------ the tick

    def step(self, states: RobotStateBatch, state_age: np.ndarray | None = None,
             active: np.ndarray | None = None,
             sim_age: np.ndarray | None = None) -> JointCommandBatch:
        """One control tick of the robots in `active` ((N,) bool, default all): the joint
        commands to apply until their next tick. Rows of inactive robots are their previous
        commands and their controllers are untouched. state_age (N,): how old each state
        is on the caller's steady clock (s), default 0; sim_age (N,): how old in sim time
        (s; nan or None: unknown). A robot whose state is old enough to hold keeps its
        previous command and is not advanced either (the staleness rules above)."""
        n, cfg = self.n, self.cfg
        if len(states) != n:
            raise ValueError(f'states has {len(states)} robots, the controller {n}')
        act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        age = np.zeros(n) if state_age is None else np.asarray(state_age, dtype=float)
        sim = None if sim_age is None else np.asarray(sim_age, dtype=float)
        if act.shape != (n,) or age.shape != (n,) or (sim is not None and sim.shape != (n,)):
            raise ValueError(f'active, state_age and sim_age need shape ({n},)')
        if sim is not None and np.any(sim < 0):
            raise ValueError(f'sim_age must be >= 0 or nan, got {sim.tolist()}')
        holds, stale_damps = self._staleness(age, sim)
        if any(h is not None for h in holds):
            held = np.array([h is not None for h in holds]) & act & np.isfinite(age)
            for i in np.flatnonzero(held):
                self._hold(i, holds[i])
            act = act & ~held
        self.holding[act] = False
        self.tick[act] += 1
        gap = np.rint((states.time - self.last_time) / cfg.control_dt)  # nan where unknown
        ticks = np.where(gap > 1, np.minimum(gap, self._max_dt_ticks), 1.0)
        self.dt_ticks = np.where(act, ticks, 1).astype(np.int64)
        self.dt = self.dt_ticks * cfg.control_dt
        self.last_time[act] = states.time[act]
        # NaN/inf propagate through a sum: every float of each state, and its time.
        total = states.values.sum(axis=1) + states.time
        finite = np.isfinite(total) & np.isfinite(age)
        damp = np.zeros(n, dtype=bool)
        go = act & finite
        if not go.all():
            for i in np.flatnonzero(act & ~finite):
                self.input_rejects[i] += 1
                self._enter(i, DAMPING, 'state contains NaN or inf', 'damp_nan_state')
                damp[i] = True
        if any(d is not None for d in stale_damps):
            stale = go & np.array([d is not None for d in stale_damps])
            for i in np.flatnonzero(stale):
                cause, reason = stale_damps[i]
                self._enter(i, DAMPING, reason, cause)
                damp[i] = True
            go &= ~stale
        resumed = go & (self.mode == DAMPING)
        if resumed.any():
            for i in np.flatnonzero(resumed):
                if self.mode_reason[i].startswith(LATCHED):
                    damp[i] = True
                    go[i] = False
                else:
                    self._enter(i, STANDUP, 'state resumed')
        rows = np.flatnonzero(go)
        self._update_kinematics(rows, states)
        roll, pitch = self.rpy[rows, 0], self.rpy[rows, 1]
        tilted = np.maximum(np.abs(roll), np.abs(pitch)) > cfg.tilt_limit
        if tilted.any():
            for k in np.flatnonzero(tilted):
                i = rows[k]
                self._enter(i, DAMPING, f'tilt roll {roll[k]:.2f} pitch {pitch[k]:.2f} rad',
                            'damp_tilt')
                damp[i] = True
            rows = rows[~tilted]
        self.mode_time[rows] += self.dt[rows]
        up = self.mode[rows] == STANDUP
        if up.any():
            self._standup(rows[up], states)
            rows_b = rows[~up]
        else:
            rows_b = rows
        settled = (self.mode[rows_b] == STAND) & (self.mode_time[rows_b] >= cfg.walk_settle_time)
        if settled.any():
            for i in rows_b[settled]:
                self._enter(i, WALK, 'stand settled')
        self._balance(rows_b, states)
        damp[rows_b[self.mode[rows_b] == DAMPING]] = True  # the MPC failed too often
        sl = _sel(rows, n)
        self.cmd_tau[sl] = np.minimum(np.maximum(self.cmd_tau[sl], -self.torque_limit),
                                      self.torque_limit)
        out = (self.cmd_tau[sl].sum(axis=1) + self.cmd_q[sl].sum(axis=1)
               + self.cmd_qd[sl].sum(axis=1))
        bad = ~np.isfinite(out)
        if bad.any():
            for i in rows[bad]:
                self._enter(i, DAMPING, 'non-finite command', 'damp_nonfinite_command')
                damp[i] = True
        if damp.any():
            self._damp(np.flatnonzero(damp))
        return JointCommandBatch(self.cmd_q.copy(), self.cmd_qd.copy(), self.cmd_kp.copy(),
                                 self.cmd_kd.copy(), self.cmd_tau.copy())

    def _command_row(self, i: int) -> JointCommand:
        return JointCommand(self.cmd_q[i].copy(), self.cmd_qd[i].copy(), self.cmd_kp[i].copy(),
                            self.cmd_kd[i].copy(), self.cmd_tau[i].copy())

    def _update_kinematics(self, rows: np.ndarray, states: RobotStateBatch) -> None:
        self.batch_kin.update(states.base_pos, states.base_quat, states.q,
                              states.base_lin_vel, states.base_ang_vel, states.qd, rows=rows)

    def _enter(self, i: int, mode: int, reason: str, cause: str = '') -> None:
        """Robot i to `mode`; an entry into DAMPING is counted under `cause`."""
        current, why = self.mode[i], self.mode_reason[i]
        if mode == current and reason.split(' ')[0] == why.split(' ')[0]:
            return
        if current == DAMPING and why.startswith(LATCHED) and mode == DAMPING:
            return
        if mode == DAMPING:
            self.damp_events[i] += 1
            self._count(i, cause or 'damp_other')
        self.mode[i] = mode
        self.mode_reason[i] = reason
        self.mode_time[i] = 0.0
        self.entry_set[i] = False
        if mode in (DAMPING, STANDUP):
            self.pending[i].clear()
            self.legs.reset(i)
            self.hold[i] = np.nan
            self.no_contact[i] = 0.0
            self.unloaded[i] = False
            self.p_des_set[i] = False
            self.mpc_epoch[i] += 1
            self.mpc_requests[i] = None
        if mode == STAND:
            self.mpc_countdown[i] = 0
            if self.mpc_deferred:  # until the first solve comes back: the static split
                self.forces[i] = 0.0
                self.forces[i, :, 2] = self.rigid_body.mass * GRAVITY / NUM_LEGS

    def _damp(self, rows: np.ndarray) -> None:
        """The safe command of `rows`: no feed-forward, joint damping only."""
        self.forces[rows] = 0.0
        self.cmd_q[rows] = 0.0
        self.cmd_qd[rows] = 0.0
        self.cmd_kp[rows] = 0.0
        self.cmd_kd[rows] = self.cfg.damping_kd
        self.cmd_tau[rows] = 0.0

    def _standup(self, rows: np.ndarray, states: RobotStateBatch) -> None:
        sl = _sel(rows, self.n)
        if rows.size == 0:
            return
        cfg = self.cfg
        fresh = rows[~self.entry_set[sl]]
        self.entry_q[fresh] = states.q[fresh]
        self.entry_set[fresh] = True
        s = np.minimum(self.mode_time[sl] / cfg.standup_duration, 1.0)
        blend = s * s * (3.0 - 2.0 * s)
        entry = self.entry_q[sl]
        self.cmd_q[sl] = entry + (self._stand_q - entry) * blend[:, None]
        self.cmd_qd[sl] = 0.0
        self.cmd_kp[sl] = cfg.standup_kp
        self.cmd_kd[sl] = cfg.standup_kd
        self.cmd_tau[sl] = 0.0
        for i in rows[s >= 1.0]:
            self._enter(i, STAND, 'stand-up done')

    # ------------------------------------------------------------------ stance + swing

    def _start_pending(self, i: int, states: RobotStateBatch) -> bool:
        started = False
        yaw = self.rpy[i, 2]
        rz = yaw_rotation(yaw)
        kin = self.kins[i]
        for action in self.pending[i]:
            if self.legs.check(i, action, True) is not None:
                continue
            nominal = kin.nominal_foot_world(action.leg, states.base_pos[i], yaw)
            target = np.zeros(3)
            target[:2] = nominal + rz[:2, :2] @ np.array([action.dx, action.dy])
            target[2] = self.terrain_height(i, target[0], target[1]) + FOOT_RADIUS
            self.legs.start(i, action.leg, action.duration, self.foot_pos[i, action.leg],
                            target, float(states.time[i]))
            started = True
        self.pending[i].clear()
        return started

    def terrain_height(self, i: int, x: float, y: float) -> float:
        """Terrain height at world (x, y) for robot i: its height function, else its height
        map, else the default."""
        return float(self.terrain_heights(i, np.array([[x, y]]))[0])

    def terrain_heights(self, i: int, xy: np.ndarray) -> np.ndarray:
        """terrain_height at each of the world points xy (K, 2), as an array (K,)."""
        fn = self.height_fns[i]
        if fn is not None:
            return np.array([float(fn(x, y)) for x, y in xy], dtype=float)
        out = np.full(len(xy), float(self.cfg.default_ground_height))
        hm = self.heightmaps[i]
        if hm is None:
            return out
        # Each point's cell in every leg's patch; the first leg whose patch holds the point
        # with a finite height gives it.
        r, k, inside = heightmap_cells(hm, xy[:, 0], xy[:, 1])
        leg_idx = np.broadcast_to(np.arange(r.shape[0])[:, None], r.shape)
        h = np.full(r.shape, np.nan)
        h[inside] = hm.heights[leg_idx[inside], r[inside], k[inside]]
        found = np.isfinite(h)
        first = np.argmax(found, axis=0)
        hit = found.any(axis=0)
        out[hit] = h[first[hit], np.flatnonzero(hit)]
        return out

    def _ground_height(self, i: int, stance_feet: np.ndarray) -> float:
        """Mean terrain height under robot i's stance feet (from the feet if no terrain is
        known)."""
        if self.height_fns[i] is not None or self.heightmaps[i] is not None:
            return float(np.mean(self.terrain_heights(i, stance_feet[:, :2])))
        return float(np.mean(stance_feet[:, 2])) - FOOT_RADIUS + self.cfg.contact_sink

    def _balance(self, rows: np.ndarray, states: RobotStateBatch) -> None:
        sl = _sel(rows, self.n)
        if rows.size == 0:
            return
        cfg = self.cfg
        walking = self.mode[sl] == WALK
        changed = np.zeros(rows.size, dtype=bool)
        if any(self.pending):
            for k in np.flatnonzero(walking):
                if self.pending[rows[k]]:
                    changed[k] = self._start_pending(rows[k], states)
        contact = states.foot_contact[sl].astype(bool)
        ended, _ = self.legs.advance(rows, self.dt[sl][:, None], contact, self.foot_pos[sl],
                                     states.time[sl])
        changed |= ended
        changed |= self._update_unloaded(rows, contact)
        self._advance_targets(rows, states, walking)
        self.mpc_countdown[sl] -= self.dt_ticks[sl]
        due = (self.mpc_countdown[sl] <= 0) | changed
        if self.mpc_deferred and due.any():
            for i, problem in zip(rows[due], self.mpc_problems(rows[due], states), strict=True):
                self.mpc_requests[i] = MpcRequest(int(i), int(self.tick[i]),
                                                  int(self.mpc_epoch[i]), problem,
                                                  float(states.time[i]))
        elif not self.mpc_deferred:
            self.solve_mpc(rows[due], states)
        self.mpc_countdown[rows[due]] = cfg.mpc_period_ticks
        self._leg_torques(rows, states)

    def _leg_torques(self, rows: np.ndarray, states: RobotStateBatch) -> None:
        """Stance and swing torques of robots `rows` (STAND/WALK) into the command arrays."""
        n = self.n
        sl = _sel(rows, n)
        cfg = self.cfg
        k = rows.size
        jac = self.leg_jac[sl]  # (k, 4, 3, 3)
        jac_t = jac.transpose(0, 1, 3, 2)
        foot, foot_vel = self.foot_pos[sl], self.foot_vel[sl]
        swing = self.legs.in_swing[sl]
        stance = ~swing
        hold = self.hold[sl]
        take = stance & ~np.isfinite(hold[..., 0])
        hold[take] = foot[take]
        hold[swing] = np.nan
        self.hold[sl] = hold
        tau = ((-jac_t) @ self.forces[sl][..., None])[..., 0]
        kd = np.where(stance, cfg.stance_joint_kd, 0.0)
        if cfg.stance_hold_kp > 0.0 or cfg.stance_hold_kd > 0.0:
            pull = np.zeros((k, NUM_LEGS, 3))
            pull[..., :2] = (cfg.stance_hold_kp * (hold[..., :2] - foot[..., :2])
                             - cfg.stance_hold_kd * foot_vel[..., :2])
            tau += (jac_t @ pull[..., None])[..., 0]
        if swing.any():
            legs = self.legs
            r, leg = np.nonzero(swing)  # the swing legs: local row, leg
            i = rows[r]  # their robots
            sj, sjt = jac[r, leg], jac_t[r, leg]  # (m, 3, 3)
            duration = legs.duration[i, leg]
            pos, vel, _ = swing_reference(
                legs.start_pos[i, leg], legs.target[i, leg], cfg.swing_height,
                np.minimum(legs.elapsed[i, leg] / duration, 1.0), duration)
            fv = foot_vel[r, leg]
            force = swing_force(self.swing_gains, pos, vel, foot[r, leg], fv)
            # Joint velocity that realises the desired foot velocity, given the part of the
            # foot's velocity that comes from the moving base.
            qd = states.qd.reshape(n, NUM_LEGS, JOINTS_PER_LEG)[i, leg]
            from_base = fv - (sj @ qd[..., None])[..., 0]
            qd_des = np.linalg.solve(sjt @ sj + self._swing_reg,
                                     sjt @ (vel - from_base)[..., None])[..., 0]
            tau[r, leg] = ((sjt @ force[..., None])[..., 0] + self.leg_gravity[i, leg]
                           + self._leg_damping[leg] * qd_des)
        if cfg.contact_loss_replan:  # unloaded stance feet: to their spot, down
            for r, leg in zip(*np.nonzero(stance & self.unloaded[sl]), strict=True):
                i = rows[r]
                force = swing_force(self.swing_gains, self._reach_target(i, leg), np.zeros(3),
                                    foot[r, leg], foot_vel[r, leg])
                tau[r, leg] = jac_t[r, leg] @ force + self.leg_gravity[i, leg]
                kd[r, leg] = 0.0
        self.cmd_q[sl] = 0.0
        self.cmd_qd[sl] = 0.0
        self.cmd_kp[sl] = 0.0
        self.cmd_kd[sl] = np.repeat(kd, JOINTS_PER_LEG, axis=1)
        self.cmd_tau[sl] = tau.reshape(k, NUM_JOINTS)

    def _reach_target(self, i: int, leg: int) -> np.ndarray:
        """Where robot i's unloaded stance foot is held: its stance spot, lowered to
        contact_reach below the ground there (a swing that ended above the ground reaches
        down for it), but never below the spot over a void (terrain lower than the spot by
        more than contact_reach_max)."""
        target = self.hold[i, leg].copy()
        ground = self.terrain_height(i, target[0], target[1]) + FOOT_RADIUS
        if target[2] - ground <= self.cfg.contact_reach_max:
            target[2] = ground - self.cfg.contact_reach
        return target

    def _update_unloaded(self, rows: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """Track stance feet without contact (see contact_loss_time); (k,) True where the
        set changed and the MPC must re-plan (contact_loss_replan). Off, nothing is tracked."""
        sl = _sel(rows, self.n)
        cfg = self.cfg
        if cfg.contact_loss_time <= 0.0:
            return np.zeros(rows.size, dtype=bool)  # unloaded stays all False
        swing = self.legs.in_swing[sl]
        no_contact = np.where(contact | swing, 0.0, self.no_contact[sl] + self.dt[sl][:, None])
        self.no_contact[sl] = no_contact
        unloaded = ~swing & (no_contact >= cfg.contact_loss_time - 1e-9)
        loaded = np.count_nonzero(~swing & ~unloaded, axis=1)
        for k in np.flatnonzero(loaded < cfg.min_stance_legs):  # keep the longest-touching
            count = int(loaded[k])
            for leg in np.argsort(no_contact[k], kind='stable'):
                if count >= cfg.min_stance_legs:
                    break
                if unloaded[k, leg]:
                    unloaded[k, leg] = False
                    count += 1
        changed = np.any(unloaded != self.unloaded[sl], axis=1)
        self.unloaded[sl] = unloaded
        return changed & cfg.contact_loss_replan

    def _advance_targets(self, rows: np.ndarray, states: RobotStateBatch,
                         walking: np.ndarray) -> None:
        """Integrate the commanded xy/yaw targets, bounded to lead the body a little."""
        sl = _sel(rows, self.n)
        cfg = self.cfg
        dt = self.dt[sl]
        yaw = self.rpy[sl, 2]
        base = states.base_pos[sl, :2]
        fresh = ~self.p_des_set[sl]
        if fresh.any():
            self.p_des[rows[fresh]] = base[fresh]
            self.yaw_des[rows[fresh]] = yaw[fresh]
            self.p_des_set[rows[fresh]] = True
        u = np.where(walking[:, None], self.u[sl], 0.0)
        yaw_des = self.yaw_des[sl]
        c, s = np.cos(yaw_des), np.sin(yaw_des)
        rz = np.empty((rows.size, 2, 2))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1] = c, -s, s, c
        p_des = self.p_des[sl] + (rz @ u[:, :2, None])[..., 0] * dt[:, None]
        yaw_des = yaw_des + u[:, 2] * dt
        lim = cfg.position_lead_limit
        lead = p_des - base
        over = (np.abs(lead[:, 0]) > lim) | (np.abs(lead[:, 1]) > lim)
        if over.any():
            p_des[over] = base[over] + np.clip(lead[over], -lim, lim)
        dyaw = np.array([math.remainder(d, 2 * math.pi) for d in (yaw_des - yaw).tolist()])
        yaw_des = yaw + np.minimum(np.maximum(dyaw, -cfg.yaw_lead_limit), cfg.yaw_lead_limit)
        # Without footsteps the body must not walk off its support: once no leg has swung
        # for idle_hold_time, the target may lead the centroid of the feet by
        # support_lead_limit only and the MPC's velocity reference is zero (the robot
        # stands) until steps come again. While stepping, the command is tracked as is.
        idle = np.where(self.legs.in_swing[sl].any(axis=1), 0.0, self.idle[sl] + dt)
        self.idle[sl] = idle
        held = idle >= cfg.idle_hold_time
        self.held[sl] = held
        if held.any():
            centroid = self.foot_pos[rows[held], :, :2].mean(axis=1)
            support = p_des[held] - centroid
            dist = np.hypot(support[:, 0], support[:, 1])
            far = dist > cfg.support_lead_limit
            if far.any():
                moved = p_des[held]
                moved[far] = centroid[far] + support[far] * (
                    cfg.support_lead_limit / dist[far])[:, None]
                p_des[held] = moved
        self.p_des[sl] = p_des
        self.yaw_des[sl] = yaw_des

    # ------------------------------------------------------------------ the MPC

    def mpc_problem(self, i: int, states: RobotStateBatch) -> MpcProblem:
        """Robot i's MPC problem at this tick (kinematics, legs and targets current)."""
        return self.mpc_problems(np.array([i]), states)[0]

    def mpc_problems(self, rows: np.ndarray, states: RobotStateBatch) -> list[MpcProblem]:
        """The MPC problems of robots `rows` at this tick, computed over the rows at once
        (row-wise products: a robot's problem does not depend on the others)."""
        cfg = self.cfg
        h, dt = cfg.mpc_horizon, cfg.mpc_dt
        rb = self.rigid_body
        rows = np.asarray(rows, dtype=np.int64)
        m = rows.size
        rot = self.rot[rows]
        rpy = self.rpy[rows]
        com_off = np.einsum('mij,j->mi', rot, rb.com_offset_base)
        com = states.base_pos[rows] + com_off
        legs = self.legs
        in_swing = legs.in_swing[rows]
        remaining = np.where(in_swing, np.maximum(legs.duration[rows] - legs.elapsed[rows], 0.0),
                             0.0)
        step_start = np.arange(h) * dt
        contact = (~in_swing[:, None, :]
                   | (remaining[:, None, :] <= step_start[None, :, None] - 1e-9))
        contact[:, 0] = ~in_swing
        if cfg.contact_loss_replan:
            contact &= ~self.unloaded[rows][:, None, :]  # until they touch again or stepped
        feet = self.foot_pos[rows]
        feet[in_swing] = legs.target[rows][in_swing]
        ground = np.array([self._ground_height(i, self.foot_pos[i][~in_swing[k]])
                           for k, i in enumerate(rows)])
        u = np.where((self.mode[rows] == WALK)[:, None], self.u[rows], 0.0)
        u[self.held[rows], :2] = 0.0  # no footsteps carry the body: hold it over the support
        # Reference: yaw and xy integrate the command from the bounded targets.
        t = (np.arange(h) + 1) * dt
        yaw_ref = self.yaw_des[rows, None] + u[:, 2:3] * t
        c, s = np.cos(yaw_ref), np.sin(yaw_ref)
        vel_ref = np.stack([c * u[:, :1] - s * u[:, 1:2], s * u[:, :1] + c * u[:, 1:2]], axis=2)
        pos_ref = (self.p_des[rows, None] + com_off[:, None, :2]
                   + np.cumsum(vel_ref * dt, axis=1))
        yaw_err = yaw_ref - rpy[:, 2:3]
        x_ref = np.zeros((m, h, NX))
        # math.remainder(e, 2 pi) over the array: e minus the nearest multiple of 2 pi.
        x_ref[..., 2] = rpy[:, 2:3] + (yaw_err - 2 * math.pi * np.round(yaw_err / (2 * math.pi)))
        x_ref[..., 3:5] = pos_ref
        x_ref[..., 5] = (ground + cfg.body_height + rb.com_offset_base[2])[:, None]
        x_ref[..., 8] = u[:, 2:3]
        x_ref[..., 9:11] = vel_ref
        lin_vel = np.einsum('mij,mj->mi', rot, states.base_lin_vel[rows])
        ang_vel = np.einsum('mij,mj->mi', rot, states.base_ang_vel[rows])
        com_traj = com[:, None, :] + step_start[None, :, None] * lin_vel[:, None, :]
        foot_pos = np.repeat(feet[:, None], h, axis=1)
        return [MpcProblem(rpy=rpy[k], com_pos=com[k], ang_vel=ang_vel[k], lin_vel=lin_vel[k],
                           foot_pos=foot_pos[k], contact=contact[k], x_ref=x_ref[k],
                           rot=rot[k], com_traj=com_traj[k]) for k in range(m)]

    def solve_mpc(self, rows: np.ndarray, states: RobotStateBatch) -> list[MpcResult]:
        """Every MPC solve of a tick: the problems of robots `rows`, solved together."""
        if len(rows) == 0:
            return []
        problems = self.mpc_problems(rows, states)
        results = solve_many([self.mpcs[i] for i in rows], problems)
        for i, result in zip(rows, results, strict=True):
            self._take_mpc(i, result)
        return results

    def _take_mpc(self, i: int, result: MpcResult) -> None:
        """Robot i's MPC result becomes its stance forces. Failed solves escalate: hold, then
        damping. A failed solve holds the forces in force while the stance feet are the ones
        they were solved for (else the result's static weight split applies); the first of a
        streak counts a 'hold_mpc' event where the forces were held, a 'static_split_mpc'
        event where the split applies. `mpc_failure_limit` failed solves in a row damp the
        robot (latched)."""
        self.mpc_solves[i] += 1
        self.mpc_solve_ms[i] = result.build_ms + result.solve_ms
        if result.solved:
            self.forces[i] = result.forces[0]
            self.mpc_fail_streak[i] = 0
            return
        stance = result.forces[0][:, 2] > 0.0  # the static split loads the stance feet
        held = self.forces[i]
        kept = bool(np.all(np.isfinite(held)) and np.array_equal(held[:, 2] > 0.0, stance))
        if not kept:
            self.forces[i] = result.forces[0]
        if self.mpc_fail_streak[i] == 0:
            self._count(i, 'hold_mpc' if kept else 'static_split_mpc')
        self.mpc_failures[i] += 1
        self.mpc_fail_streak[i] += 1
        limit = self.cfg.mpc_failure_limit
        if limit and self.mpc_fail_streak[i] >= limit:
            self._enter(i, DAMPING, f'mpc failed {self.mpc_fail_streak[i]} solves in a row '
                        f'({result.status})', 'damp_mpc')

    def set_mpc_deferred(self, deferred: bool) -> None:
        """Defer due MPC solves to the caller (take_mpc_request / apply_mpc_result) instead
        of solving them in step(); the robots' solvers are then the caller's to use."""
        self.mpc_deferred = bool(deferred)
        self.mpc_requests = [None] * self.n

    def take_mpc_request(self, i: int) -> MpcRequest | None:
        """Robot i's newest deferred MPC request (None if none is due); it is handed out
        once."""
        req, self.mpc_requests[i] = self.mpc_requests[i], None
        return req

    def solve_request(self, req: MpcRequest) -> MpcResult:
        """Solve a deferred request with its robot's own solver. It reads and writes nothing
        else of the controller, so it may run in another thread while step() runs."""
        return solve_many([self.mpcs[req.robot]], [req.problem])[0]

    def apply_mpc_result(self, req: MpcRequest, result: MpcResult) -> bool:
        """The finished solve of `req` becomes robot `req.robot`'s stance forces from its
        next step; False (dropped) when the robot was reset, damped or stood up again since
        the request, or is not balancing."""
        i = req.robot
        if req.epoch != self.mpc_epoch[i] or self.mode[i] not in (STAND, WALK):
            return False
        self._take_mpc(i, result)
        return True
