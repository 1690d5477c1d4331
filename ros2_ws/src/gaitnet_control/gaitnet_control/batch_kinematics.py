"""Go1 kinematics of N robots at once, in closed form from the MJCF's constants.

`BatchKinematics.update` gives, for every robot row and all four legs together, what
`Kinematics.update` gets from MuJoCo one robot at a time (mj_kinematics, mj_comPos,
mj_jacSite, mj_rne): base rotation and roll/pitch/yaw, foot site positions and velocities,
3x3 leg Jacobians and the gravity torques of the leg joints.

The tree it evaluates is read from the MjModel at construction and checked: a trunk on a free
joint, and per leg hip -> thigh -> calf bodies, each with one hinge joint (JOINT_NAMES order),
the foot site on the calf. Bodies without joints are folded into their nearest jointed
ancestor (mass and centre of mass), as they move rigidly with it. Every offset, axis, mass
and centre of mass comes from the model (body_pos, body_quat, jnt_pos, jnt_axis, qpos0,
site_pos, body_mass, body_ipos, opt.gravity).

Frames: world (z up) unless a name says otherwise; `rot` rotates base-frame vectors into
world. The free joint's velocity is linear in world and angular in the base frame, as in
MuJoCo's qvel.
"""

from __future__ import annotations

from gaitnet_common.constants import (
    BASE_BODY,
    FOOT_NAMES,
    JOINT_NAMES,
    JOINTS_PER_LEG,
    NUM_JOINTS,
    NUM_LEGS,
)
import mujoco
import numpy as np

from gaitnet_control.kinematics import Kinematics, RigidBodyModel

_MIN_QUAT_NORM = mujoco.mjMINVAL  # below it MuJoCo reads a quaternion as the identity


def quat_to_mat_batch(quat: np.ndarray, normalise: bool = True) -> np.ndarray:
    """(M, 3, 3) rotations of (M, 4) quaternions (w, x, y, z), normalised as MuJoCo does
    (one under mjMINVAL in norm reads as the identity); normalise=False: the homogeneous
    quadratic form of the quaternion as given."""
    quat = np.asarray(quat, dtype=float)
    if normalise:
        norm = np.sqrt((quat * quat).sum(axis=-1))
        small = norm < _MIN_QUAT_NORM
        if small.any():
            quat = np.where(small[:, None], np.array([1.0, 0.0, 0.0, 0.0]), quat)
            norm = np.where(small, 1.0, norm)
        quat = quat / norm[:, None]
    w, x, y, z = quat.T
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    wx, wy, wz, xy, xz, yz = w * x, w * y, w * z, x * y, x * z, y * z
    rot = np.empty((quat.shape[0], 3, 3))
    rot[:, 0, 0] = ww + xx - yy - zz
    rot[:, 0, 1] = 2 * (xy - wz)
    rot[:, 0, 2] = 2 * (xz + wy)
    rot[:, 1, 0] = 2 * (xy + wz)
    rot[:, 1, 1] = ww - xx + yy - zz
    rot[:, 1, 2] = 2 * (yz - wx)
    rot[:, 2, 0] = 2 * (xz - wy)
    rot[:, 2, 1] = 2 * (yz + wx)
    rot[:, 2, 2] = ww - xx - yy + zz
    return rot


def mat_to_rpy_batch(rot: np.ndarray) -> np.ndarray:
    """(M, 3) ZYX Euler angles (roll, pitch, yaw) of (M, 3, 3) rotations, as mat_to_rpy."""
    flat = rot.reshape(rot.shape[0], 9)
    out = np.arctan2(flat[:, _RPY_Y], flat[:, _RPY_X])  # roll, (placeholder), yaw
    out[:, 1] = -np.arcsin(np.minimum(np.maximum(flat[:, 6], -1.0), 1.0))
    return out


