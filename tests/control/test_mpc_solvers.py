"""QP solvers of the convex MPC on >= 1,000 QPs recorded from closed-loop episodes.

The fixture runs the sim + controller + scripted planner (bench/mpc_episodes.py: diagonal
and single-leg patterns, flat ground and the void strip, forward, turning and lateral
commands) and captures every MpcProblem handed to ConvexMpc.solve. Each episode's sequence
is replayed through fresh ConvexMpc instances, so OSQP sees the warm starts it had there.

Tolerances and why:
- OSQP runs with eps_abs = eps_rel = 1e-4 and no polishing, so its solution is within
  about 1e-4 (relative) of optimal and may break a row by up to eps_abs + eps_rel |Ax|
  (~0.02 N at 150 N; 0.008 N measured). DAQP stops at the exact active-set optimum
  (primal tolerance 1e-6).
- Objective: f_daqp <= f_osqp + 1e-6 |f_osqp| (DAQP may only lose what OSQP gains by its
  row violations; measured 3e-8) and f_osqp - f_daqp <= 1e-3 |f_osqp| (10 x OSQP's eps;
  measured 9e-5).
- Forces: for a convex QP with optimum x*, any feasible x has f(x) - f(x*) >= d^T P d / 2
  (d = x - x*). So the P-norm of the OSQP-DAQP difference must stay within the objective
  gap plus a slack for OSQP's infeasibility: d^T P d / 2 <= gap + 1e-4 |f_osqp| + 1e-9.
  The Euclidean force difference is not bounded tightly by OSQP's tolerance: P's weakest
  directions carry only the force regularisation alpha = 1e-5 / N^2, where an objective
  error of 1e-5 moves a force by ~1 N. Measured: first-step forces differ by 0.13 N
  median, 2.3 N p99, 6.3 N max; the test allows a 0.5 N median and 10 N at most (a tenth of
  the robot's weight on one foot would be ~30 N).
- Constraints on the DAQP solution hold to 1e-8 N (measured 2e-14).
"""

from __future__ import annotations

import dataclasses

from gaitnet_control.controller import ControllerConfig
from gaitnet_control.kinematics import Kinematics
from gaitnet_control.mpc import (
    GRAVITY,
    NU,
    NX,
    SOLVERS,
    ConvexMpc,
    MpcConfig,
    MpcProblem,
    friction_rows,
    skew,
    solve_many,
)
import numpy as np
import pytest

from bench.mpc_episodes import all_problems, record_mpc_problems


@pytest.fixture(scope='module')
def recorded():
    episodes = record_mpc_problems()
    assert sum(len(r.problems) for r in episodes) >= 1000
    return episodes


@pytest.fixture(scope='module')
def model():
    rb = Kinematics().rigid_body
    return ControllerConfig().mpc_config(), rb.mass, rb.inertia_base


@pytest.fixture(scope='module')
def replayed(recorded, model):
    """(P, q, mask, OSQP result, DAQP result) for every recorded problem."""
    cfg, mass, inertia = model
    out = []
    for ep in recorded:
        osqp_mpc = ConvexMpc(dataclasses.replace(cfg, solver='osqp'), mass, inertia)
        daqp_mpc = ConvexMpc(dataclasses.replace(cfg, solver='daqp'), mass, inertia)
        for p in ep.problems:
            p_mat, q_vec, mask = osqp_mpc.build(p)
            out.append((p_mat, q_vec, mask, osqp_mpc.solve(p), daqp_mpc.solve(p)))
    return out


