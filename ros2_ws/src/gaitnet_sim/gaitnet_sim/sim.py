"""The Go1 simulator core: one robot on one terrain, stepped one physics tick at a time.

`Go1Sim` is the single simulator interface of the project: the sim node wraps it for ROS and
the training code runs it in-process (`SimBatch` holds N of them). It applies joint commands,
reads out the robot state, scans the terrain and evaluates terminations; rewards and
commands live with the task code, not here.

Stepping uses mj_step2 then mj_step1, so after `reset()` or `step()` every derived quantity
(kinematics, contacts) matches the current qpos/qvel: `state()` needs no extra mj_forward.
Code that writes `data.qpos`/`data.qvel` directly must call `forward()` afterwards.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import copy
from dataclasses import dataclass, field, fields, is_dataclass, replace
import math
from typing import NamedTuple

from gaitnet_common.constants import NUM_JOINTS, NUM_LEGS, STAND_JOINT_POS
from gaitnet_common.geometry import yaw_of
from gaitnet_common.params import check_ranges, param
from gaitnet_common.types import (
    HeightMap,
    JointCommand,
    JointCommandBatch,
    RobotState,
    RobotStateBatch,
)
import mujoco
import numpy as np

from gaitnet_sim import terminations
from gaitnet_sim.heightmap import HeightmapConfig, HeightScanner
from gaitnet_sim.robot import (
    STIFF_FOOT_SOLIMP,
    ModelIndex,
    build_model,
    standing_base_height,
)
from gaitnet_sim.terminations import Termination, TerminationConfig
from gaitnet_sim.terrain import Terrain, TerrainConfig


@dataclass
class SimConfig:
    """Simulator settings; the defaults are the project's (the thesis used Isaac Lab)."""

    physics_dt: float = param(
        0.001,
        'Physics step, s (1 kHz, the joint PD rate of this project).',
        lo=0.0, hi=0.01, lo_open=True)
    episode_duration: float = param(
        20.0,
        'time_out after this many seconds, s (thesis: 20 s episodes and trials).',
        lo=0.0, lo_open=True, constraint='a whole number of physics_dt steps')
    default_kd: float = param(
        1.0,
        'Joint damping applied before the first valid command, N*m*s/rad (kp = 0, no '
        'feed-forward: the robot sinks slowly to the ground instead of jumping).', lo=0.0)
    command_timeout: float = param(
        0.05,
        "Command timeout, s of sim time (the controller's stale-state timeout): when no new valid"
        ' command has arrived for this long (`step()` called with None or invalid commands only),'
        ' the sim drops the held command and applies joint damping (kp = 0, kd = default_kd, no '
        'feed-forward) until the next valid command. It counts the event (`command_timeouts`). 0 '
        '= hold forever.', lo=0.0)
    init_joint_pos: tuple[float, ...] = param(
        STAND_JOINT_POS,
        "Joint positions at reset, rad (the MJCF 'home' keyframe stand).",
        lo=-math.pi, hi=math.pi, constraint=f'{NUM_JOINTS} entries')
    spawn_clearance: float = param(
        0.002,
        'Gap between the lowest foot and the platform at reset, m.', lo=0.0)
    init_yaw_range: float = param(
        0.0,
        'Reset yaw drawn uniformly in +-this, rad, from the terrain seed (0: face +x).', lo=0.0)
    init_xy_range: float = param(
        0.0,
        "Reset base x and y each drawn uniformly in +-this around the terrain's spawn pose, m, "
        "from the terrain seed (the thesis code's reset: 0.1).", lo=0.0, hi=0.5)
    init_joint_scale: tuple[float, ...] = param(
        (1.0, 1.0),
        'Reset joint positions: init_joint_pos, each joint times a factor drawn uniformly in '
        "[lo, hi] from the terrain seed (the thesis code's reset, Isaac Lab's "
        'reset_joints_by_scale: 0.45-0.55); the base starts just above the platform either way.',
        lo=0.0, hi=2.0, constraint='2 entries, lo <= hi')
    visual_meshes: bool = param(
        False,
        "Keep the Go1's visual meshes in `model` (for viewers). Physics is the same; a model "
        'build (each new terrain) takes ~100 ms with them instead of ~1 ms.')
    foot_solimp: tuple[float, ...] = param(
        STIFF_FOOT_SOLIMP,
        'Foot contact impedance (MuJoCo solimp: dmin, dmax, width, midpoint, power). Default: '
        'robot.STIFF_FOOT_SOLIMP (0.9, 0.95, 0.001, 0.5, 2), ~1 mm sink, like PhysX in the '
        "thesis. The MJCF's own soft feet (robot.MJCF_FOOT_SOLIMP) sink ~2 cm under the standing "
        'load, and a foot pressed deeper than its radius at a seam between two terrain boxes also'
        ' touches their side faces and gets trapped (seen as rare 8-22 cm landing errors on void '
        'strips).', lo=0.0, constraint='5 entries')
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    """The terrain of the first episode."""
    heightmap: HeightmapConfig = field(default_factory=HeightmapConfig)
    """Layout of the per-leg height scans."""
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    """Termination thresholds."""

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        check_ranges(self)
        lo_hi = self.init_joint_scale
        if len(lo_hi) != 2 or not lo_hi[0] <= lo_hi[1]:
            raise ValueError(f'init_joint_scale must be (lo, hi) with lo <= hi, got {lo_hi}')
        ticks = self.episode_duration / self.physics_dt
        if abs(ticks - round(ticks)) > 1e-6:
            raise ValueError('episode_duration must be a whole number of physics_dt steps')
        if len(self.init_joint_pos) != NUM_JOINTS:
            raise ValueError(f'init_joint_pos needs {NUM_JOINTS} values')
        if len(self.foot_solimp) != 5:
            raise ValueError('foot_solimp needs 5 values (dmin, dmax, width, midpoint, power)')
        self.terrain.validate()
        self.heightmap.validate()
        self.termination.validate()

    @property
    def episode_ticks(self) -> int:
        return int(round(self.episode_duration / self.physics_dt))