_RPY_Y = np.array([7, 6, 3])  # atan2 numerators: R21 (roll), R20 (unused), R10 (yaw)
_RPY_X = np.array([8, 8, 0])  # denominators: R22, R22, R00
_IDENTITY_QQ = np.outer([1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]).reshape(16)
_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_i, _k, _j] = 1.0, -1.0
_CROSS = _LEVI_CIVITA.transpose(1, 2, 0).reshape(9, 3)  # (a outer b) @ _CROSS = a x b


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcasting), in two array operations (np.cross's
    per-call overhead is large for small arrays)."""
    outer = a[..., :, None] * b[..., None, :]
    return outer.reshape(*outer.shape[:-2], 9) @ _CROSS


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


class BatchKinematics:
    """Forward kinematics, Jacobians and leg gravity torques of N Go1 robots, vectorised.

    Outputs (row i = robot i), written in place by update() for the rows it is given:
    rot (N, 3, 3), rpy (N, 3), foot_pos (N, 4, 3), foot_vel (N, 4, 3),
    leg_jac (N, 4, 3, 3) (column k: joint k of the leg), leg_gravity (N, 4, 3).
    """

    def __init__(self, n: int, model: mujoco.MjModel | None = None) -> None:
        """n robots; `model`: the Go1 MjModel (as Kinematics), else loaded from the MJCF."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f'n must be a positive integer, got {n!r}')
        self.n = n = int(n)
        self.kinematics = Kinematics(model)  # rigid body, joint damping, nominal feet
        self.model = m = self.kinematics.model
        self._read_tree(m)
        self.rot = np.tile(np.eye(3), (n, 1, 1))
        self.rpy = np.zeros((n, 3))
        self.foot_pos = np.zeros((n, NUM_LEGS, 3))
        self.foot_vel = np.zeros((n, NUM_LEGS, 3))
        self.leg_jac = np.zeros((n, NUM_LEGS, 3, 3))
        self.leg_gravity = np.zeros((n, NUM_LEGS, 3))

    @property
    def rigid_body(self) -> RigidBodyModel:
        """Single-rigid-body parameters at the standing pose (Kinematics.rigid_body)."""
        return self.kinematics.rigid_body

    @property
    def joint_damping(self) -> np.ndarray:
        """Passive viscous damping of the 12 joints in the MJCF, N*m*s/rad."""
        return self.kinematics.joint_damping

    def nominal_foot_world(self, leg: int, base_pos: np.ndarray, yaw: float) -> np.ndarray:
        """World xy of a leg's nominal foot position (Kinematics.nominal_foot_world)."""
        return self.kinematics.nominal_foot_world(leg, base_pos, yaw)

    # ------------------------------------------------------------------ model

    def _read_tree(self, m: mujoco.MjModel) -> None:
        def fail(why: str) -> None:
            raise ValueError(f'BatchKinematics: unsupported model tree: {why}')

        def body_id(name: str, kind: mujoco.mjtObj) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                fail(f'no {kind.name[6:].lower()} named {name!r}')
            return i

        trunk = body_id(BASE_BODY, mujoco.mjtObj.mjOBJ_BODY)
        if m.body_parentid[trunk] != 0 or m.body_jntnum[trunk] != 1 \
                or m.jnt_type[m.body_jntadr[trunk]] != mujoco.mjtJoint.mjJNT_FREE:
            fail(f'{BASE_BODY!r} must be a child of the world with one free joint')
        free = m.body_jntadr[trunk]
        if m.jnt_qposadr[free] != 0 or m.jnt_dofadr[free] != 0:
            fail('the free joint must be the first joint (qpos 0:7, dofs 0:6)')
        if m.njnt != 1 + NUM_JOINTS or m.nv != 6 + NUM_JOINTS:
            fail(f'expected 1 free + {NUM_JOINTS} hinge joints, got njnt={m.njnt} nv={m.nv}')
        chain = np.zeros((NUM_LEGS, JOINTS_PER_LEG), dtype=int)  # body of each leg joint
        for j, name in enumerate(JOINT_NAMES):
            jid = body_id(name, mujoco.mjtObj.mjOBJ_JOINT)
            if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                fail(f'joint {name!r} is not a hinge')
            b = m.jnt_bodyid[jid]
            if m.body_jntnum[b] != 1:
                fail(f'body {m.body(b).name!r} of {name!r} must have exactly one joint')
            chain[divmod(j, JOINTS_PER_LEG)] = b
        for leg in range(NUM_LEGS):
            parent = trunk
            for k in range(JOINTS_PER_LEG):
                b = chain[leg, k]
                if m.body_parentid[b] != parent:
                    fail(f'body {m.body(b).name!r} must be a child of '
                         f'{m.body(parent).name!r}')
                parent = b
            site = body_id(FOOT_NAMES[leg], mujoco.mjtObj.mjOBJ_SITE)
            if m.site_bodyid[site] != chain[leg, -1]:
                fail(f'foot site {FOOT_NAMES[leg]!r} must be on body '
                     f'{m.body(chain[leg, -1]).name!r}')
        joints = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
                           for n in JOINT_NAMES]).reshape(NUM_LEGS, JOINTS_PER_LEG)

        # Per joint, the homogeneous transform from the parent's frame to the body's frame
        # after the hinge turns by t = qpos - qpos0 about `axis` through the anchor `p` (body
        # frame): R = Bq (I + sin(t) K + (1 - cos(t)) K^2) (Rodrigues, K = skew(axis), Bq the
        # body's quat in its parent) and origin body_pos + Bq p - R p, both linear in
        # (sin t, cos t): T = T0 + sin(t) T1 + cos(t) T2.
        const = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 4, 4))
        trig = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 2, 4, 4))
        for leg in range(NUM_LEGS):
            for k in range(JOINTS_PER_LEG):
                b, j = chain[leg, k], joints[leg, k]
                bq = _quat_mat(m.body_quat[b])
                axis = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
                bk = bq @ _skew(axis)
                bk2 = bk @ _skew(axis)
                p = m.jnt_pos[j]
                const[leg, k, :3, :3] = bq + bk2
                const[leg, k, :3, 3] = m.body_pos[b] - bk2 @ p
                const[leg, k, 3, 3] = 1.0
                trig[leg, k, 0, :3, :3] = bk
                trig[leg, k, 0, :3, 3] = -bk @ p
                trig[leg, k, 1, :3, :3] = -bk2
                trig[leg, k, 1, :3, 3] = bk2 @ p
        self._local_const = const.reshape(NUM_LEGS, JOINTS_PER_LEG, 1, 16)
        self._local_trig = trig.reshape(NUM_LEGS, JOINTS_PER_LEG, 2, 16)
        self._qpos0 = m.qpos0[m.jnt_qposadr[joints]]  # (4, 3)
        sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in FOOT_NAMES]

        # Mass and first moment (mass * centre of mass, in the jointed body's frame) of each
        # leg body together with the jointless bodies that move rigidly with it.
        level = {int(chain[leg, k]): (leg, k) for leg in range(NUM_LEGS)
                 for k in range(JOINTS_PER_LEG)}
        self._mass = np.zeros((NUM_LEGS, JOINTS_PER_LEG))
        self._moment = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 3))
        for b in range(1, m.nbody):
            pos, rot, a = m.body_ipos[b].copy(), _quat_mat(m.body_iquat[b]), b
            while m.body_jntnum[a] == 0 and a != 0:  # rigidly attached: pose in the parent
                prot = _quat_mat(m.body_quat[a])
                pos, rot = m.body_pos[a] + prot @ pos, prot @ rot
                a = m.body_parentid[a]
            if a in level:
                leg, k = level[a]
                self._mass[leg, k] += m.body_mass[b]
                self._moment[leg, k] += m.body_mass[b] * pos
        # Homogeneous columns each body's transform maps to world: joint axis (direction),
        # first moment (mass * COM, weight mass), joint anchor (point), foot site (point; the
        # calf only).
        cols = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 4, 4))
        for leg in range(NUM_LEGS):
            for k in range(JOINTS_PER_LEG):
                j = joints[leg, k]
                cols[leg, k, :3, 0] = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
                cols[leg, k, :3, 1] = self._moment[leg, k]
                cols[leg, k, 3, 1] = self._mass[leg, k]
                cols[leg, k, :3, 2] = m.jnt_pos[j]
                cols[leg, k, 3, 2] = 1.0
            cols[leg, -1, :3, 3] = m.site_pos[sites[leg]]
            cols[leg, -1, 3, 3] = 1.0
        self._cols = cols
        # Subtree mass below (and including) each joint's body, and the sum over a joint's
        # subtree as a matrix over the joint axis.
        self._sub_mass = np.cumsum(self._mass[:, ::-1], axis=1)[:, ::-1, None].copy()
        self._subtree = np.triu(np.ones((JOINTS_PER_LEG, JOINTS_PER_LEG)))
        gravity = m.opt.gravity.copy()
        if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY:
            gravity[:] = 0.0
        # Holding torque axis . (r x (-g)) = r . ((-g) x axis); for row vectors
        # (-g) x axis = axis @ skew(-g).T.
        self._lift_t = _skew(-gravity).T
        # Homogeneous rotation [[R, 0], [0, 1]] (flattened) of a quaternion q:
        # (q outer q) @ _quat_c / |q|^2, from the quadratic form of quat_to_mat_batch
        # (symmetric in the cross terms); entry (3, 3) sums the squares, |q|^2.
        basis = np.eye(4)
        pair = basis[:, None, :] + basis[None, :, :]  # e_i + e_j
        diag = quat_to_mat_batch(basis, normalise=False)
        both = quat_to_mat_batch(pair.reshape(16, 4), normalise=False).reshape(4, 4, 3, 3)
        quat_c = np.zeros((4, 4, 4, 4))
        quat_c[:, :, :3, :3] = 0.5 * (both - diag[:, None] - diag[None, :])
        quat_c[np.arange(4), np.arange(4), :3, :3] = diag
        quat_c[np.arange(4), np.arange(4), 3, 3] = 1.0
        self._quat_c = quat_c.reshape(16, 16)

    # ------------------------------------------------------------------ update

    def update(self, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray,
               base_lin_vel: np.ndarray, base_ang_vel: np.ndarray, qd: np.ndarray,
               rows: np.ndarray | None = None) -> None:
        """Refresh the outputs of `rows` (all when None) from full-batch states.

        base_pos (N, 3) world, base_quat (N, 4) w, x, y, z (any norm > 0), q (N, 12),
        base_lin_vel (N, 3) and base_ang_vel (N, 3) in the base frame, qd (N, 12); only the
        given rows are read and written.
        """
        if rows is None:
            sel: slice | np.ndarray = slice(None)
            arrays = (base_pos, base_quat, q, base_lin_vel, base_ang_vel, qd)
        else:
            sel = np.asarray(rows, dtype=np.intp).reshape(-1)
            if sel.size == 0:
                return
            arrays = tuple(np.asarray(a)[sel] for a in
                           (base_pos, base_quat, q, base_lin_vel, base_ang_vel, qd))
        pos, quat, q, v_b, w_b, qd = (np.asarray(a, dtype=float) for a in arrays)
        k = pos.shape[0] if rows is not None else self.n
        shapes = ((pos, 3), (quat, 4), (q, NUM_JOINTS), (v_b, 3), (w_b, 3), (qd, NUM_JOINTS))
        for a, width in shapes:
            if a.shape != (k, width):
                raise ValueError(f'BatchKinematics.update: expected shape {(k, width)}, '
                                 f'got {a.shape}')

        # Base rotation from the normalised quaternion (identity under mjMINVAL in norm), as a
        # homogeneous transform without translation: the legs are evaluated relative to the
        # base origin in world axes.
        qq = (quat[:, :, None] * quat[:, None, :]).reshape(k, 16)
        norm2 = qq[:, ::5].sum(axis=1)
        if norm2.min() < _MIN_QUAT_NORM ** 2:
            small = norm2 < _MIN_QUAT_NORM ** 2
            qq[small] = _IDENTITY_QQ
            norm2[small] = 1.0
        turn = ((qq @ self._quat_c) / norm2[:, None]).reshape(k, 1, 4, 4)
        rot = turn[:, 0, :3, :3]
        # Leg bodies: transforms down each chain (k, 4 legs, 3 bodies, 4, 4).
        theta = q.reshape(k, NUM_LEGS, JOINTS_PER_LEG) - self._qpos0
        trig = np.empty((k, NUM_LEGS, JOINTS_PER_LEG, 1, 2))
        np.sin(theta, out=trig[..., 0, 0])
        np.cos(theta, out=trig[..., 0, 1])
        local = (trig @ self._local_trig + self._local_const).reshape(
            k, NUM_LEGS, JOINTS_PER_LEG, 4, 4)
        frames = np.empty_like(local)
        np.matmul(turn, local[:, :, 0], out=frames[:, :, 0])
        np.matmul(frames[:, :, 0], local[:, :, 1], out=frames[:, :, 1])
        np.matmul(frames[:, :, 1], local[:, :, 2], out=frames[:, :, 2])
        world = frames[..., :3, :] @ self._cols  # (k, 4, 3, 3, 4 columns)
        axes = world[..., 0]  # (k, 4, 3 joints, 3) world joint axes
        moments = world[..., 1]  # first moments (mass * COM) of the leg bodies
        anchors = world[..., 2]  # joint anchors
        foot = world[:, :, -1, :, 3]  # (k, 4, 3) foot sites (all relative to base_pos)

        # Jacobian column j: axis_j x (foot - anchor_j).
        jac = np.swapaxes(_cross(axes, foot[:, :, None, :] - anchors), -1, -2)
        # Free joint: linear velocity in world, angular velocity in the base frame.
        base_vel = np.concatenate((v_b[:, None], w_b[:, None]), axis=1) @ np.swapaxes(
            rot, 1, 2)  # (k, 2, 3): world linear, world angular
        vel = (_cross(base_vel[:, 1, None], foot) + base_vel[:, 0, None]
               + (jac @ qd.reshape(k, NUM_LEGS, JOINTS_PER_LEG, 1))[..., 0])
        # Gravity torque holding each joint's subtree: axis . ((S - M anchor) x (-g)), with
        # S the subtree's first moment and M its mass.
        lever = self._subtree @ moments - self._sub_mass * anchors
        gravity = (lever * (axes @ self._lift_t)).sum(axis=-1)
        foot = foot + pos[:, None]

        self.rot[sel] = rot
        self.rpy[sel] = mat_to_rpy_batch(rot)
        self.foot_pos[sel] = foot
        self.foot_vel[sel] = vel
        self.leg_jac[sel] = jac
        self.leg_gravity[sel] = gravity
