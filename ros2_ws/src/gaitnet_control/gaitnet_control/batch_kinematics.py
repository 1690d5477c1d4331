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
site_pos, body_mass, body_ipos, opt.gravity and its disable flag).

Method. A hinge turning by t = qpos - qpos0 moves its body by a transform that is affine in
(sin t, cos t) (Rodrigues), so a leg's transforms, relative to the trunk, are linear in the 27
products of (1, sin t, cos t) over its three joints; so are the foot site, its derivatives in
the joints (the Jacobian: the derivative of such a product is again one) and in base
rotations (for the foot velocity), and the derivative of the leg's first moment of mass,
whose component along -g is the gravity torque of each joint. All four legs of
all robots then take one matrix product with constants built here, one rotation into world
per robot, and a few elementwise operations.

Frames: world (z up) unless a name says otherwise; `rot` rotates base-frame vectors into
world. The free joint's velocity is linear in world and angular in the base frame, as in
MuJoCo's qvel.
"""

from __future__ import annotations

import itertools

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
_IDENTITY_QQ = np.outer([1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]).reshape(16)
_RPY_Y = np.array([7, 6, 3])  # atan2 numerators: R21 (roll), R20 (replaced), R10 (yaw)
_RPY_X = np.array([8, 8, 0])  # denominators: R22, R22, R00
_TERMS = 3 ** JOINTS_PER_LEG  # products of (1, sin, cos) over a leg's joints
# Vectors per leg of the linear map, each a 3-vector in the trunk frame: foot site (1), its
# derivatives in the leg joints (the Jacobian columns, 3) and in base rotations about the
# base axes (3), derivatives of the leg's first moment of mass in the leg joints (3).
_FOOT, _JAC, _SPIN, _DMOM, _VECS = 0, 1, 4, 7, 10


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
    flat = np.asarray(rot, dtype=float).reshape(-1, 9)
    return _rpy(flat[:, _RPY_Y], flat[:, _RPY_X])


def _rpy(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw from (R21, R20, R10) and (R22, R22, R00), each (M, 3)."""
    out = np.arctan2(num, den)
    np.negative(np.arcsin(np.minimum(np.maximum(num[:, 1], -1.0), 1.0)), out=out[:, 1])
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


_SKEW = np.array([_skew(e).reshape(9) for e in np.eye(3)])  # w @ _SKEW = skew(w), flattened


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _derivative(coef: np.ndarray, joint: int) -> np.ndarray:
    """Coefficients (3, 3, 3, ...) over the products of (1, sin t_j, cos t_j) of a function's
    derivative in t_joint: d sin = cos, d cos = -sin, d 1 = 0."""
    c = np.moveaxis(coef, joint, 0)
    out = np.zeros_like(c)
    out[2] = c[1]
    out[1] = -c[2]
    return np.moveaxis(out, 0, joint)


