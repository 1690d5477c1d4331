"""The controller core: footstep actions + velocity command + robot state -> joint command.

Call order for one robot (in-process loop or the ROS node), every control tick:

    ctrl = Controller(ControllerConfig())
    ctrl.set_command(u)                 # whenever the velocity command changes
    ctrl.update_heightmap(hm)           # whenever a new HeightMap arrives (25 Hz)
    ok, why = ctrl.submit_action(a)     # whenever the planner decides (25 Hz)
    cmd = ctrl.step(state, state_age)   # every tick; actions submitted before it start here

`state_age` is how old `state` is on the caller's steady clock (s); the in-process loop
passes 0. Modes:

- STANDUP: joint PD targets move smoothly from the pose at entry to the stand pose over
  `standup_duration`; then STAND.
- STAND: MPC balance on four feet at `body_height`, velocity command ignored; after
  `walk_settle_time` the controller enters WALK by itself.
- WALK: footstep actions accepted; the MPC tracks the velocity command.
- DAMPING: no feed-forward, joint damping only. Entered on a stale state (age above
  `stale_timeout`, or `notify_stale()`), a state with NaN/inf, or roll/pitch beyond
  `tilt_limit`. Stale/NaN damping ends with the next fresh finite state (-> STANDUP);
  tilt damping is latched until `reset()` (the robot has fallen).

Stance legs: tau = -J^T f with the MPC's world force (held between solves, Jacobian of the
current tick), plus the stance hold: J^T of a horizontal spring-damper force towards the
foot's touchdown spot. Swing legs: Cartesian PD on the swing trajectory plus the leg's gravity
torque. Every output is clamped to the actuator limits and is never NaN.
"""

from __future__ import annotations

from collections.abc import Callable
import math

from gaitnet_common.constants import (
    FOOT_RADIUS,
    JOINTS_PER_LEG,
    LEG_NAMES,
    NO_ACTION,
    NUM_JOINTS,
    NUM_LEGS,
    STAND_JOINT_POS,
)
from gaitnet_common.types import FootstepAction, HeightMap, JointCommand, RobotState
import numpy as np

from gaitnet_control.config import ControllerConfig, ControllerStatus, Mode
from gaitnet_control.kinematics import Kinematics, lift_keeps_support, yaw_rotation
from gaitnet_control.legs import LegStateMachine
from gaitnet_control.mpc import NX, ConvexMpc, MpcProblem
from gaitnet_control.swing import SwingGains, swing_force, swing_reference


def _state_finite(state: RobotState) -> bool:
    """True when every number in the state is finite (NaN/inf propagate through a sum)."""
    total = 0.0
    for a in (state.base_pos, state.base_quat, state.base_lin_vel, state.base_ang_vel,
              state.gravity_base, state.q, state.qd, state.tau, state.foot_pos_base):
        total += float(np.add.reduce(a, axis=None))
    return math.isfinite(total) and math.isfinite(state.time)