def config_to_params(cfg: object, prefix: str = '') -> dict[str, object]:
    """Flatten a (nested) dataclass config to ROS-style parameters: 'terrain.kind' -> value.

    Tuples become lists (ROS array parameters). config/sim.yaml holds exactly these keys.
    """
    out: dict[str, object] = {}
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if is_dataclass(value):
            out.update(config_to_params(value, f'{prefix}{f.name}.'))
        else:
            out[f'{prefix}{f.name}'] = list(value) if isinstance(value, tuple) else value
    return out


def config_from_params(params: Mapping[str, object], base: SimConfig | None = None
                       ) -> SimConfig:
    """A SimConfig from flattened parameters (as config_to_params writes), over `base`.

    Ints are accepted for float fields and lists for tuple fields; an unknown key or a value
    of the wrong type is a ValueError naming the key.
    """
    cfg = copy.deepcopy(base) if base is not None else SimConfig()
    for key, value in params.items():
        *path, name = key.split('.')
        owner = cfg
        for part in path:
            owner = getattr(owner, part, None)
            if not is_dataclass(owner):
                raise ValueError(f'unknown sim parameter {key!r}')
        if name not in {f.name for f in fields(owner)}:
            raise ValueError(f'unknown sim parameter {key!r}')
        current = getattr(owner, name)
        if is_dataclass(current):
            raise ValueError(f'sim parameter {key!r} is a group; set its fields')
        if isinstance(current, bool):
            ok = isinstance(value, bool)
        elif isinstance(current, float):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            value = float(value) if ok else value
        elif isinstance(current, tuple):
            ok = isinstance(value, (list, tuple))
            value = tuple(value) if ok else value
        else:
            ok = isinstance(value, type(current)) and not isinstance(value, bool)
        if not ok:
            raise ValueError(f'sim parameter {key!r} = {value!r} should be like {current!r}')
        setattr(owner, name, value)
    cfg.validate()
    return cfg


_BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


def _slice_if_contiguous(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (cheaper to read and write), else the index array."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0] + idx.size))
    return idx


_SNAPSHOT_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)


def usable(total: float | np.ndarray, min_gain: float | np.ndarray) -> bool | np.ndarray:
    """Whether a command can be applied: the sum of its fields is finite (a sum is finite
    only if every term is) and no gain is negative. Elementwise over a batch."""
    return np.isfinite(total) & (np.asarray(min_gain) >= 0.0)


def pd_offset(q_ref: np.ndarray, qd_ref: np.ndarray, kp: np.ndarray, kd: np.ndarray,
              tau_ff: np.ndarray) -> np.ndarray:
    """The constant part of the PD law for a command: kp q* + kd qd* + tau_ff."""
    return kp * q_ref + kd * qd_ref + tau_ff


