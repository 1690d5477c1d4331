"""Closed-loop helpers for the controller tests and the acceptance script.

`make_sim` returns the project's Go1Sim when the sim core is importable, else a minimal
private stand-in (Go1 MJCF on a flat plane, 1 kHz, the same joint-command law and RobotState
readout) so the controller can be exercised on its own. `run_closed_loop` steps a
controller (and optionally a scripted planner at 25 Hz) and collects the figures the
acceptance criteria talk about.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from gaitnet_common.constants import (
    ACTUATOR_NAMES,
    BASE_BODY,
    FOOT_NAMES,
    FOOT_RADIUS,
    JOINT_NAMES,
    go1_xml_path,
)
from gaitnet_common.geometry import quat_to_mat
from gaitnet_common.types import FootstepAction, JointCommand, RobotState
from gaitnet_control.controller import Controller
import mujoco
import numpy as np


class FlatSim:
    """Minimal stand-in for gaitnet_sim.sim.Go1Sim on flat ground."""

    def __init__(self, physics_dt: float = 0.001) -> None:
        spec = mujoco.MjSpec.from_file(str(go1_xml_path()))
        spec.option.timestep = physics_dt
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:
                geom.contype, geom.conaffinity = 1, 0
        spec.worldbody.add_geom(name='floor', type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[50, 50, 0.1], contype=0, conaffinity=1)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
        self._qvel = np.array([m.jnt_dofadr[m.joint(n).id] for n in JOINT_NAMES])
        self._act = np.array([m.actuator(n).id for n in ACTUATOR_NAMES])
        self._limit = m.actuator_ctrlrange[self._act, 1]
        self._sites = np.array([m.site(n).id for n in FOOT_NAMES])
        self._foot_geoms = np.array([m.geom(n).id for n in FOOT_NAMES])
        self._base = m.body(BASE_BODY).id
        self._floor = m.geom('floor').id
        self.tick = 0
        self.terrain = None

    def reset(self, seed: int = 0) -> RobotState:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key('home').id)
        mujoco.mj_kinematics(m, d)
        lowest = d.site_xpos[self._sites, 2].min() - FOOT_RADIUS
        d.qpos[2] -= lowest
        mujoco.mj_forward(m, d)
        self.tick = 0
        return self.state()

    def step(self, cmd: JointCommand) -> None:
        d = self.data
        q, qd = d.qpos[self._qpos], d.qvel[self._qvel]
        tau = cmd.kp * (cmd.q - q) + cmd.kd * (cmd.qd - qd) + cmd.tau
        d.ctrl[self._act] = np.clip(tau, -self._limit, self._limit)
        mujoco.mj_step(self.model, d)
        self.tick += 1

    def state(self) -> RobotState:
        d = self.data
        quat = d.qpos[3:7].copy()
        rot = quat_to_mat(quat)
        contact = np.zeros(4, dtype=bool)
        for i in range(d.ncon):
            c = d.contact[i]
            for leg, g in enumerate(self._foot_geoms):
                if g in (c.geom1, c.geom2):
                    contact[leg] = True
        base = d.qpos[0:3].copy()
        return RobotState(
            tick=self.tick, time=d.time, base_pos=base, base_quat=quat,
            base_lin_vel=rot.T @ d.qvel[0:3], base_ang_vel=d.qvel[3:6].copy(),
            gravity_base=rot.T @ np.array([0.0, 0.0, -1.0]),
            q=d.qpos[self._qpos].copy(), qd=d.qvel[self._qvel].copy(),
            tau=d.actuator_force[self._act].copy(),
            foot_pos_base=(d.site_xpos[self._sites] - base) @ rot, foot_contact=contact)

    def normal_force_sum(self) -> float:
        """Sum of the contact normal forces between the robot and the floor, N."""
        total = 0.0
        f6 = np.zeros(6)
        for i in range(self.data.ncon):
            mujoco.mj_contactForce(self.model, self.data, i, f6)
            total += f6[0]
        return total


def make_sim(terrain: str = 'flat', void_density: float = 0.0, seed: int = 0):
    """The project's Go1Sim if available, else FlatSim (flat terrain only)."""
    try:
        from gaitnet_sim.sim import Go1Sim, SimConfig
        from gaitnet_sim.terrain import TerrainConfig
    except ImportError:
        if terrain != 'flat':
            raise
        return FlatSim()
    cfg = SimConfig(physics_dt=0.001,
                    terrain=TerrainConfig(kind=terrain, void_density=void_density, seed=seed))
    return Go1Sim(cfg)