def _reference_build(cfg: MpcConfig, mass: float, inertia: np.ndarray, p: MpcProblem):
    """The condensed QP by its definition: discretised A, B and powers of A over the horizon."""
    h, dt = cfg.horizon, cfg.dt
    cy, sy = np.cos(p.rpy[2]), np.sin(p.rpy[2])
    a_c = np.zeros((NX, NX))
    a_c[0:3, 6:9] = [[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]]
    a_c[3:6, 9:12] = np.eye(3)
    a_c[11, 12] = 1.0
    a_d = np.eye(NX) + a_c * dt + a_c @ a_c * (0.5 * dt * dt)
    inv_i = np.linalg.inv(p.rot @ inertia @ p.rot.T)
    b_c = np.zeros((h, NX, NU))
    lever = skew(p.foot_pos - p.com_traj[:, None])
    b_c[:, 6:9] = (inv_i @ lever).transpose(0, 2, 1, 3).reshape(h, 3, NU)
    b_c[:, 9:12] = np.tile(np.eye(3) / mass, (1, 4))
    b_d = b_c * dt + (a_c @ b_c) * (0.5 * dt * dt)
    powers = [np.linalg.matrix_power(a_d, i) for i in range(h + 1)]
    bqp = np.zeros((h * NX, h * NU))
    for k in range(h):
        for j in range(k + 1):
            bqp[k * NX:(k + 1) * NX, j * NU:(j + 1) * NU] = powers[k - j] @ b_d[j]
    x0 = np.concatenate([p.rpy, p.com_pos, p.ang_vel, p.lin_vel, [-GRAVITY]])
    x_ref = np.array(p.x_ref, dtype=float)
    x_ref[:, 12] = -GRAVITY
    err = (np.array([powers[k + 1] @ x0 for k in range(h)]) - x_ref).reshape(-1)
    q_diag = np.tile(np.append(cfg.weights, 0.0), h)
    u_ref = np.zeros((h, 4, 3))
    u_ref[..., 2] = mass * GRAVITY / np.maximum(p.contact.sum(1, keepdims=True), 1) * p.contact
    mask = np.repeat(p.contact.reshape(-1), 3)
    bqp = bqp[:, mask]
    p_mat = bqp.T @ (q_diag[:, None] * bqp) + cfg.alpha * np.eye(bqp.shape[1])
    q_vec = bqp.T @ (q_diag * err) - cfg.alpha * u_ref.reshape(-1)[mask]
    return p_mat, q_vec, mask


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(ValueError, match='choices: osqp, daqp'):
        dataclasses.replace(ControllerConfig(mpc_prepare_solvers=False).mpc_config(),
                            solver='cvxopt')
    with pytest.raises(ValueError, match='mpc_solver must be one of osqp, daqp'):
        ControllerConfig(mpc_solver='cvxopt', mpc_prepare_solvers=False)
    assert SOLVERS == ('osqp', 'daqp')


def test_recording_covers_the_gaits(recorded) -> None:
    stance_counts = {int(c) for p in all_problems(recorded) for c in p.contact.sum(axis=1)}
    assert {2, 3, 4} <= stance_counts  # diagonal pairs, single-leg swings, all four down
    assert {r.episode.terrain for r in recorded} == {'flat', 'strip'}


def test_closed_form_build_matches_the_definition(recorded, model) -> None:
    cfg, mass, inertia = model
    mpc = ConvexMpc(cfg, mass, inertia)
    for p in all_problems(recorded)[::10]:
        p_mat, q_vec, mask = mpc.build(p)
        p_ref, q_ref, mask_ref = _reference_build(cfg, mass, inertia, p)
        np.testing.assert_array_equal(mask, mask_ref)
        np.testing.assert_allclose(p_mat, p_ref, rtol=0, atol=1e-10 * np.abs(p_ref).max())
        np.testing.assert_allclose(q_vec, q_ref, rtol=0, atol=1e-10 * np.abs(q_ref).max())


def test_daqp_agrees_with_osqp(replayed, model) -> None:
    cfg = model[0]
    rows = friction_rows(cfg.mu)
    f0_diff = []
    assert len(replayed) >= 1000
    for p_mat, q_vec, mask, res_o, res_d in replayed:
        assert res_d.solved, res_d.status
        assert res_o.solved, res_o.status
        x_o, x_d = res_o.forces.reshape(-1)[mask], res_d.forces.reshape(-1)[mask]
        if x_o.size == 0:
            continue
        f_o = 0.5 * x_o @ p_mat @ x_o + q_vec @ x_o
        f_d = 0.5 * x_d @ p_mat @ x_d + q_vec @ x_d
        gap = f_o - f_d
        assert gap >= -1e-6 * abs(f_o)
        assert gap <= 1e-3 * abs(f_o)
        d = x_o - x_d
        assert 0.5 * d @ p_mat @ d <= gap + 1e-4 * abs(f_o) + 1e-9
        g = x_d.reshape(-1, 3) @ rows.T
        assert np.all(g[:, :4] <= 1e-8)
        assert np.all(g[:, 4] <= cfg.f_max + 1e-8) and np.all(g[:, 4] >= cfg.f_min - 1e-8)
        assert np.all(res_d.forces.reshape(-1)[~mask] == 0.0)  # swing feet
        f0_diff.append(np.abs(res_o.forces[0] - res_d.forces[0]).max())
    assert np.median(f0_diff) <= 0.5
    assert np.max(f0_diff) <= 10.0


