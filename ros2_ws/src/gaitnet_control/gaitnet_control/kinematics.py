"""Go1 kinematics from the MJCF: the controller's single source of geometry.

A private MjModel/MjData (the robot alone, no terrain) is posed from a RobotState each tick;
MuJoCo then gives foot positions, foot velocities, 3x3 leg Jacobians and the gravity torques
of each leg. The single-rigid-body mass, inertia and centre of mass used by the MPC are
computed once from the same model at the standing pose.

Frames: world (z up) unless a name says otherwise; `R` rotates base-frame vectors into world.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.constants import (
    BASE_BODY,
    FL,
    FOOT_NAMES,
    FR,
    JOINT_NAMES,
    JOINTS_PER_LEG,
    NUM_LEGS,
    RL,
    RR,
    STAND_JOINT_POS,
    go1_xml_path,
)
from gaitnet_common.geometry import mat_to_rpy, nominal_foot_world
import mujoco
import numpy as np


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive ascending indices, else the indices."""
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


@dataclass
class RigidBodyModel:
    """Single-rigid-body parameters of the whole robot at the standing pose."""

    mass: float  # kg, total (trunk + legs)
    inertia_base: np.ndarray  # (3, 3) kg m^2 about the centre of mass, base frame
    com_offset_base: np.ndarray  # (3,) m, centre of mass relative to the trunk origin, base frame
    stand_foot_base: np.ndarray  # (4, 3) m, foot site positions at STAND_JOINT_POS, base frame


class Kinematics:
    """Forward kinematics, Jacobians and leg gravity torques of the Go1 MJCF."""

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        """`model`: the Go1 MjModel to pose (shared between instances), else loaded."""
        self.model = model if model is not None else mujoco.MjModel.from_xml_path(
            str(go1_xml_path()))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._site_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in FOOT_NAMES]
        joint_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        self._qpos_adr = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self._dof_adr = np.array([m.jnt_dofadr[j] for j in joint_ids])
        self._leg_dofs = self._dof_adr.reshape(NUM_LEGS, JOINTS_PER_LEG)
        # Slices where the addresses are consecutive (they are in the Go1 MJCF): cheaper.
        self._qpos_idx = _as_slice(self._qpos_adr)
        self._dof_idx = _as_slice(self._dof_adr)
        self._site_idx = _as_slice(np.array(self._site_ids))
        self._trunk_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        self._jacs = np.zeros((NUM_LEGS, 3, m.nv))  # foot site Jacobians
        # Index of each leg's own 3 joint columns in _jacs: (4, 3, 3).
        self._leg_jac_idx = (np.arange(NUM_LEGS)[:, None, None], np.arange(3)[None, :, None],
                             self._leg_dofs[:, None, :])
        self._qvel = np.zeros(m.nv)
        self._bias = np.zeros(m.nv)
        # Outputs of the last update().
        self.rot = np.eye(3)  # base -> world
        self.rpy = np.zeros(3)
        self.foot_pos = np.zeros((NUM_LEGS, 3))  # world, foot sphere centre (site)
        self.foot_vel = np.zeros((NUM_LEGS, 3))  # world
        self.leg_jac = np.zeros((NUM_LEGS, 3, 3))  # world d(foot)/d(leg joints)
        self.leg_gravity = np.zeros((NUM_LEGS, 3))  # joint torques that hold each leg up
        self.rigid_body = self._rigid_body_at_stand()

    @property
    def joint_damping(self) -> np.ndarray:
        """Passive viscous damping of the 12 joints in the MJCF, N*m*s/rad."""
        return self.model.dof_damping[self._dof_adr].copy()

    def _rigid_body_at_stand(self) -> RigidBodyModel:
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[self._qpos_adr] = STAND_JOINT_POS
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com = d.subtree_com[self._trunk_id].copy()
        mass = float(m.body_subtreemass[self._trunk_id])
        inertia = np.zeros((3, 3))
        for b in range(1, m.nbody):
            rot = d.ximat[b].reshape(3, 3)
            r = d.xipos[b] - com
            inertia += rot @ np.diag(m.body_inertia[b]) @ rot.T
            inertia += m.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
        base = d.xpos[self._trunk_id].copy()
        feet = np.array([d.site_xpos[s] - base for s in self._site_ids])
        return RigidBodyModel(mass, inertia, com - base, feet)

    def update(self, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray,
               base_lin_vel: np.ndarray, base_ang_vel: np.ndarray, qd: np.ndarray) -> None:
        """Pose the model (velocities in the base frame, as in RobotState) and refresh outputs."""
        m, d = self.model, self.data
        d.qpos[0:3] = base_pos
        d.qpos[3:7] = base_quat
        d.qpos[self._qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self.rot = d.xmat[self._trunk_id].reshape(3, 3).copy()  # MuJoCo normalises the quat
        self.rpy = mat_to_rpy(self.rot)
        # Free joint velocity: linear in world, angular in the body frame.
        self._qvel[0:3] = self.rot @ base_lin_vel
        self._qvel[3:6] = base_ang_vel
        self._qvel[self._dof_idx] = qd
        jacs = self._jacs
        for leg, site in enumerate(self._site_ids):
            mujoco.mj_jacSite(m, d, jacs[leg], None, site)
        self.foot_pos[:] = d.site_xpos[self._site_idx]
        self.foot_vel[:] = jacs @ self._qvel
        self.leg_jac[:] = jacs[self._leg_jac_idx]
        # Gravity only: zero velocity, no acceleration.
        d.qvel[:] = 0.0
        mujoco.mj_rne(m, d, 0, self._bias)
        self.leg_gravity[:] = self._bias[self._leg_dofs]

    def nominal_foot_world(self, leg: int, base_pos: np.ndarray, yaw: float) -> np.ndarray:
        """World xy of a leg's nominal foot position (geometry.nominal_foot_world)."""
        return nominal_foot_world(leg, base_pos, yaw)


DIAGONAL_PAIRS = ((FL, RR), (FR, RL))  # two feet that can carry the body, as in a trot


def lift_keeps_support(leg: int, loaded: np.ndarray) -> bool:
    """Whether lifting `leg` leaves three loaded feet or a loaded diagonal pair.

    loaded (4,) bool: feet in stance that carry load (in contact). Lifting a foot that is not
    loaded takes no support away, so it always passes.
    """
    loaded = np.asarray(loaded, dtype=bool)
    if not loaded[leg]:
        return True
    rest = loaded.copy()
    rest[leg] = False
    feet = tuple(int(i) for i in np.flatnonzero(rest))
    return len(feet) >= 3 or feet in DIAGONAL_PAIRS