def walk(ctrl: Controller, ticks: int = 1200) -> tuple[object, RobotState]:
    """A flat-ground sim stepped by `ctrl` from its spawn until the controller is in WALK
    (stand-up and settle); returns the sim and its latest state."""
    from gaitnet_control.config import Mode
    sim = make_sim()
    state = sim.reset(0)
    for _ in range(ticks):
        sim.step(ctrl.step(state))
        state = sim.state()
    assert ctrl.mode is Mode.WALK
    return sim, state


def contact_normal_sum(sim: object) -> float:
    """Physical normal force sum from MuJoCo's contacts, whatever the sim class."""
    if hasattr(sim, 'normal_force_sum'):
        return sim.normal_force_sum()
    model, data = sim.model, sim.data
    total, f6 = 0.0, np.zeros(6)
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, f6)
        total += f6[0]
    return total


def void_query(sim: object) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """is_void of the sim's current terrain (looked up at call time), None on FlatSim."""
    if getattr(sim, 'terrain', None) is None:
        return None
    return lambda x, y: sim.terrain.is_void(x, y)


def stiffen_feet(sim: object) -> None:
    """Diagnostic: MuJoCo's default (stiff) solimp on the four foot geoms.

    The MJCF's foot solimp (0.015 1 0.031) lets a loaded foot sink ~2 cm; at a seam between
    two terrain boxes the sphere centre can then drop below the top faces and get pinched by
    side-face contacts. Stiff feet show what the controller does without that artefact.
    """
    for name in FOOT_NAMES:
        sim.model.geom_solimp[sim.model.geom(name).id] = [0.9, 0.95, 0.001, 0.5, 2.0]


@dataclass
class RunLog:
    """What one closed-loop run measured."""

    times: list[float] = field(default_factory=list)
    base_pos: list[np.ndarray] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    contact_fz: list[float] = field(default_factory=list)
    mpc_fz: list[float] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    terminated: bool = False
    reason: str = ''


Planner = Callable[[RobotState, np.ndarray, object], FootstepAction]


def run_closed_loop(sim: object, ctrl: Controller, seconds: float,
                    u: np.ndarray = np.zeros(3), planner: Planner | None = None,
                    planner_period: int = 40, log_every: int = 10,
                    on_tick: Callable[[int, RobotState], RobotState | None] | None = None,
                    seed: int = 0, after_reset: Callable[[object], None] | None = None,
                    ) -> RunLog:
    """Step sim + controller for `seconds`; planner (if any) is called every planner_period.

    The sim is reset with `seed` first (Go1Sim rebuilds its terrain for a new seed: query
    `sim.terrain` only after this, e.g. through `void_query(sim)`).
    """
    log = RunLog()
    state = sim.reset(seed)
    if after_reset is not None:
        after_reset(sim)
    ctrl.reset()
    ctrl.set_command(u)
    if hasattr(sim, 'terrain') and sim.terrain is not None and hasattr(sim.terrain,
                                                                       'height_at'):
        ctrl.set_height_function(sim.terrain.height_at)
    n = int(round(seconds / 0.001))
    for i in range(n):
        age = 0.0
        if on_tick is not None:
            override = on_tick(i, state)
            if override is not None:
                state, age = override
        if planner is not None and i % planner_period == 0:
            action = planner(state, u, ctrl.status())
            ctrl.submit_action(action)
        cmd = ctrl.step(state, age)
        sim.step(cmd)
        state = sim.state()
        if hasattr(sim, 'termination'):
            term = sim.termination()
            if term.terminated:
                log.terminated, log.reason = True, str(term.reason)
                break
        if i % log_every == 0:
            rot = quat_to_mat(state.base_quat)
            log.times.append(state.time)
            log.base_pos.append(state.base_pos.copy())
            log.yaw.append(float(np.arctan2(rot[1, 0], rot[0, 0])))
            log.contact_fz.append(contact_normal_sum(sim))
            log.mpc_fz.append(float(ctrl.status().stance_forces[:, 2].sum()))
            log.modes.append(ctrl.mode.value)
    return log