def pd_torque(offset: np.ndarray, kp: np.ndarray, kd: np.ndarray, q: np.ndarray,
              qd: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The joint PD law: tau = offset - kp q - kd qd, clamped to [low, high] (the actuator
    ctrlrange); offset = kp q* + kd qd* + tau_ff (see Go1Sim._set_command). Any leading
    batch shape (one robot (12,), N robots (N, 12))."""
    tau = offset - kp * q
    tau -= kd * qd
    np.maximum(tau, low, out=tau)
    np.minimum(tau, high, out=tau)
    return tau


@dataclass
class SimSnapshot:
    """Everything needed to continue an episode exactly from a tick (same terrain/model)."""

    physics: np.ndarray  # mj_getState(mjSTATE_INTEGRATION): time, qpos, qvel, warm start, ...
    tick: int
    command: np.ndarray  # (3, 12) active command as kp, kd, offset (see Go1Sim._set_command)
    tau: np.ndarray  # (12,) torque applied in the last step, N*m
    has_command: bool
    command_tick: int = 0  # tick the active command was accepted (command timeout)
    command_timed_out: bool = False


class Go1Sim:
    """One Go1 in one MuJoCo world. Public: model, data, terrain, tick, time."""

    def __init__(self, cfg: SimConfig | None = None) -> None:
        cfg = copy.deepcopy(cfg) if cfg is not None else SimConfig()
        cfg.validate()
        self.cfg = cfg
        self.terrain_cfg: TerrainConfig | None = None
        self.rejected_commands = 0  # invalid commands received since construction
        self.last_rejection: str | None = None  # why the last invalid command was rejected
        self.command_timeouts = 0  # times the held command timed out (since construction)
        self.stale_commands = 0  # valid commands that arrived older than the timeout
        self._timeout_ticks = (int(math.ceil(cfg.command_timeout / cfg.physics_dt - 1e-9))
                               if cfg.command_timeout > 0 else 0)
        self.builds = 0  # models compiled so far (one per terrain change)
        self._build(replace(cfg.terrain))
        self.reset()

    # Model --------------------------------------------------------------------------------

    def _build(self, terrain_cfg: TerrainConfig) -> None:
        self.terrain = Terrain(terrain_cfg)
        self.model = build_model(self.terrain, self.cfg.physics_dt, self.cfg.visual_meshes,
                                 self.cfg.foot_solimp)
        self.data = mujoco.MjData(self.model)
        self.index = ModelIndex.of(self.model)
        self.scanner = HeightScanner(self.cfg.heightmap, self.terrain)
        init_q = np.array(self.cfg.init_joint_pos, dtype=np.float64)
        self._spawn_z = (standing_base_height(self.model, self.index, init_q)
                         + self.cfg.spawn_clearance)
        ix = self.index
        self._qj = _slice_if_contiguous(ix.qpos_joints)
        self._vj = _slice_if_contiguous(ix.qvel_joints)
        self._act = _slice_if_contiguous(ix.actuators)
        self._b = ix.qpos_base
        self._vb = ix.qvel_base
        self.terrain_cfg = terrain_cfg
        self.builds += 1

    @property
    def time(self) -> float:
        """Sim time since reset, s."""
        return float(self.data.time)

    # Episode ------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, terrain: TerrainConfig | None = None,
              level: int | None = None) -> RobotState:
        """Start an episode: robot standing on the spawn platform, damping command.

        terrain replaces the terrain config; seed sets its hole layout; level its curriculum
        level. The model is rebuilt only when the resulting terrain config changes.
        """
        # A private copy: later changes to the caller's config must not alias ours.
        terrain_cfg = replace(terrain if terrain is not None else self.terrain_cfg)
        if seed is not None:
            terrain_cfg = replace(terrain_cfg, seed=int(seed))
        if level is not None:
            terrain_cfg = replace(terrain_cfg, level=int(level))
        if terrain_cfg != self.terrain_cfg:
            terrain_cfg.validate()
            self._build(terrain_cfg)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        spawn = self.terrain.spawn_pose()
        yaw = spawn.yaw
        if self.cfg.init_yaw_range > 0.0:
            rng = np.random.default_rng([terrain_cfg.seed, 1])
            yaw += rng.uniform(-self.cfg.init_yaw_range, self.cfg.init_yaw_range)
        x, y, z = spawn.x, spawn.y, self._spawn_z
        if self.cfg.init_xy_range > 0.0:
            r = self.cfg.init_xy_range
            x, y = np.array([x, y]) + np.random.default_rng([terrain_cfg.seed, 2]).uniform(
                -r, r, 2)
        q = np.array(self.cfg.init_joint_pos, dtype=np.float64)
        if tuple(self.cfg.init_joint_scale) != (1.0, 1.0):
            q *= np.random.default_rng([terrain_cfg.seed, 3]).uniform(
                *self.cfg.init_joint_scale, NUM_JOINTS)
            z = standing_base_height(self.model, self.index, q) + self.cfg.spawn_clearance
        d.qpos[:] = self.index.home_qpos
        b = self._b
        d.qpos[b:b + 3] = (x, y, z)
        d.qpos[b + 3:b + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        d.qpos[self._qj] = q
        self.tick = 0
        self._set_command(self._pack(JointCommand.damping(self.cfg.default_kd)))
        self._tau = np.zeros(NUM_JOINTS)  # applied torque of the last step, N*m
        self.has_command = False
        self.command_timed_out = False
        self._command_tick = 0
        self.forward()
        return self.state()

    def snapshot(self) -> SimSnapshot:
        """The full simulation state now; `restore` continues bit-identically from it."""
        physics = np.empty(mujoco.mj_stateSize(self.model, _SNAPSHOT_STATE))
        mujoco.mj_getState(self.model, self.data, physics, _SNAPSHOT_STATE)
        return SimSnapshot(physics, self.tick, np.stack((self._kp, self._kd, self._offset)),
                           self._tau.copy(), self.has_command, self._command_tick,
                           self.command_timed_out)

    def restore(self, snap: SimSnapshot) -> None:
        """Go back to a snapshot taken on this terrain (for tree search over futures)."""
        mujoco.mj_setState(self.model, self.data, snap.physics, _SNAPSHOT_STATE)
        self.forward()
        self.tick = snap.tick
        self._kp, self._kd, self._offset = (row.copy() for row in snap.command)
        self._tau = snap.tau.copy()
        self.has_command = snap.has_command
        self._command_tick = snap.command_tick
        self.command_timed_out = snap.command_timed_out

    def forward(self) -> None:
        """Recompute kinematics and contacts after a direct write to data.qpos/qvel."""
        mujoco.mj_step1(self.model, self.data)

    # Commands -----------------------------------------------------------------------------

    @staticmethod
    def _pack(cmd: JointCommand) -> np.ndarray:
        return np.array((cmd.q, cmd.qd, cmd.kp, cmd.kd, cmd.tau), dtype=np.float64)

    def _accept(self, cmd: JointCommand, age: int = 0) -> bool:
        """Take `cmd` as the active command; False (and the reason kept) if it is unusable.

        age: ticks since the state `cmd` answers; its timeout counts from that state."""
        try:
            packed = self._pack(cmd)
        except (TypeError, ValueError):
            packed = None
        if packed is None or packed.shape != (5, NUM_JOINTS):
            reason = cmd.validate() or 'malformed command'
        elif not usable(packed.sum(), packed[2:4].min()):
            reason = ('command contains NaN or inf' if not math.isfinite(packed.sum())
                      else 'negative gain')
        elif age < 0 or (self._timeout_ticks and age >= self._timeout_ticks):
            # valid, but it answers a state older than the timeout, or one this episode has
            # not reached (a command from before a reset)
            self.stale_commands += 1
            return False
        else:
            q_ref, qd_ref, kp, kd, tau_ff = packed
            self._take(kp, kd, pd_offset(q_ref, qd_ref, kp, kd, tau_ff), age)
            return True
        self.rejected_commands += 1
        self.last_rejection = reason
        return False

    def _take(self, kp: np.ndarray, kd: np.ndarray, offset: np.ndarray, age: int = 0) -> None:
        """A valid command takes effect (from _accept, or SimBatch.step for its rows)."""
        self._kp, self._kd, self._offset = kp, kd, offset
        self.has_command = True
        self.command_timed_out = False
        self._command_tick = self.tick - max(int(age), 0)

    def _set_command(self, packed: np.ndarray) -> None:
        """Precompute the constant part of the PD law: tau = offset - kp q - kd qd."""
        q_ref, qd_ref, kp, kd, tau_ff = packed
        self._kp = kp
        self._kd = kd
        self._offset = pd_offset(q_ref, qd_ref, kp, kd, tau_ff)

    def step(self, cmd: JointCommand | None = None, age: int = 0) -> None:
        """Advance one physics tick under `cmd`.

        tau = kp (q* - q) + kd (qd* - qd) + tau_ff, clamped to the actuator ctrlrange.
        None or an invalid command (wrong length, NaN/inf, negative gain) keeps the last
        valid command; before the first valid command the robot gets joint damping only.
        A held command expires `command_timeout` after the state it answers (`age` ticks
        before this one; 0 in-process): the step that would apply it for longer applies
        joint damping instead (`command_timed_out`, `command_timeouts`).
        """
        if cmd is None or not self._accept(cmd, age):
            self._check_timeout()
        d = self.data
        tau = self._tau = pd_torque(self._offset, self._kp, self._kd, d.qpos[self._qj],
                                    d.qvel[self._vj], self.index.ctrl_low, self.index.ctrl_high)
        d.ctrl[self._act] = tau
        mujoco.mj_step2(self.model, d)
        mujoco.mj_step1(self.model, d)
        self.tick += 1

    @property
    def command_tick(self) -> int:
        """The tick of the state the active valid command answers (its timeout starts there;
        the tick that accepted it in-process, age 0; 0 before any)."""
        return self._command_tick

    def _check_timeout(self) -> None:
        """Replace a held command older than the timeout by joint damping (once per event)."""
        if (self._timeout_ticks and self.has_command and not self.command_timed_out
                and self.tick - self._command_tick >= self._timeout_ticks):
            self._set_command(self._pack(JointCommand.damping(self.cfg.default_kd)))
            self.command_timed_out = True
            self.command_timeouts += 1

    # Readout ------------------------------------------------------------------------------

    def foot_contacts(self) -> np.ndarray:
        """(4,) bool: a MuJoCo contact (within the 1 mm geom margin) foot vs terrain."""
        return self.data.sensordata[self.index.contact_adr] > 0.0

    def state(self) -> RobotState:
        """Ground-truth state at the current tick (world pose, base-frame velocities)."""
        d, ix, b, vb = self.data, self.index, self._b, self._vb
        qpos = d.qpos.copy()
        qvel = d.qvel.copy()
        sensors = d.sensordata
        return RobotState(
            tick=self.tick,
            time=float(d.time),
            base_pos=qpos[b:b + 3],
            base_quat=qpos[b + 3:b + 7],
            base_lin_vel=sensors[ix.lin_vel_adr].copy(),
            base_ang_vel=qvel[vb + 3:vb + 6],  # free joint: angular velocity in base frame
            gravity_base=-d.xmat[ix.base_body][6:9],  # world -z in the base frame
            q=qpos[self._qj],
            qd=qvel[self._vj],
            tau=self._tau.copy(),
            foot_pos_base=sensors[ix.foot_pos_adr].reshape(4, 3).copy(),
            foot_contact=sensors[ix.contact_adr] > 0.0,
        )

    def foot_velocities(self) -> np.ndarray:
        """(4, 3) linear velocity of the foot centres in world, m/s (for slip penalties)."""
        out = np.empty((4, 3))
        vel = np.empty(6)
        for leg, site in enumerate(self.index.foot_sites):
            # flg_local=0: [angular, linear] in the world frame, at the site.
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE,
                                     int(site), vel, 0)
            out[leg] = vel[3:]
        return out

    def joint_accelerations(self) -> np.ndarray:
        """(12,) joint accelerations of the last step, rad/s^2 (for joint_acc costs)."""
        return self.data.qacc[self._vj].copy()

    def heightmap(self) -> HeightMap:
        """Per-leg height patches around the nominal feet, at the current base pose."""
        b = self._b
        base_pos = self.data.qpos[b:b + 3]
        return self.scanner.scan(base_pos, yaw_of(self.data.qpos[b + 3:b + 7]), self.tick)

    def termination(self) -> Termination:
        """Termination terms at the current tick (failures first, then time-outs)."""
        d, b = self.data, self._b
        base_pos = d.qpos[b:b + 3]
        gravity_base = -d.xmat[self.index.base_body][6:9]
        cfg = self.cfg.termination
        out = self.terrain.out_of_bounds(float(base_pos[0]), float(base_pos[1]),
                                         cfg.out_of_bounds_buffer)
        return terminations.check(cfg, self.tick >= self.cfg.episode_ticks, base_pos,
                                  gravity_base, d.site_xpos[self.index.foot_sites, 2], out,
                                  self.unstable)

    @property
    def unstable(self) -> bool:
        """MuJoCo met a NaN/huge qpos, qvel or qacc since the reset (and reset the data)."""
        w = self.data.warning
        return bool(w[_BADQPOS].number or w[_BADQVEL].number or w[_BADQACC].number)


def _layout(sim: Go1Sim) -> tuple:
    """What SimBatch reads from sims[0] for every sim: sizes, addresses, actuator range."""
    ix = sim.index
    return (sim.model.nq, sim.model.nv, sim.model.nsensordata, ix.qpos_base, ix.qvel_base,
            ix.base_body, str(sim._qj), str(sim._vj), str(sim._act), ix.lin_vel_adr,
            ix.foot_pos_adr, tuple(ix.contact_adr), tuple(ix.foot_sites),
            tuple(ix.ctrl_low), tuple(ix.ctrl_high))


class _Views(NamedTuple):
    """One sim's MjData arrays as SimBatch reads and writes them. MuJoCo keeps an MjData's
    arrays in place for its lifetime, so these views stay valid until the sim builds a new
    MjData (a terrain change in reset)."""

    data: mujoco.MjData
    qpos: np.ndarray
    qvel: np.ndarray
    sensors: np.ndarray
    base_mat: np.ndarray  # xmat row of the base body
    foot_z: np.ndarray  # site_xpos[foot sites, 2] (a view when the sites are consecutive)
    warnings: np.ndarray  # warning[:].number
    q: np.ndarray  # qpos of the joints
    qd: np.ndarray  # qvel of the joints
    ctrl: np.ndarray  # ctrl of the actuators


def _views_of(sim: Go1Sim) -> _Views:
    d, ix = sim.data, sim.index
    feet = _slice_if_contiguous(np.asarray(ix.foot_sites))
    # Indexing with a slice gives a view; an index array would give a copy, which would
    # neither follow the sim nor reach its ctrl.
    for name, idx in (('foot sites', feet), ('joint qpos', sim._qj), ('joint qvel', sim._vj),
                      ('actuators', sim._act)):
        if not isinstance(idx, slice):
            raise ValueError(f'SimBatch needs the {name} at consecutive indices')
    return _Views(d, d.qpos, d.qvel, d.sensordata, d.xmat[ix.base_body], d.site_xpos[feet, 2],
                  d.warning.number, d.qpos[sim._qj], d.qvel[sim._vj], d.ctrl[sim._act])


_UNSTABLE_WARNINGS = [_BADQPOS, _BADQVEL, _BADQACC]


class SimBatch:
    """N Go1Sims (each its own terrain and MjModel) read, stepped and checked together.

    The batched rollout engine's physics: one RobotStateBatch readout, the PD law of all
    robots as one array expression, and the terminations as arrays (check_batch); per robot
    only the copies out of MjData (through views kept per sim) and the MuJoCo step itself.
    `step(..., read=out)` reads each robot right after its step, in the same loop. Results
    are bit-identical to calling Go1Sim.state / step / termination robot by robot (tested).
    The sims must share the robot model layout and the termination config (they differ in
    terrain only).
    """

    def __init__(self, sims: Sequence[Go1Sim]) -> None:
        self.sims = list(sims)
        if not self.sims:
            raise ValueError('a SimBatch needs at least one sim')
        first = self.sims[0]
        for sim in self.sims[1:]:
            if _layout(sim) != _layout(first):
                raise ValueError('the sims of a SimBatch must share the robot model layout')
            if sim.cfg.termination != first.cfg.termination:
                raise ValueError('the sims of a SimBatch must share the termination config')
        n, m = len(self.sims), first.model
        self._views = [_views_of(sim) for sim in self.sims]
        self._qpos = np.zeros((n, m.nq))
        self._qvel = np.zeros((n, m.nv))
        self._sensors = np.zeros((n, m.nsensordata))
        self._base_mat = np.zeros((n, 9))
        # What read() also takes for terminations(read=...): foot z (world), MuJoCo's
        # warning counters, the episode clock; and each robot's task area, kept per terrain.
        self._foot_z = np.zeros((n, NUM_LEGS))
        self._warnings = np.zeros((n, len(first.data.warning.number)), dtype=np.int64)
        self._unstable = np.zeros(n, dtype=bool)
        self._elapsed = np.zeros(n, dtype=bool)
        self._episode_ticks = np.array([sim.cfg.episode_ticks for sim in self.sims])
        self._read_tick = np.full(n, -1, dtype=np.int64)  # the tick each row was read at
        self._terrains: list[Terrain | None] = [None] * n
        self._bounds = np.zeros((n, 4))  # task_bounds (x0, x1, y0, y1), m
        self._strip = np.zeros(n, dtype=bool)  # the strip checks x only

    @staticmethod
    def create(n: int, cfg: SimConfig | None = None,
               seeds: Sequence[int] | None = None) -> SimBatch:
        """N new sims of one config with their own terrain seeds (default seed, seed + 1...)."""
        cfg = cfg if cfg is not None else SimConfig()
        seeds = list(seeds) if seeds is not None else [cfg.terrain.seed + i for i in range(n)]
        if len(seeds) != n:
            raise ValueError(f'{n} sims need {n} seeds, got {len(seeds)}')
        return SimBatch([Go1Sim(replace(cfg, terrain=replace(cfg.terrain, seed=int(s))))
                         for s in seeds])

    def __len__(self) -> int:
        return len(self.sims)

    def _rows(self, rows: Sequence[int] | np.ndarray | None) -> np.ndarray:
        return np.arange(len(self.sims)) if rows is None else np.asarray(rows, dtype=np.int64)

    def _view(self, i: int) -> _Views:
        v = self._views[i]
        if v.data is not self.sims[i].data:  # the sim built a new MjData
            v = self._views[i] = _views_of(self.sims[i])
        return v

    def reset(self, seeds: Sequence[int | None] | None = None,
              levels: Sequence[int | None] | None = None,
              which: Sequence[int] | None = None) -> list[RobotState]:
        """Reset the sims listed in `which` (all by default); returns their states."""
        which = list(range(len(self.sims))) if which is None else list(which)
        seeds = seeds if seeds is not None else [None] * len(which)
        levels = levels if levels is not None else [None] * len(which)
        return [self.sims[i].reset(seed=s, level=lv) for i, s, lv in zip(which, seeds, levels)]

    def _copy_out(self, i: int, sim: Go1Sim, v: _Views, out: RobotStateBatch) -> None:
        """Robot i's MjData into the batch's buffers and out's per-robot fields."""
        self._qpos[i] = v.qpos
        self._qvel[i] = v.qvel
        self._sensors[i] = v.sensors
        self._base_mat[i] = v.base_mat
        self._foot_z[i] = v.foot_z
        self._warnings[i] = v.warnings
        self._read_tick[i] = out.tick[i] = sim.tick
        out.time[i] = v.data.time
        out.tau[i] = sim._tau
        if sim.terrain is not self._terrains[i]:
            self._terrains[i] = sim.terrain
            self._bounds[i] = sim.terrain.task_bounds
            self._strip[i] = sim.terrain.cfg.kind == 'strip'

    def read(self, out: RobotStateBatch, rows: Sequence[int] | np.ndarray | None = None
             ) -> None:
        """The states of the listed robots (default all) into rows of `out` (as state())."""
        rows = self._rows(rows)
        for i in rows:
            self._copy_out(i, self.sims[i], self._view(i), out)
        self._fill(out, rows)

    def _fill(self, out: RobotStateBatch, rows: np.ndarray) -> None:
        """The array part of read(): out's rows from the copied MjData buffers."""
        qpos, qvel, sensors = self._qpos[rows], self._qvel[rows], self._sensors[rows]
        sim = self.sims[0]
        ix, b, vb = sim.index, sim._b, sim._vb
        out.base_pos[rows] = qpos[:, b:b + 3]
        out.base_quat[rows] = qpos[:, b + 3:b + 7]
        out.base_lin_vel[rows] = sensors[:, ix.lin_vel_adr]
        out.base_ang_vel[rows] = qvel[:, vb + 3:vb + 6]
        out.gravity_base[rows] = -self._base_mat[rows, 6:9]
        out.q[rows] = qpos[:, sim._qj]
        out.qd[rows] = qvel[:, sim._vj]
        out.foot_pos_base[rows] = sensors[:, ix.foot_pos_adr].reshape(-1, NUM_LEGS, 3)
        out.foot_contact[rows] = sensors[:, ix.contact_adr] > 0.0
        self._unstable[rows] = (self._warnings[rows][:, _UNSTABLE_WARNINGS] != 0).any(axis=1)
        self._elapsed[rows] = out.tick[rows] >= self._episode_ticks[rows]

    def step(self, cmds: JointCommandBatch, rows: Sequence[int] | np.ndarray | None = None,
             read: RobotStateBatch | None = None) -> None:
        """One physics tick of the listed robots (default all) under their rows of `cmds`
        (as Go1Sim.step, age 0): valid commands through the batched PD law, an invalid one
        through its sim's own step (rejected, counted, the last command held). With `read`,
        the stepped robots' new states go into its rows as read() would put them."""
        rows = self._rows(rows)
        kp, kd = cmds.kp[rows], cmds.kd[rows]
        total = (cmds.q[rows].sum(axis=1) + cmds.qd[rows].sum(axis=1) + kp.sum(axis=1)
                 + kd.sum(axis=1) + cmds.tau[rows].sum(axis=1))
        valid = usable(total, np.minimum(kp.min(axis=1), kd.min(axis=1)))
        if not valid.all():
            for i in rows[~valid]:
                self.sims[i].step(cmds.row(i))
                if read is not None:
                    self._copy_out(i, self.sims[i], self._view(i), read)
        stepped = rows
        rows, kp, kd = rows[valid], kp[valid], kd[valid]
        if rows.size:
            self._step_valid(cmds, rows, kp, kd, read)
        if read is not None:
            self._fill(read, stepped)

    def _step_valid(self, cmds: JointCommandBatch, rows: np.ndarray, kp: np.ndarray,
                    kd: np.ndarray, read: RobotStateBatch | None) -> None:
        offset = pd_offset(cmds.q[rows], cmds.qd[rows], kp, kd, cmds.tau[rows])
        views = [self._view(i) for i in rows]
        q = np.empty_like(kp)
        qd = np.empty_like(kp)
        for k, v in enumerate(views):
            q[k] = v.q
            qd[k] = v.qd
        sim0 = self.sims[0]
        tau = pd_torque(offset, kp, kd, q, qd, sim0.index.ctrl_low, sim0.index.ctrl_high)
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        for k, i in enumerate(rows):
            sim, v = self.sims[i], views[k]
            sim._take(kp[k], kd[k], offset[k])
            sim._tau = tau[k]
            v.ctrl[:] = tau[k]
            step2(sim.model, v.data)
            step1(sim.model, v.data)
            sim.tick += 1
            if read is not None:
                self._copy_out(i, sim, v, read)

    def terminations(self, rows: Sequence[int] | np.ndarray | None = None,
                     read: RobotStateBatch | None = None) -> list[Termination]:
        """Termination of the listed robots (default all), as Go1Sim.termination."""
        return [terminations.termination_of(c) for c in self.termination_codes(rows, read)]

    def termination_codes(self, rows: Sequence[int] | np.ndarray | None = None,
                          read: RobotStateBatch | None = None) -> np.ndarray:
        """terminations as check_batch codes (0 = running). read: the RobotStateBatch this
        SimBatch has just read those rows into (their state is then not read again; if any
        row holds another tick than this SimBatch's last read of it, or the sim has stepped
        since, all are read again)."""
        rows = self._rows(rows)
        if read is not None and not (
                np.array_equal(read.tick[rows], self._read_tick[rows])
                and np.array_equal(self._read_tick[rows], [self.sims[i].tick for i in rows])):
            read = None
        if read is None:
            read = RobotStateBatch.empty(len(self.sims))
            self.read(read, rows)
        base_pos = read.base_pos[rows]
        cfg = self.sims[0].cfg.termination
        buffer = cfg.out_of_bounds_buffer
        x0, x1, y0, y1 = self._bounds[rows].T
        x, y = base_pos[:, 0], base_pos[:, 1]
        out = (~((x0 + buffer <= x) & (x <= x1 - buffer))
               | (~self._strip[rows] & ~((y0 + buffer <= y) & (y <= y1 - buffer))))
        return terminations.check_batch(cfg, self._elapsed[rows], base_pos,
                                        read.gravity_base[rows], self._foot_z[rows], out,
                                        self._unstable[rows])

    def states(self) -> list[RobotState]:
        return [sim.state() for sim in self.sims]

    def heightmaps(self) -> list[HeightMap]:
        return [sim.heightmap() for sim in self.sims]