class Controller:
    """One robot's controller. Holds only per-instance state (N robots = N instances)."""

    def __init__(self, cfg: ControllerConfig | None = None) -> None:
        self.cfg = cfg or ControllerConfig()
        self.kin = Kinematics()
        rb = self.kin.rigid_body
        self.mpc = ConvexMpc(self.cfg.mpc_config(), rb.mass, rb.inertia_base)
        if self.cfg.mpc_prepare_solvers:
            self.mpc.prepare()
        self.legs = LegStateMachine(self.cfg.leg_config())
        self.swing_gains = SwingGains(tuple(self.cfg.swing_kp), tuple(self.cfg.swing_kd))
        ctrl_range = np.abs(self.kin.model.actuator_ctrlrange).min(axis=1)
        self.torque_limit = np.minimum(ctrl_range, self.cfg.torque_limit)
        self._stand_q = np.array(STAND_JOINT_POS, dtype=float)
        # The MJCF's passive joint damping, cancelled along the swing (feed-forward).
        self._joint_damping = self.kin.joint_damping * self.cfg.swing_damping_compensation
        self._height_fn: Callable[[float, float], float] | None = None
        self.reset()

    # ------------------------------------------------------------------ inputs

    def reset(self) -> None:
        """Back to STANDUP with all legs in stance (call after the sim resets)."""
        self.mode = Mode.STANDUP
        self.mode_reason = 'reset'
        self._mode_time = 0.0
        self._mode_entry_q: np.ndarray | None = None
        self._tick = 0
        self._mpc_countdown = 0
        self._u = np.zeros(3)
        self._pending: list[FootstepAction] = []
        self.legs.reset()
        self._forces = np.zeros((NUM_LEGS, 3))
        # World spot each stance foot is held to: taken at its first stance tick (touchdown or
        # stand), cleared while it swings.
        self._hold = np.full((NUM_LEGS, 3), np.nan)
        self._no_contact = np.zeros(NUM_LEGS)  # s each foot has read no contact
        self._unloaded = np.zeros(NUM_LEGS, dtype=bool)  # stance feet without contact
        self._p_des: np.ndarray | None = None
        self._held = False
        self._idle = 0.0
        self._yaw_des = 0.0
        self._heightmap: HeightMap | None = None
        self.mpc_solve_ms = 0.0
        self.mpc_solves = 0
        self.mpc_failures = 0
        self.input_rejects = 0

    def set_command(self, u: np.ndarray) -> bool:
        """Velocity command [vx, vy, wz] in the yaw-aligned base frame; False if rejected."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            self.input_rejects += 1
            return False
        self._u = u.copy()
        return True

    def set_height_function(self, fn: Callable[[float, float], float] | None) -> None:
        """Terrain height at world (x, y) for swing targets; overrides the height map."""
        self._height_fn = fn

    def update_heightmap(self, hm: HeightMap) -> bool:
        """Latest per-leg terrain patches for swing target heights; False if rejected."""
        if not (np.all(np.isfinite(hm.centers)) and math.isfinite(hm.yaw)
                and math.isfinite(hm.resolution) and hm.resolution > 0):
            self.input_rejects += 1
            return False
        self._heightmap = hm
        return True

    def submit_action(self, action: FootstepAction) -> tuple[bool, str]:
        """Validate a footstep action; a valid one starts at the next step()."""
        if action.leg == NO_ACTION and not isinstance(action.leg, bool):
            return True, 'no action'
        pending = tuple(a.leg for a in self._pending)
        reason = self.legs.check(action, self.mode is Mode.WALK, pending)
        if reason is None:
            reason = self._support_after_lift(action.leg, pending)
        self.legs.record(reason)
        if reason is not None:
            return False, reason
        self._pending.append(action)
        return True, 'accepted'

    def _support_after_lift(self, leg: int, pending: tuple[int, ...]) -> str | None:
        """With the contact-loss rule on, lifting a loaded foot must leave three loaded
        (stance and in contact) feet, or two on a diagonal; None if it does (or the foot is
        unloaded: re-stepping it takes no support away), else the reason."""
        if self.cfg.contact_loss_time <= 0.0 or self._unloaded[leg]:
            return None
        loaded = ~self.legs.in_swing() & ~self._unloaded
        loaded[list(pending)] = False
        if lift_keeps_support(leg, loaded):
            return None
        loaded[leg] = False
        feet = np.flatnonzero(loaded).tolist()
        unloaded = [LEG_NAMES[i] for i in np.flatnonzero(self._unloaded)]
        return (f'lifting {LEG_NAMES[leg]} would leave only '
                f'{", ".join(LEG_NAMES[i] for i in feet) or "no foot"} loaded '
                f'(unloaded: {", ".join(unloaded) or "none"})')

    def notify_stale(self, age: float = math.inf) -> JointCommand:
        """Tell the controller no fresh state arrived; returns the damping command."""
        self._enter(Mode.DAMPING, f'state stale ({age:.3f} s)')
        return self._damping()

    # ------------------------------------------------------------------ outputs

    def status(self) -> ControllerStatus:
        errors = self.legs.landing_errors()
        in_swing = self.legs.in_swing()
        phase = np.array([0.0 if s is None else s.phase for s in self.legs.swings])
        return ControllerStatus(
            tick=self._tick, mode=self.mode.value, mode_reason=self.mode_reason,
            in_swing=in_swing, swing_remaining=self.legs.remaining(), swing_phase=phase,
            mpc_solve_ms=self.mpc_solve_ms, mpc_solves=self.mpc_solves,
            mpc_failures=self.mpc_failures, accepted=self.legs.accepted,
            rejected=self.legs.rejected, last_reject_reason=self.legs.last_reject_reason,
            touchdowns=len(errors),
            landing_error_median=float(np.median(errors)) if errors.size else math.nan,
            landing_error_p99=float(np.percentile(errors, 99)) if errors.size else math.nan,
            stance_forces=self._forces.copy())

    # ------------------------------------------------------------------ the tick

    def step(self, state: RobotState, state_age: float = 0.0) -> JointCommand:
        """One control tick: the joint command to apply until the next tick."""
        self._tick += 1
        if not _state_finite(state) or not math.isfinite(state_age):
            self.input_rejects += 1
            self._enter(Mode.DAMPING, 'state contains NaN or inf')
            return self._damping()
        if state_age > self.cfg.stale_timeout:
            self._enter(Mode.DAMPING, f'state stale ({state_age:.3f} s)')
            return self._damping()
        if self.mode is Mode.DAMPING:
            if self.mode_reason.startswith('tilt'):
                return self._damping()
            self._enter(Mode.STANDUP, 'state resumed')
        kin = self.kin
        kin.update(state.base_pos, state.base_quat, state.q, state.base_lin_vel,
                   state.base_ang_vel, state.qd)
        roll, pitch = kin.rpy[0], kin.rpy[1]
        if max(abs(roll), abs(pitch)) > self.cfg.tilt_limit:
            self._enter(Mode.DAMPING, f'tilt roll {roll:.2f} pitch {pitch:.2f} rad')
            return self._damping()
        self._mode_time += self.cfg.control_dt
        if self.mode is Mode.STANDUP:
            cmd = self._standup(state)
        else:
            if self.mode is Mode.STAND and self._mode_time >= self.cfg.walk_settle_time:
                self._enter(Mode.WALK, 'stand settled')
            cmd = self._balance(state)
        cmd.tau = np.clip(cmd.tau, -self.torque_limit, self.torque_limit)
        if not math.isfinite(float(cmd.tau.sum() + cmd.q.sum() + cmd.qd.sum())):
            self._enter(Mode.DAMPING, 'non-finite command')
            return self._damping()
        return cmd

    def _enter(self, mode: Mode, reason: str) -> None:
        if mode is self.mode and reason.split(' ')[0] == self.mode_reason.split(' ')[0]:
            return
        if self.mode is Mode.DAMPING and self.mode_reason.startswith('tilt') \
                and mode is Mode.DAMPING:
            return
        self.mode = mode
        self.mode_reason = reason
        self._mode_time = 0.0
        self._mode_entry_q = None
        if mode in (Mode.DAMPING, Mode.STANDUP):
            self._pending.clear()
            self.legs.reset()
            self._hold[:] = np.nan
            self._no_contact[:] = 0.0
            self._unloaded[:] = False
            self._p_des = None
        if mode is Mode.STAND:
            self._mpc_countdown = 0

    def _damping(self) -> JointCommand:
        self._forces[:] = 0.0
        return JointCommand.damping(self.cfg.damping_kd)

    def _standup(self, state: RobotState) -> JointCommand:
        cfg = self.cfg
        if self._mode_entry_q is None:
            self._mode_entry_q = state.q.copy()
        s = min(self._mode_time / cfg.standup_duration, 1.0)
        blend = s * s * (3.0 - 2.0 * s)
        cmd = JointCommand()
        cmd.q[:] = self._mode_entry_q + (self._stand_q - self._mode_entry_q) * blend
        cmd.kp[:] = cfg.standup_kp
        cmd.kd[:] = cfg.standup_kd
        cmd.tau[:] = 0.0
        if s >= 1.0:
            self._enter(Mode.STAND, 'stand-up done')
        return cmd

    # ------------------------------------------------------------------ stance + swing

    def _start_pending(self, state: RobotState) -> bool:
        started = False
        kin = self.kin
        yaw = kin.rpy[2]
        rz = yaw_rotation(yaw)
        for action in self._pending:
            if self.legs.check(action, True) is not None:
                continue
            nominal = kin.nominal_foot_world(action.leg, state.base_pos, yaw)
            target = np.zeros(3)
            target[:2] = nominal + rz[:2, :2] @ np.array([action.dx, action.dy])
            target[2] = self.terrain_height(target[0], target[1]) + FOOT_RADIUS
            self.legs.start(action.leg, action.duration, kin.foot_pos[action.leg], target)
            started = True
        self._pending.clear()
        return started

    def terrain_height(self, x: float, y: float) -> float:
        """Terrain height at world (x, y): height function, else height map, else default."""
        if self._height_fn is not None:
            return float(self._height_fn(x, y))
        hm = self._heightmap
        if hm is not None:
            c, s = math.cos(hm.yaw), math.sin(hm.yaw)
            rows, cols = hm.heights.shape[1:]
            for leg in range(hm.heights.shape[0]):
                dx, dy = x - hm.centers[leg, 0], y - hm.centers[leg, 1]
                r = round((c * dx + s * dy) / hm.resolution + (rows - 1) / 2)
                k = round((-s * dx + c * dy) / hm.resolution + (cols - 1) / 2)
                if 0 <= r < rows and 0 <= k < cols:
                    h = float(hm.heights[leg, r, k])
                    if math.isfinite(h):
                        return h
        return self.cfg.default_ground_height

    def _ground_height(self, stance_feet: np.ndarray) -> float:
        """Mean terrain height under the stance feet (from the feet if no terrain is known)."""
        if self._height_fn is not None or self._heightmap is not None:
            return float(np.mean([self.terrain_height(x, y) for x, y in stance_feet[:, :2]]))
        return float(np.mean(stance_feet[:, 2])) - FOOT_RADIUS + self.cfg.contact_sink

    def _balance(self, state: RobotState) -> JointCommand:
        cfg, kin = self.cfg, self.kin
        walking = self.mode is Mode.WALK
        schedule_changed = walking and self._pending and self._start_pending(state)
        contact = np.asarray(state.foot_contact, dtype=bool)
        ended = self.legs.advance(cfg.control_dt, contact, kin.foot_pos, state.time)
        unloaded_changed = self._update_unloaded(contact)
        schedule_changed = bool(schedule_changed or ended or unloaded_changed)
        self._advance_targets(state, walking)
        self._mpc_countdown -= 1
        if self._mpc_countdown <= 0 or schedule_changed:
            self._solve_mpc(state)
            self._mpc_countdown = cfg.mpc_period_ticks
        cmd = JointCommand()
        tau = np.zeros(NUM_JOINTS)
        for leg in range(NUM_LEGS):
            sl = slice(JOINTS_PER_LEG * leg, JOINTS_PER_LEG * (leg + 1))
            jac = kin.leg_jac[leg]
            swing = self.legs.swings[leg]
            if swing is None:
                if not np.isfinite(self._hold[leg, 0]):
                    self._hold[leg] = kin.foot_pos[leg]
                if self._unloaded[leg] and cfg.contact_loss_replan:  # to its spot, down
                    force = swing_force(self.swing_gains, self._reach_target(leg), np.zeros(3),
                                        kin.foot_pos[leg], kin.foot_vel[leg])
                    tau[sl] = jac.T @ force + kin.leg_gravity[leg]
                    continue
                tau[sl] = -jac.T @ self._forces[leg]
                cmd.kd[sl] = cfg.stance_joint_kd
                if cfg.stance_hold_kp > 0.0 or cfg.stance_hold_kd > 0.0:
                    pull = np.zeros(3)
                    pull[:2] = (cfg.stance_hold_kp * (self._hold[leg, :2] - kin.foot_pos[leg, :2])
                                - cfg.stance_hold_kd * kin.foot_vel[leg, :2])
                    tau[sl] += jac.T @ pull
            else:
                self._hold[leg] = np.nan
                pos, vel, _ = swing_reference(swing.start_pos, swing.target, cfg.swing_height,
                                              swing.phase, swing.duration)
                force = swing_force(self.swing_gains, pos, vel, kin.foot_pos[leg],
                                    kin.foot_vel[leg])
                # Joint velocity that realises the desired foot velocity, given the part of
                # the foot's velocity that comes from the moving base.
                from_base = kin.foot_vel[leg] - jac @ state.qd[sl]
                qd_des = np.linalg.solve(jac.T @ jac + 1e-4 * np.eye(3),
                                         jac.T @ (vel - from_base))
                tau[sl] = (jac.T @ force + kin.leg_gravity[leg]
                           + self._joint_damping[sl] * qd_des)
        cmd.tau = tau
        return cmd

    def _reach_target(self, leg: int) -> np.ndarray:
        """Where an unloaded stance foot is held: its stance spot, lowered to contact_reach
        below the ground there (a swing that ended above the ground reaches down for it),
        but never below the spot over a void (terrain lower than the spot by more than
        contact_reach_max)."""
        target = self._hold[leg].copy()
        ground = self.terrain_height(target[0], target[1]) + FOOT_RADIUS
        if target[2] - ground <= self.cfg.contact_reach_max:
            target[2] = ground - self.cfg.contact_reach
        return target

    def _update_unloaded(self, contact: np.ndarray) -> bool:
        """Track stance feet without contact (see contact_loss_time); True if the set changed
        and the MPC must re-plan (contact_loss_replan). Off, nothing is tracked."""
        cfg = self.cfg
        if cfg.contact_loss_time <= 0.0:
            return False  # _unloaded stays all False (every tick of the default config)
        in_swing = self.legs.in_swing()
        self._no_contact = np.where(contact | in_swing, 0.0, self._no_contact + cfg.control_dt)
        unloaded = ~in_swing & (self._no_contact >= cfg.contact_loss_time - 1e-9)
        loaded = int(np.count_nonzero(~in_swing & ~unloaded))
        if loaded < cfg.min_stance_legs:  # keep the longest-touching feet in the MPC
            for leg in np.argsort(self._no_contact, kind='stable'):
                if loaded >= cfg.min_stance_legs:
                    break
                if unloaded[leg]:
                    unloaded[leg] = False
                    loaded += 1
        changed = bool(np.any(unloaded != self._unloaded))
        self._unloaded = unloaded
        return changed and cfg.contact_loss_replan

    def _advance_targets(self, state: RobotState, walking: bool) -> None:
        """Integrate the commanded xy/yaw targets, bounded to lead the body a little."""
        cfg = self.cfg
        yaw = self.kin.rpy[2]
        if self._p_des is None:
            self._p_des = state.base_pos[:2].copy()
            self._yaw_des = yaw
        u = self._u if walking else np.zeros(3)
        rz = yaw_rotation(self._yaw_des)[:2, :2]
        self._p_des = self._p_des + rz @ u[:2] * cfg.control_dt
        self._yaw_des += u[2] * cfg.control_dt
        lim = cfg.position_lead_limit
        lead = self._p_des - state.base_pos[:2]
        if abs(lead[0]) > lim or abs(lead[1]) > lim:
            self._p_des = state.base_pos[:2] + np.clip(lead, -lim, lim)
        dyaw = math.remainder(self._yaw_des - yaw, 2 * math.pi)
        self._yaw_des = yaw + min(max(dyaw, -cfg.yaw_lead_limit), cfg.yaw_lead_limit)
        # Without footsteps the body must not walk off its support: once no leg has swung
        # for idle_hold_time, the target may lead the centroid of the feet by
        # support_lead_limit only and the MPC's velocity reference is zero (the robot
        # stands) until steps come again. While stepping, the command is tracked as is.
        if self.legs.in_swing().any():
            self._idle = 0.0
        else:
            self._idle += cfg.control_dt
        self._held = False
        if self._idle >= cfg.idle_hold_time:
            centroid = self.kin.foot_pos[:, :2].mean(axis=0)
            support = self._p_des - centroid
            dist = float(np.hypot(*support))
            self._held = True
            if dist > cfg.support_lead_limit:
                self._p_des = centroid + support * (cfg.support_lead_limit / dist)

    def _solve_mpc(self, state: RobotState) -> None:
        cfg, kin = self.cfg, self.kin
        h, dt = cfg.mpc_horizon, cfg.mpc_dt
        rb = kin.rigid_body
        rot = kin.rot
        com = state.base_pos + rot @ rb.com_offset_base
        in_swing = self.legs.in_swing()
        remaining = self.legs.remaining()
        step_start = np.arange(h) * dt
        contact = ~in_swing[None, :] | (remaining[None, :] <= step_start[:, None] - 1e-9)
        contact[0] = ~in_swing
        if cfg.contact_loss_replan:
            contact[:, self._unloaded] = False  # until they touch again or are stepped
        feet = kin.foot_pos.copy()
        for leg, swing in enumerate(self.legs.swings):
            if swing is not None:
                feet[leg] = swing.target
        ground = self._ground_height(kin.foot_pos[~in_swing])
        u = self._u.copy() if self.mode is Mode.WALK else np.zeros(3)
        if self._held:
            u[:2] = 0.0  # no footsteps carry the body forward: hold it over the support
        # Reference: yaw and xy integrate the command from the bounded targets.
        t = (np.arange(h) + 1) * dt
        yaw_ref = self._yaw_des + u[2] * t
        c, s = np.cos(yaw_ref), np.sin(yaw_ref)
        vel_ref = np.stack([c * u[0] - s * u[1], s * u[0] + c * u[1]], axis=1)
        com_xy_off = (rot @ rb.com_offset_base)[:2]
        pos_ref = self._p_des + com_xy_off + np.cumsum(vel_ref * dt, axis=0)
        x_ref = np.zeros((h, NX))
        x_ref[:, 2] = kin.rpy[2] + np.array([math.remainder(y - kin.rpy[2], 2 * math.pi)
                                             for y in yaw_ref])
        x_ref[:, 3:5] = pos_ref
        x_ref[:, 5] = ground + cfg.body_height + rb.com_offset_base[2]
        x_ref[:, 8] = u[2]
        x_ref[:, 9:11] = vel_ref
        lin_vel = rot @ state.base_lin_vel
        com_traj = com + np.outer(step_start, lin_vel)
        problem = MpcProblem(rpy=kin.rpy.copy(), com_pos=com, ang_vel=rot @ state.base_ang_vel,
                             lin_vel=lin_vel, foot_pos=np.repeat(feet[None], h, axis=0),
                             contact=contact, x_ref=x_ref, rot=rot, com_traj=com_traj)
        result = self.mpc.solve(problem)
        self.mpc_solves += 1
        self.mpc_failures += 0 if result.solved else 1
        self.mpc_solve_ms = result.build_ms + result.solve_ms
        self._forces = result.forces[0].copy()