def _rowwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for rows a (k, m) and b (m, p), or a (l, k, m) and b (l, m, p), each row's
    result independent of k (a BLAS product's rounding depends on the matrix size, so a
    robot's outputs would depend on the batch it is in; einsum's own loops do not)."""
    if b.ndim == 3:
        return np.einsum('lkm,lmp->lkp', a, b)
    return np.einsum('km,mp->kp', a, b)


class BatchKinematics:
    """Forward kinematics, Jacobians and leg gravity torques of N Go1 robots, vectorised.

    Outputs (row i = robot i), written in place by update() for the rows it is given:
    rot (N, 3, 3), rpy (N, 3), foot_pos (N, 4, 3), foot_vel (N, 4, 3),
    leg_jac (N, 4, 3, 3) (column k: joint k of the leg), leg_gravity (N, 4, 3).
    update() reuses work arrays per row count: one instance serves one thread.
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
        sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in FOOT_NAMES]
        self._qpos0 = m.qpos0[m.jnt_qposadr[joints]]  # (4, 3)

        # Mass and first moment (mass * centre of mass, in the jointed body's frame) of each
        # leg body together with the jointless bodies that move rigidly with it.
        level = {int(chain[leg, k]): (leg, k) for leg in range(NUM_LEGS)
                 for k in range(JOINTS_PER_LEG)}
        mass = np.zeros((NUM_LEGS, JOINTS_PER_LEG))
        moment = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 3))
        for b in range(1, m.nbody):
            pos, a = m.body_ipos[b].copy(), b
            while m.body_jntnum[a] == 0 and a != 0:  # rigidly attached: pose in the parent
                pos = m.body_pos[a] + _quat_mat(m.body_quat[a]) @ pos
                a = m.body_parentid[a]
            if a in level:
                leg, k = level[a]
                mass[leg, k] += m.body_mass[b]
                moment[leg, k] += m.body_mass[b] * pos

        # Per joint, the homogeneous transform from the parent's frame to the body's frame
        # after the hinge turns by t about `axis` through the anchor `p` (body frame):
        # R = Bq (I + sin(t) K + (1 - cos(t)) K^2) (K = skew(axis), Bq the body's quat in its
        # parent) and origin body_pos + Bq p - R p: T = T[0] + sin(t) T[1] + cos(t) T[2].
        local = np.zeros((NUM_LEGS, JOINTS_PER_LEG, 3, 4, 4))
        for leg, k in itertools.product(range(NUM_LEGS), range(JOINTS_PER_LEG)):
            b, j = chain[leg, k], joints[leg, k]
            bq = _quat_mat(m.body_quat[b])
            skew = _skew(m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j]))
            bk, bk2 = bq @ skew, bq @ skew @ skew
            p = m.jnt_pos[j]
            local[leg, k, 0, :3, :3] = bq + bk2
            local[leg, k, 0, :3, 3] = m.body_pos[b] - bk2 @ p
            local[leg, k, 0, 3, 3] = 1.0
            local[leg, k, 1, :3, :3] = bk
            local[leg, k, 1, :3, 3] = -bk @ p
            local[leg, k, 2, :3, :3] = -bk2
            local[leg, k, 2, :3, 3] = bk2 @ p
        # Coefficients over the 27 products (a, b, c) of the leg's transforms (trunk frame) and
        # of its foot site and first moment of mass (3-vectors, trunk frame).
        foot = np.zeros((NUM_LEGS, 3, 3, 3, 3))
        first = np.zeros((NUM_LEGS, 3, 3, 3, 3))
        for leg, (a, b, c) in itertools.product(range(NUM_LEGS),
                                                itertools.product(range(3), repeat=3)):
            t0 = local[leg, 0, a]
            t1 = t0 @ local[leg, 1, b]
            t2 = t1 @ local[leg, 2, c]
            foot[leg, a, b, c] = t2[:3] @ np.append(m.site_pos[sites[leg]], 1.0)
            first[leg, a, b, c] = t2[:3] @ np.append(moment[leg, 2], mass[leg, 2])
            if c == 0:  # (a, b, 1): the thigh, which does not depend on the calf joint
                first[leg, a, b, c] += t1[:3] @ np.append(moment[leg, 1], mass[leg, 1])
                if b == 0:
                    first[leg, a, b, c] += t0[:3] @ np.append(moment[leg, 0], mass[leg, 0])
        coef = np.zeros((NUM_LEGS, 3, 3, 3, _VECS, 3))  # (leg, a, b, c, vector, xyz)
        coef[..., _FOOT, :] = foot
        for j in range(JOINTS_PER_LEG):
            coef[..., _JAC + j, :] = _derivative(foot, j + 1)
            coef[..., _DMOM + j, :] = _derivative(first, j + 1)
        for i, axis in enumerate(np.eye(3)):
            coef[..., _SPIN + i, :] = np.cross(axis, foot)
        self._coef = coef.reshape(NUM_LEGS, _TERMS, _VECS * 3)
        gravity = m.opt.gravity.copy()
        if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY:
            gravity[:] = 0.0
        # Rotation matrix of a quaternion q, with the row (-g)^T R below it (flattened (4, 3);
        # the holding torque of joint j is (-g)^T R d(first moment)/dt_j), then the entries
        # R21, R20, R10 and R22, R22, R00 that roll, pitch and yaw read, each times |q|^2:
        # (q outer q) @ _quat_c, from the quadratic form of quat_to_mat_batch (symmetric in
        # the cross terms); the last column is |q|^2.
        basis = np.eye(4)
        pair = basis[:, None, :] + basis[None, :, :]  # e_i + e_j
        diag = quat_to_mat_batch(basis, normalise=False)
        both = quat_to_mat_batch(pair.reshape(16, 4), normalise=False).reshape(4, 4, 3, 3)
        quat_c = np.zeros((4, 4, 4, 3))
        quat_c[:, :, :3] = 0.5 * (both - diag[:, None] - diag[None, :])
        quat_c[np.arange(4), np.arange(4), :3] = diag
        quat_c[:, :, 3] = np.einsum('i,abij->abj', -gravity, quat_c[:, :, :3])
        flat = quat_c.reshape(16, 12)
        self._quat_c = np.concatenate(
            (flat, flat[:, _RPY_Y], flat[:, _RPY_X], np.eye(4).reshape(16, 1)), axis=1)
        self._turns_joints = bool(np.any(self._qpos0 != 0.0))
        self._scratch: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._all_rows = np.arange(self.n)

    def _buffers(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Work arrays for k rows: (1, sin, cos) of each joint, legs first; the base-frame
        vectors of each robot; the joint and base angular velocities that weigh the foot's
        derivatives."""
        if k not in self._scratch:
            trig = np.empty((NUM_LEGS, k, JOINTS_PER_LEG, 3))
            trig[..., 0] = 1.0
            self._scratch[k] = (trig, np.empty((k, NUM_LEGS * _VECS + 1, 3)),
                                np.empty((k, NUM_LEGS, _DMOM - _JAC, 1)))
        return self._scratch[k]

    # ------------------------------------------------------------------ update

    def update(self, base_pos: np.ndarray, base_quat: np.ndarray, q: np.ndarray,
               base_lin_vel: np.ndarray, base_ang_vel: np.ndarray, qd: np.ndarray,
               rows: np.ndarray | None = None) -> None:
        """Refresh the outputs of `rows` (all when None) from full-batch states.

        base_pos (N, 3) world, base_quat (N, 4) w, x, y, z (any norm > 0), q (N, 12),
        base_lin_vel (N, 3) and base_ang_vel (N, 3) in the base frame, qd (N, 12); rows:
        indices or an (N,) bool mask. Only the given rows are read and written.
        """
        if rows is None:
            sel: slice | np.ndarray = slice(None)
            arrays = (base_pos, base_quat, q, base_lin_vel, base_ang_vel, qd)
        else:
            sel = np.asarray(rows)
            if sel.dtype == bool:
                if sel.shape != (self.n,):
                    raise ValueError(f'BatchKinematics.update: a row mask needs shape '
                                     f'({self.n},), got {sel.shape}')
                sel = np.flatnonzero(sel)
            sel = sel.astype(np.intp, copy=False).reshape(-1)
            if sel.size == 0:
                return
            arrays = (base_pos, base_quat, q, base_lin_vel, base_ang_vel, qd)
            if sel.size == self.n and (sel == self._all_rows).all():
                sel = slice(None)
            else:
                arrays = tuple(np.asarray(a)[sel] for a in arrays)
        pos, quat, q, v_b, w_b, qd = (np.asarray(a, dtype=float) for a in arrays)
        k = self.n if isinstance(sel, slice) else sel.size
        shapes = ((pos, 3), (quat, 4), (q, NUM_JOINTS), (v_b, 3), (w_b, 3), (qd, NUM_JOINTS))
        for a, width in shapes:
            if a.shape != (k, width):
                raise ValueError(f'BatchKinematics.update: expected shape {(k, width)}, '
                                 f'got {a.shape}')

        trig, body, rates = self._buffers(k)
        # Base rotation from the normalised quaternion (identity under mjMINVAL in norm), and
        # below it the row (-g)^T R that turns a base-frame vector into its component along -g.
        qq = (quat[:, :, None] * quat[:, None, :]).reshape(k, 16)
        # (k, 19): R row-major, the row, angles, each * |q|^2; then |q|^2
        scaled = _rowwise(qq, self._quat_c)
        if scaled[:, -1].min() < _MIN_QUAT_NORM ** 2:
            qq[scaled[:, -1] < _MIN_QUAT_NORM ** 2] = _IDENTITY_QQ
            scaled = _rowwise(qq, self._quat_c)
        flat = scaled / scaled[:, -1:]
        turn = flat[:, :12].reshape(k, 4, 3)
        rot = turn[:, :3]
        # Legs, trunk frame: products of (1, sin, cos) over each leg's joints (legs first),
        # then the linear map to foot sites, Jacobian columns and moment derivatives.
        theta = q.reshape(k, NUM_LEGS, JOINTS_PER_LEG)
        if self._turns_joints:
            theta = theta - self._qpos0
        theta = theta.transpose(1, 0, 2)
        np.sin(theta, out=trig[..., 1])
        np.cos(theta, out=trig[..., 2])
        pair = trig[:, :, 0, :, None] * trig[:, :, 1, None, :]
        terms = (pair[..., None] * trig[:, :, 2, None, None, :]).reshape(NUM_LEGS, k, _TERMS)
        vecs = _rowwise(terms, self._coef)  # (4, k, 10 vectors * 3 xyz)
        # Into world: the 40 leg vectors of each robot and its base velocity in one product.
        body[:, :-1].reshape(k, NUM_LEGS, _VECS, 3)[:] = vecs.reshape(
            NUM_LEGS, k, _VECS, 3).transpose(1, 0, 2, 3)
        body[:, -1] = v_b
        world = body @ turn.transpose(0, 2, 1)  # (k, 41, 3 xyz + lift)
        legs = world[:, :-1].reshape(k, NUM_LEGS, _VECS, 4)
        foot = legs[:, :, _FOOT, :3]  # (k, 4, 3) foot sites relative to base_pos
        # Foot velocity: base linear (world) + the foot's derivatives in the leg joints and
        # the base rotations, weighed by qd and the base angular velocity.
        rates[:, :, :JOINTS_PER_LEG, 0] = qd.reshape(k, NUM_LEGS, JOINTS_PER_LEG)
        rates[:, :, JOINTS_PER_LEG:, 0] = w_b[:, None]
        vel = world[:, -1, None, :3] + (legs[:, :, _JAC:_DMOM, :3] * rates).sum(axis=2)
        gravity = legs[:, :, _DMOM:, 3]  # (k, 4, 3)

        self.rot[sel] = rot
        self.rpy[sel] = _rpy(flat[:, 12:15], flat[:, 15:18])
        self.foot_pos[sel] = foot + pos[:, None]
        self.foot_vel[sel] = vel
        self.leg_jac[sel] = legs[:, :, _JAC:_SPIN, :3].transpose(0, 1, 3, 2)
        self.leg_gravity[sel] = gravity
