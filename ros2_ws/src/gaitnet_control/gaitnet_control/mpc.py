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
stance force: friction pyramid |fx|, |fy| <= mu fz and f_min <= fz <= f_max.

Condensing in closed form. The continuous A is nilpotent (A^3 = 0, and A^2 B = 0), so
A_d^m = I + m dt A + (m dt)^2 / 2 A^2 and block (k, j) of Bqp is
dt B_j + dt^2 (k - j + 1/2) A B_j. Only the rows of the attitude and angular velocity
depend on the problem (through W_j = I_world^-1 [r_j]x), the position and velocity rows are
constants, so with a diagonal Q the Hessian is

    P = S2 * (W^T Rz Q_rpy Rz^T W) + S0 * (W^T Q_w W) + const

with S2, S0 and const fixed by the horizon (elementwise products over 12 x 12 blocks).
`build_batch` evaluates this for M problems at once over (M, ...) stacks; `build` is its
M = 1 case reduced to the stance variables.

Solvers (MpcConfig.solver):
- 'osqp': OSQP on the sparse form; one solver per problem size (the sparsity pattern
  depends only on the number of stance forces), warm-started from its previous solution.
- 'daqp': the dense dual active-set solver DAQP on the least-distance form: P = L L^T
  (LAPACK), u = L^T x + L^-1 q, so the QP becomes min |u|^2 / 2 subject to the friction and
  force rows mapped through L^-T. When the unconstrained minimiser already satisfies every
  row it is the solution and DAQP is not called. DAQP starts cold: a warm start from the
  previous solve's active set shifted one horizon step was measured slower on recorded
  episodes (p90 of the solve 5.4 vs 1.9 ms). DAQP stops at its exact active-set optimum
  (primal tolerance 1e-6), tighter than OSQP's eps = 1e-4. Each robot's ConvexMpc keeps
  no DAQP state between solves, so a solve depends only on its problem.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import time

import daqp
from gaitnet_common.constants import NUM_LEGS
import numpy as np
import osqp
from scipy import sparse
from scipy.linalg import lapack

NX = 13  # state size
NU = 3 * NUM_LEGS  # force inputs per step
GRAVITY = 9.81  # m/s^2
SOLVERS = ('osqp', 'daqp')  # the QP solvers MpcConfig.solver may name
ROWS_PER_FORCE = 5  # constraint rows per stance force: 4 friction-pyramid faces + fz bounds
DAQP_INF = 1e30  # DAQP's "no bound"
FEAS_TOL = 1e-9  # N, slack an unconstrained minimiser may have on a row and still be taken


@dataclass
class MpcConfig:
    """Parameters of the convex MPC. The controller's fields have no defaults here: they come
    from ControllerConfig (its mpc_config()), the one place of their defaults and ranges;
    the solver settings below are the MPC's own."""

    horizon: int  # steps
    dt: float  # s per step (the controller's MPC period)
    weights: tuple[float, ...]  # state weights [roll, pitch, yaw, x, y, z, wx, wy, wz, v]
    alpha: float  # force regularisation weight, per N^2
    mu: float  # friction coefficient of the pyramid
    f_min: float  # N, minimum normal force of a stance foot
    f_max: float  # N, maximum normal force of a stance foot
    solver: str  # QP solver, one of SOLVERS (see the module docstring)
    eps: float = 1e-4  # OSQP absolute and relative tolerance
    max_iter: int = 400  # OSQP iteration limit
    rho: float = 0.01  # OSQP initial ADMM step (measured: fewer iterations than 0.1 here)
    daqp_iter_limit: int = 1000  # DAQP active-set iteration limit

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
    solved: bool  # False when the solver did not converge (forces are then a static split)
    status: str  # the solver's status text
    iterations: int
    build_ms: float  # time to build the condensed QP (solve_many: the batch's share)
    solve_ms: float  # time in the solver (OSQP: update + solve; DAQP: factor + solve)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices of a stack of vectors (..., 3) -> (..., 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def friction_rows(mu: float) -> np.ndarray:
    """The 5 x 3 constraint rows of one force: 4 pyramid faces (<= 0) and fz (in bounds)."""
    return np.array([[1.0, 0, -mu], [-1.0, 0, -mu], [0, 1.0, -mu], [0, -1.0, -mu],
                     [0, 0, 1.0]])