@pytest.mark.parametrize('solver', SOLVERS)
def test_solve_many_equals_separate_solves(recorded, model, solver) -> None:
    cfg, mass, inertia = model
    cfg = dataclasses.replace(cfg, solver=solver)
    # 64 robots, each following one episode from its own offset, for 5 rounds.
    seqs = [ep.problems[k * 7:] for ep in recorded for k in range(13)][:64]
    assert len(seqs) == 64
    alone = [ConvexMpc(cfg, mass, inertia) for _ in seqs]
    batched = [ConvexMpc(cfg, mass, inertia) for _ in seqs]
    for step in range(5):
        problems = [s[step] for s in seqs]
        ref = [m.solve(p) for m, p in zip(alone, problems, strict=True)]
        got = solve_many(batched, problems)
        for a, b in zip(ref, got, strict=True):
            np.testing.assert_array_equal(a.forces, b.forces)
            assert (a.solved, a.status, a.iterations) == (b.solved, b.status, b.iterations)


def test_solve_many_refuses_mismatched_inputs(model) -> None:
    cfg, mass, inertia = model
    mpcs = [ConvexMpc(cfg, mass, inertia), ConvexMpc(dataclasses.replace(cfg, mu=0.3), mass,
                                                     inertia)]
    with pytest.raises(ValueError, match='one config and model'):
        solve_many(mpcs, [None, None])
    with pytest.raises(ValueError, match='2 ConvexMpc instances for 1 problems'):
        solve_many(mpcs, [None])
    assert solve_many([], []) == []


def test_daqp_failure_falls_back_to_the_static_split(model) -> None:
    cfg, mass, inertia = model
    mpc = ConvexMpc(dataclasses.replace(cfg, solver='daqp', daqp_iter_limit=1), mass, inertia)
    h = cfg.horizon
    contact = np.ones((h, 4), dtype=bool)
    feet = np.array([[0.19, 0.13, 0.0], [0.19, -0.13, 0.0], [-0.19, 0.13, 0.0],
                     [-0.19, -0.13, 0.0]])
    com = np.array([0.0, 0.0, 0.28])
    x_ref = np.zeros((h, NX))
    x_ref[:, 3:6] = com
    x_ref[:, 9] = 3.0  # a forward push far beyond the friction pyramid: many rows active
    p = MpcProblem(rpy=np.zeros(3), com_pos=com, ang_vel=np.zeros(3),
                   lin_vel=np.array([-1.0, 0.5, 0.0]), foot_pos=np.repeat(feet[None], h, 0),
                   contact=contact, x_ref=x_ref, rot=np.eye(3),
                   com_traj=np.repeat(com[None], h, 0))
    res = mpc.solve(p)
    assert not res.solved and 'exitflag' in res.status
    np.testing.assert_allclose(res.forces[..., 2], mass * GRAVITY / 4)
    assert np.all(res.forces[..., :2] == 0.0)
    good = ConvexMpc(dataclasses.replace(cfg, solver='daqp'), mass, inertia).solve(p)
    assert good.solved and good.iterations > 1


def test_swing_rows_do_not_count_for_the_unconstrained_shortcut(model) -> None:
    """With f_min > 0 a swing foot's zero force is below its fz row; only stance rows decide
    whether the unconstrained minimiser is taken (alone and in a batch)."""
    cfg, mass, inertia = model
    h = cfg.horizon
    contact = np.ones((h, 4), dtype=bool)
    contact[:4, 0] = False  # FR swings over the first 4 steps
    feet = np.array([[0.19, 0.13, 0.0], [0.19, -0.13, 0.0], [-0.19, 0.13, 0.0],
                     [-0.19, -0.13, 0.0]])
    com = np.array([0.0, 0.0, 0.28])
    x_ref = np.zeros((h, NX))
    x_ref[:, 3:6] = com
    p = MpcProblem(rpy=np.zeros(3), com_pos=com, ang_vel=np.zeros(3), lin_vel=np.zeros(3),
                   foot_pos=np.repeat(feet[None], h, 0), contact=contact, x_ref=x_ref,
                   rot=np.eye(3), com_traj=np.repeat(com[None], h, 0))
    free = ConvexMpc(dataclasses.replace(cfg, solver='daqp', f_min=0.0), mass, inertia).solve(p)
    assert free.status == 'solved (unconstrained)'
    assert free.forces[..., 2][contact].min() > 5.0  # every stance row holds at f_min = 5 N
    cfg5 = dataclasses.replace(cfg, solver='daqp', f_min=5.0)
    mpcs = [ConvexMpc(cfg5, mass, inertia) for _ in range(3)]
    for res in [mpcs[0].solve(p)] + solve_many(mpcs, [p, p, p]):
        assert (res.solved, res.status, res.iterations) == (True, 'solved (unconstrained)', 0)
        np.testing.assert_array_equal(res.forces, free.forces)
