"""Convex MPC for stance forces on a single rigid body (Di Carlo et al., IROS 2018).

State x (13) = [roll, pitch, yaw, p (3, centre of mass, world), w (3, world), v (3, world), -g].
Inputs u = the ground reaction force on the robot at each foot, world frame (4 x 3).
The dynamics are linearised about the current attitude (ZYX Euler rates ~ Rz(yaw)^T w,
inertia rotated to world with the current rotation), discretised exactly under zero-order
hold for each step of the horizon, and condensed (states eliminated): X = Aqp x0 + Bqp U.
Force variables of feet that are in swing at a horizon step are removed before the solve,
so the QP has only stance forces. The cost is

    sum_k (x_k - xref_k)^T Q (x_k - xref_k) + alpha |u_k - uref_k|^2

where uref shares the weight equally between the stance feet (so the regulariser does not
bias the robot to sag, as the plain `alpha |u|^2` of the original does). Constraints per
stance force: friction pyramid |fx|, |fy| <= mu fz and f_min <= fz <= f_max. OSQP solves it;
one solver is kept per problem size (the sparsity pattern depends only on the number of
stance forces) and warm-started from its previous solution.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import time

from gaitnet_common.constants import NUM_LEGS
import numpy as np
import osqp
from scipy import sparse

NX = 13  # state size
NU = 3 * NUM_LEGS  # force inputs per step
GRAVITY = 9.81  # m/s^2
SOLVERS = ('osqp',)  # the QP solvers MpcConfig.solver may name


@dataclass
class MpcConfig:
    """Parameters of the convex MPC (defaults: MIT Cheetah values adapted to Go1)."""

    horizon: int = 10  # steps
    dt: float = 0.025  # s per step (the controller sets it to its MPC period)
    # State weights [roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz] (Cheetah's values).
    weights: tuple[float, ...] = (0.25, 0.25, 10.0, 2.0, 2.0, 50.0,
                                  0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
    alpha: float = 4e-5  # force regularisation weight, per N^2
    mu: float = 0.4  # friction coefficient of the pyramid
    f_min: float = 0.0  # N, minimum normal force of a stance foot
    f_max: float = 150.0  # N, maximum normal force of a stance foot
    eps: float = 1e-4  # OSQP absolute and relative tolerance
    max_iter: int = 400  # OSQP iteration limit
    rho: float = 0.01  # OSQP initial ADMM step (measured: fewer iterations than 0.1 here)
    solver: str = 'osqp'  # QP solver, one of SOLVERS

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f'MpcConfig.solver {self.solver!r} unknown; choices: '
                             f'{", ".join(SOLVERS)}')


@dataclass
class MpcProblem:
    """Inputs of one MPC solve."""

    rpy: np.ndarray  # (3,) current roll, pitch, yaw, rad
    com_pos: np.ndarray  # (3,) world, m
    ang_vel: np.ndarray  # (3,) world, rad/s
    lin_vel: np.ndarray  # (3,) world, m/s
    foot_pos: np.ndarray  # (H, 4, 3) world foot positions at each horizon step, m
    contact: np.ndarray  # (H, 4) bool, True where the foot is in stance at that step
    x_ref: np.ndarray  # (H, 13) reference state for x_1..x_H (element 12 unused)
    rot: np.ndarray  # (3, 3) current base -> world rotation
    com_traj: np.ndarray  # (H, 3) centre of mass at the start of each step (lever arms), m


@dataclass
class MpcResult:
    """Output of one MPC solve."""

    forces: np.ndarray  # (H, 4, 3) world ground reaction forces, zero for swing feet, N
    solved: bool  # False when OSQP did not converge (forces are then a static split)
    status: str  # OSQP status text
    iterations: int
    build_ms: float  # time to build the condensed QP
    solve_ms: float  # time in OSQP (update + solve)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices of a stack of vectors (..., 3) -> (..., 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


class _SolverSlot:
    """An OSQP instance for one problem size with precomputed sparsity patterns."""

    def __init__(self, n: int, cfg: MpcConfig) -> None:
        self.n = n
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self.p_rows, self.p_cols = rows[order], cols[order]
        p_pattern = sparse.csc_matrix((np.ones(rows.size), (self.p_rows, self.p_cols)),
                                      shape=(n, n))
        mu = cfg.mu
        cone = np.array([[1.0, 0, -mu], [-1.0, 0, -mu], [0, 1.0, -mu], [0, -1.0, -mu],
                         [0, 0, 1.0]])
        n_f = n // 3
        a_mat = sparse.kron(sparse.eye(n_f), sparse.csc_matrix(cone), format='csc')
        self.lower = np.tile([-np.inf, -np.inf, -np.inf, -np.inf, cfg.f_min], n_f)
        self.upper = np.tile([0.0, 0.0, 0.0, 0.0, cfg.f_max], n_f)
        self.solver = osqp.OSQP()
        self.solver.setup(p_pattern, np.zeros(n), a_mat, self.lower, self.upper,
                          verbose=False, warm_starting=True, polishing=False,
                          eps_abs=cfg.eps, eps_rel=cfg.eps, max_iter=cfg.max_iter,
                          adaptive_rho=True, check_termination=5, rho=cfg.rho)


class ConvexMpc:
    """Builds and solves the condensed stance-force QP; one instance per robot."""

    def __init__(self, cfg: MpcConfig, mass: float, inertia_base: np.ndarray) -> None:
        self.cfg = cfg
        self.mass = mass
        self.inertia_base = np.asarray(inertia_base, dtype=float)
        h = cfg.horizon
        self._q_diag = np.tile(np.append(np.asarray(cfg.weights, dtype=float), 0.0), h)
        k_idx, j_idx = np.meshgrid(np.arange(h), np.arange(h), indexing='ij')
        self._lag = k_idx - j_idx  # lag k - j of block (k, j) of Bqp
        self._lower_mask = (self._lag >= 0)[..., None, None]
        self._lag_clipped = np.clip(self._lag, 0, None)
        self._slots: dict[int, _SolverSlot] = {}

    def prepare(self) -> None:
        """Set up a solver for every possible problem size now, not at first use (~4 ms each)."""
        for n in range(3, self.cfg.horizon * NU + 1, 3):
            if n not in self._slots:
                self._slots[n] = _SolverSlot(n, self.cfg)

    def _dynamics(self, p: MpcProblem) -> tuple[np.ndarray, np.ndarray]:
        """Discrete A (13x13) and the per-step B (H, 13, 12)."""
        dt, h = self.cfg.dt, self.cfg.horizon
        yaw = p.rpy[2]
        cy, sy = np.cos(yaw), np.sin(yaw)
        rz_t = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])
        a_c = np.zeros((NX, NX))
        a_c[0:3, 6:9] = rz_t
        a_c[3:6, 9:12] = np.eye(3)
        a_c[11, 12] = 1.0
        # A is nilpotent (A^3 = 0): the exponential is exact at second order.
        a_d = np.eye(NX) + a_c * dt + a_c @ a_c * (0.5 * dt * dt)
        inertia_world = p.rot @ self.inertia_base @ p.rot.T
        inv_inertia = np.linalg.inv(inertia_world)
        r = p.foot_pos - p.com_traj[:, None, :]  # (H, 4, 3) lever arms
        b_c = np.zeros((h, NX, NU))
        b_c[:, 6:9, :] = (inv_inertia @ skew(r)).transpose(0, 2, 1, 3).reshape(h, 3, NU)
        b_c[:, 9:12, :] = np.tile(np.eye(3) / self.mass, (1, NUM_LEGS))
        # Zero-order hold: B_d = (I dt + A dt^2 / 2) B (A^2 B = 0 here).
        b_d = b_c * dt + (a_c @ b_c) * (0.5 * dt * dt)
        return a_d, b_d

    def build(self, p: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Condensed QP (P, q) over the stance forces and the stance-variable mask."""
        h = self.cfg.horizon
        a_d, b_d = self._dynamics(p)
        powers = np.empty((h + 1, NX, NX))
        powers[0] = np.eye(NX)
        for i in range(1, h + 1):  # h small matrix products
            powers[i] = powers[i - 1] @ a_d
        x0 = np.concatenate([p.rpy, p.com_pos, p.ang_vel, p.lin_vel, [-GRAVITY]])
        free = powers[1:] @ x0  # (H, 13): A^(k+1) x0
        blocks = powers[self._lag_clipped] * self._lower_mask  # (H, H, 13, 13)
        bqp = (blocks @ b_d[None]).transpose(0, 2, 1, 3).reshape(h * NX, h * NU)
        mask = np.repeat(p.contact.reshape(h * NUM_LEGS), 3)
        bqp = bqp[:, mask]
        x_ref = np.array(p.x_ref, dtype=float)
        x_ref[:, 12] = -GRAVITY
        err = (free - x_ref).reshape(-1)
        qb = self._q_diag[:, None] * bqp
        n_stance = np.maximum(p.contact.sum(axis=1, keepdims=True), 1)
        u_ref = np.zeros((h, NUM_LEGS, 3))
        u_ref[..., 2] = self.mass * GRAVITY / n_stance * p.contact
        u_ref = u_ref.reshape(-1)[mask]
        p_mat = bqp.T @ qb
        p_mat[np.diag_indices_from(p_mat)] += self.cfg.alpha
        q_vec = qb.T @ err - self.cfg.alpha * u_ref
        return p_mat, q_vec, mask

    def solve(self, p: MpcProblem) -> MpcResult:
        """Build and solve; on failure fall back to an equal static weight split."""
        h = self.cfg.horizon
        t0 = time.perf_counter()
        p_mat, q_vec, mask = self.build(p)
        t1 = time.perf_counter()
        n = int(mask.sum())
        forces = np.zeros(h * NU)
        solved, status, iters = True, 'no stance forces', 0
        if n > 0:
            slot = self._slots.get(n)
            if slot is None:
                slot = self._slots[n] = _SolverSlot(n, self.cfg)
            slot.solver.update(Px=p_mat[slot.p_rows, slot.p_cols], q=q_vec)
            res = slot.solver.solve(raise_error=False)
            status = str(res.info.status)
            iters = int(res.info.iter)
            solved = res.info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                             osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
            if solved and np.all(np.isfinite(res.x)):
                forces[mask] = res.x
            else:
                solved = False
                slot.solver.warm_start(x=np.zeros(n), y=np.zeros(5 * n // 3))
                n_stance = np.maximum(p.contact.sum(axis=1, keepdims=True), 1)
                static = np.zeros((h, NUM_LEGS, 3))
                static[..., 2] = self.mass * GRAVITY / n_stance * p.contact
                forces = static.reshape(-1)
        t2 = time.perf_counter()
        return MpcResult(forces.reshape(h, NUM_LEGS, 3), solved, status, iters,
                         (t1 - t0) * 1e3, (t2 - t1) * 1e3)


def solve_many(mpcs: Sequence[ConvexMpc], problems: Sequence[MpcProblem]) -> list[MpcResult]:
    """Solve one problem per robot, each with its own ConvexMpc (its own warm starts).

    The results equal those of separate `mpcs[i].solve(problems[i])` calls.
    """
    return [m.solve(p) for m, p in zip(mpcs, problems, strict=True)]