class _SolverSlot:
    """An OSQP instance for one problem size with precomputed sparsity patterns."""

    def __init__(self, n: int, cfg: MpcConfig) -> None:
        self.n = n
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self.p_rows, self.p_cols = rows[order], cols[order]
        p_pattern = sparse.csc_matrix((np.ones(rows.size), (self.p_rows, self.p_cols)),
                                      shape=(n, n))
        n_f = n // 3
        a_mat = sparse.kron(sparse.eye(n_f), sparse.csc_matrix(friction_rows(cfg.mu)),
                            format='csc')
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
        self._inv_inertia_base = np.linalg.inv(self.inertia_base)
        h, dt = cfg.horizon, cfg.dt
        w = np.asarray(cfg.weights, dtype=float)
        if w.shape != (12,):
            raise ValueError(f'MpcConfig.weights needs 12 entries, got {w.size}')
        self._q_rpy, self._q_pos, self._q_w, self._q_v = w[0:3], w[3:6], w[6:9], w[9:12]
        k_idx, j_idx = np.meshgrid(np.arange(h), np.arange(h), indexing='ij')
        lower = k_idx >= j_idx
        # c[k, j] = dt^2 (k - j + 1/2) for k >= j: the A B coefficient of Bqp block (k, j).
        self._c = np.where(lower, dt * dt * (k_idx - j_idx + 0.5), 0.0)
        self._l = np.where(lower, dt, 0.0)  # the B coefficient of block (k, j)
        s2 = self._c.T @ self._c  # S2[j, l] = sum_k c[k, j] c[k, l]
        s0 = self._l.T @ self._l  # dt^2 (H - max(j, l))
        ones = np.ones((NU, NU))
        self._s2 = np.kron(s2, ones)
        self._s0 = np.kron(s0, ones)
        # Position and velocity rows: B = E / m with E = [I I I I] (3 x 12).
        e_qp_e = np.kron(np.ones((NUM_LEGS, NUM_LEGS)), np.diag(self._q_pos))
        e_qv_e = np.kron(np.ones((NUM_LEGS, NUM_LEGS)), np.diag(self._q_v))
        self._p_const = (np.kron(s2, e_qp_e) + np.kron(s0, e_qv_e)) / mass ** 2
        self._p_const[np.diag_indices(h * NU)] += cfg.alpha
        self._t = dt * np.arange(1, h + 1)  # time of x_1..x_H, s
        self._g_vec = np.array([0.0, 0.0, -GRAVITY])
        self._rows = friction_rows(cfg.mu)
        self._upper = np.array([0.0, 0.0, 0.0, 0.0, cfg.f_max])
        self._lower = np.array([-DAQP_INF] * 4 + [cfg.f_min])
        self._slots: dict[int, _SolverSlot] = {}
        self._scratch = np.empty((0, h * NU, h * NU))  # build_batch's work stack

    def prepare(self) -> None:
        """Set up what the solver needs for every problem size now, not at first use."""
        if self.cfg.solver != 'osqp':
            return
        for n in range(3, self.cfg.horizon * NU + 1, 3):
            if n not in self._slots:
                self._slots[n] = _SolverSlot(n, self.cfg)

    def build_batch(self, problems: Sequence[MpcProblem]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Full-size QPs of M problems: P (M, 12H, 12H), q (M, 12H), stance mask (M, 12H).

        Variables are ordered (step, foot, axis); swing variables are still present (the mask
        says which to keep).
        """
        h, mass = self.cfg.horizon, self.mass
        m = len(problems)
        rpy = np.array([p.rpy for p in problems], dtype=float)
        rot = np.array([p.rot for p in problems], dtype=float)
        w0 = np.array([p.ang_vel for p in problems], dtype=float)
        v0 = np.array([p.lin_vel for p in problems], dtype=float)
        p0 = np.array([p.com_pos for p in problems], dtype=float)
        contact = np.array([p.contact for p in problems], dtype=bool)
        x_ref = np.array([p.x_ref for p in problems], dtype=float)
        r = (np.array([p.foot_pos for p in problems], dtype=float)
             - np.array([p.com_traj for p in problems], dtype=float)[:, :, None, :])
        cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
        rz = np.zeros((m, 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1] = cy, -sy, sy, cy
        rz[:, 2, 2] = 1.0
        inv_inertia = rot @ self._inv_inertia_base @ rot.transpose(0, 2, 1)
        wmat = inv_inertia[:, None, None] @ skew(r)  # (M, H, 4, 3, 3): I^-1 [r]x
        wc = wmat.transpose(0, 3, 1, 2, 4).reshape(m, 3, h * NU)
        wc_t = wc.transpose(0, 2, 1)
        q_rpy_world = (rz * self._q_rpy[None, None, :]) @ rz.transpose(0, 2, 1)
        # In place, with one scratch stack kept for the largest batch so far: (M, 12H, 12H)
        # temporaries are megabytes, and fresh ones cost more in page faults than in
        # arithmetic.
        p_mat = wc_t @ (q_rpy_world @ wc)
        p_mat *= self._s2
        if self._scratch.shape[0] < m:
            self._scratch = np.empty_like(p_mat)
        scratch = self._scratch[:m]
        np.matmul(wc_t, self._q_w[None, :, None] * wc, out=scratch)
        scratch *= self._s0
        p_mat += scratch
        p_mat += self._p_const
        # Free response x_{k+1} = A_d^(k+1) x0 in closed form, and its error to the reference.
        t = self._t[None, :, None]
        rpy_rate = (rz.transpose(0, 2, 1) @ w0[:, :, None])[:, None, :, 0]  # Rz^T w
        err_rpy = (rpy[:, None] + t * rpy_rate) - x_ref[:, :, 0:3]
        err_pos = (p0[:, None] + t * v0[:, None] + 0.5 * t * t * self._g_vec) - x_ref[:, :, 3:6]
        err_w = w0[:, None] - x_ref[:, :, 6:9]
        err_v = (v0[:, None] + t * self._g_vec) - x_ref[:, :, 9:12]
        a_rpy = self._c.T @ err_rpy  # (M, H, 3): sum_k c[k, j] e_k
        a_pos = self._c.T @ err_pos
        a_w = self._l.T @ err_w
        a_v = self._l.T @ err_v
        g = (a_rpy * self._q_rpy) @ rz.transpose(0, 2, 1) + a_w * self._q_w  # (M, H, 3)
        hv = (a_pos * self._q_pos + a_v * self._q_v) / mass  # (M, H, 3)
        q_vec = (wmat.swapaxes(-1, -2) @ g[:, :, None, :, None])[..., 0] + hv[:, :, None, :]
        n_stance = np.maximum(contact.sum(axis=2, keepdims=True), 1)
        q_vec[..., 2] -= self.cfg.alpha * mass * GRAVITY / n_stance * contact
        mask = np.repeat(contact.reshape(m, h * NUM_LEGS), 3, axis=1)
        return p_mat, q_vec.reshape(m, h * NU), mask

    def build(self, p: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Condensed QP (P, q) over the stance forces and the stance-variable mask."""
        p_full, q_full, mask = self.build_batch([p])
        return _reduce(p_full[0], q_full[0], mask[0])

    def solve(self, p: MpcProblem) -> MpcResult:
        """Build and solve; on failure fall back to an equal static weight split."""
        return solve_many([self], [p])[0]

    def solve_built(self, p_full: np.ndarray, q_full: np.ndarray, mask: np.ndarray,
                    contact: np.ndarray, build_ms: float) -> MpcResult:
        """Solve one QP from build_batch (full size, with its stance mask)."""
        if self.cfg.solver == 'daqp':
            return self.solve_daqp_many(p_full[None], q_full[None], mask[None], [contact],
                                        build_ms)[0]
        t1 = time.perf_counter()
        p_mat, q_vec, mask = _reduce(p_full, q_full, mask)
        n = int(mask.sum())
        x, solved, status, iters = None, True, 'no stance forces', 0
        if n > 0:
            x, solved, status, iters = self._solve_osqp(p_mat, q_vec, n)
        return self._result(x, solved, status, iters, mask, contact, build_ms,
                            (time.perf_counter() - t1) * 1e3)

    def _result(self, x: np.ndarray | None, solved: bool, status: str, iters: int,
                mask: np.ndarray, contact: np.ndarray, build_ms: float,
                solve_ms: float) -> MpcResult:
        """The forces of a solve, or the static split where it failed or was not finite."""
        h = self.cfg.horizon
        forces = np.zeros(h * NU)
        if x is not None and solved and np.all(np.isfinite(x)):
            forces[mask] = x
        elif x is not None or not solved:
            solved = False
            n_stance = np.maximum(contact.sum(axis=1, keepdims=True), 1)
            static = np.zeros((h, NUM_LEGS, 3))
            static[..., 2] = self.mass * GRAVITY / n_stance * contact
            forces = static.reshape(-1)
        return MpcResult(forces.reshape(h, NUM_LEGS, 3), solved, status, iters, build_ms,
                         solve_ms)

    def _solve_osqp(self, p_mat: np.ndarray, q_vec: np.ndarray,
                    n: int) -> tuple[np.ndarray, bool, str, int]:
        slot = self._slots.get(n)
        if slot is None:
            slot = self._slots[n] = _SolverSlot(n, self.cfg)
        slot.solver.update(Px=p_mat[slot.p_rows, slot.p_cols], q=q_vec)
        res = slot.solver.solve(raise_error=False)
        solved = res.info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                         osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        if not (solved and np.all(np.isfinite(res.x))):
            slot.solver.warm_start(x=np.zeros(n), y=np.zeros(5 * n // 3))
        return res.x, solved, str(res.info.status), int(res.info.iter)

    def _factor(self, p_mat: np.ndarray, q_vec: np.ndarray
                ) -> tuple[np.ndarray | None, np.ndarray, str]:
        """Cholesky factor of P and the unconstrained minimiser -P^-1 q (None on failure)."""
        chol, info = lapack.dpotrf(p_mat, lower=1, clean=1)
        if info != 0:
            return None, q_vec, f'Hessian not positive definite (dpotrf {info})'
        return chol, -lapack.dpotrs(chol, q_vec, lower=1)[0], ''

    def _solve_ld(self, chol: np.ndarray, x_unc: np.ndarray,
                  rows_x: np.ndarray) -> tuple[np.ndarray, bool, str, int]:
        """DAQP on the least-distance form: x = x_unc + L^-T u, rows G L^-T u + G x_unc."""
        n = x_unc.size
        n_f = n // 3
        linv_t = lapack.dtrtri(chol, lower=1)[0].T  # L^-T, rows by variable
        by_var = linv_t.reshape(n_f, 3, n)
        m_rows = (self._rows @ by_var).reshape(n_f * ROWS_PER_FORCE, n)
        upper = (self._upper - rows_x).reshape(-1)
        lower = (self._lower - rows_x).reshape(-1)
        lower[np.tile(self._lower <= -DAQP_INF, n_f)] = -DAQP_INF
        u, _, exitflag, info = daqp.solve(None, np.zeros(n), m_rows, upper, lower,
                                          eps_prox=0, iter_limit=self.cfg.daqp_iter_limit)
        iters = int(info['iterations'])
        if exitflag < 1:
            return np.zeros(n), False, f'daqp exitflag {exitflag}', iters
        return x_unc + linv_t @ u, True, 'solved', iters

    def solve_daqp_many(self, p_full: np.ndarray, q_full: np.ndarray, mask: np.ndarray,
                        contacts: Sequence[np.ndarray], build_ms: float) -> list[MpcResult]:
        """DAQP over M QPs from build_batch: factor each, test every unconstrained
        minimiser against its rows in one array operation, and run DAQP only where one
        breaks a row. Robot i's result is the one `solve_built` gives it alone."""
        m = len(contacts)
        n_full = q_full.shape[1]
        factors: list[np.ndarray | None] = [None] * m
        statuses = [''] * m
        x_all = np.zeros((m, n_full))
        solve_ms = np.zeros(m)
        for i in range(m):
            t0 = time.perf_counter()
            idx = np.flatnonzero(mask[i])
            if idx.size:
                factors[i], x, statuses[i] = self._factor(p_full[i][idx][:, idx], q_full[i][idx])
                if factors[i] is not None:
                    x_all[i, idx] = x
            solve_ms[i] = time.perf_counter() - t0
        t0 = time.perf_counter()
        # (M, 4H, 5) rows of every force (0 for swing feet, whose rows do not count: a swing
        # force of 0 is below an f_min > 0); einsum, not BLAS, so that a robot's rows do not
        # depend on the batch.
        rows_x = np.einsum('mfa,ra->mfr', x_all.reshape(m, -1, 3), self._rows)
        swing = ~mask[:, ::3, None]
        ok = np.all(swing | ((rows_x <= self._upper + FEAS_TOL)
                             & (rows_x >= self._lower - FEAS_TOL)), axis=(1, 2))
        shared = (time.perf_counter() - t0) / m
        out = []
        for i in range(m):
            t0 = time.perf_counter()
            idx = np.flatnonzero(mask[i])
            x, solved, status, iters = None, True, 'no stance forces', 0
            if idx.size:
                if factors[i] is None:
                    solved, status = False, statuses[i]
                elif ok[i]:
                    x, status = x_all[i, idx], 'solved (unconstrained)'
                else:
                    x, solved, status, iters = self._solve_ld(
                        factors[i], x_all[i, idx], rows_x[i][mask[i, ::3]])
            ms = (solve_ms[i] + shared + time.perf_counter() - t0) * 1e3
            out.append(self._result(x, solved, status, iters, mask[i], contacts[i], build_ms,
                                    ms))
        return out


def _reduce(p_full: np.ndarray, q_full: np.ndarray,
            mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    idx = np.flatnonzero(mask)
    return p_full[np.ix_(idx, idx)], q_full[idx], mask


def solve_many(mpcs: Sequence[ConvexMpc], problems: Sequence[MpcProblem]) -> list[MpcResult]:
    """Solve one problem per robot, each with its own ConvexMpc (its own warm starts).

    The QPs are built in one batched `build_batch` (by the first ConvexMpc: all must share
    the model and the config) and solved robot by robot; the results equal those of separate
    `mpcs[i].solve(problems[i])` calls. Each result's build_ms is the batch's share.
    """
    if len(mpcs) != len(problems):
        raise ValueError(f'{len(mpcs)} ConvexMpc instances for {len(problems)} problems')
    if not mpcs:
        return []
    first = mpcs[0]
    for m in mpcs[1:]:
        if m.cfg != first.cfg or m.mass != first.mass or not np.array_equal(
                m.inertia_base, first.inertia_base):
            raise ValueError('solve_many needs ConvexMpc instances of one config and model')
    t0 = time.perf_counter()
    p_full, q_full, mask = first.build_batch(problems)
    build_ms = (time.perf_counter() - t0) * 1e3 / len(problems)
    contacts = [prob.contact for prob in problems]
    if first.cfg.solver == 'daqp':  # no solver state: one ConvexMpc solves them all
        return first.solve_daqp_many(p_full, q_full, mask, contacts, build_ms)
    return [m.solve_built(p_full[i], q_full[i], mask[i], c, build_ms)
            for i, (m, c) in enumerate(zip(mpcs, contacts, strict=True))]
