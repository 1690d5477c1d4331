"""Convex MPC on hand-worked cases: weight split at rest, friction pyramid, swing legs."""

from __future__ import annotations

import dataclasses

from gaitnet_control.config import ControllerConfig
from gaitnet_control.kinematics import Kinematics
from gaitnet_control.mpc import GRAVITY, NX, ConvexMpc, MpcConfig, MpcProblem
import numpy as np
import pytest


def mpc_config(**changes) -> MpcConfig:
    """The controller's MPC configuration (ControllerConfig's defaults), with `changes`."""
    return dataclasses.replace(ControllerConfig(mpc_prepare_solvers=False).mpc_config(),
                               **changes)


@pytest.fixture(scope='module')
def rigid_body():
    return Kinematics().rigid_body


def _problem(rb, contact: np.ndarray, lin_vel=(0.0, 0.0, 0.0),
             ref_vel=(0.0, 0.0, 0.0)) -> MpcProblem:
    h = contact.shape[0]
    base = np.array([0.0, 0.0, 0.28])
    com = base + rb.com_offset_base
    feet = base + rb.stand_foot_base
    feet[:, 2] = 0.023
    x_ref = np.zeros((h, NX))
    x_ref[:, 3:6] = com
    x_ref[:, 9:12] = ref_vel
    return MpcProblem(rpy=np.zeros(3), com_pos=com, ang_vel=np.zeros(3),
                      lin_vel=np.array(lin_vel), foot_pos=np.repeat(feet[None], h, axis=0),
                      contact=contact, x_ref=x_ref, rot=np.eye(3),
                      com_traj=np.repeat(com[None], h, axis=0))


def test_four_legs_at_rest_carry_the_weight(rigid_body) -> None:
    cfg = mpc_config()
    mpc = ConvexMpc(cfg, rigid_body.mass, rigid_body.inertia_base)
    res = mpc.solve(_problem(rigid_body, np.ones((cfg.horizon, 4), dtype=bool)))
    assert res.solved
    f0 = res.forces[0]
    weight = rigid_body.mass * GRAVITY
    assert f0[:, 2].sum() == pytest.approx(weight, rel=0.01)
    assert np.all(np.abs(f0[:, :2]) < 1.0)  # N: no horizontal push at rest
    assert np.all(f0[:, 2] > 0.2 * weight / 4)  # every foot carries a share


def test_swing_legs_get_zero_force_and_return_to_stance(rigid_body) -> None:
    cfg = mpc_config()
    mpc = ConvexMpc(cfg, rigid_body.mass, rigid_body.inertia_base)
    contact = np.ones((cfg.horizon, 4), dtype=bool)
    contact[:4, 0] = False  # FL swings for the first four steps
    contact[:6, 3] = False  # RR for six
    res = mpc.solve(_problem(rigid_body, contact))
    assert res.solved
    assert np.all(res.forces[~contact] == 0.0)
    assert np.all(res.forces[4:, 0, 2] > 1.0)  # FL back in stance
    assert res.forces[0, :, 2].sum() == pytest.approx(rigid_body.mass * GRAVITY, rel=0.05)


def test_friction_pyramid_and_force_bounds(rigid_body) -> None:
    cfg = mpc_config(mu=0.3, f_max=60.0)
    mpc = ConvexMpc(cfg, rigid_body.mass, rigid_body.inertia_base)
    contact = np.ones((cfg.horizon, 4), dtype=bool)
    # Moving fast backwards with a forward reference: the MPC wants large +x forces.
    res = mpc.solve(_problem(rigid_body, contact, lin_vel=(-1.0, 0.5, 0.0),
                             ref_vel=(1.0, 0.0, 0.0)))
    assert res.solved
    f = res.forces
    tol = 1e-2 * cfg.f_max
    assert np.all(np.abs(f[..., 0]) <= cfg.mu * f[..., 2] + tol)
    assert np.all(np.abs(f[..., 1]) <= cfg.mu * f[..., 2] + tol)
    assert np.all(f[..., 2] <= cfg.f_max + tol)
    assert np.all(f[..., 2] >= cfg.f_min - tol)
    # The pyramid is active somewhere: the request exceeds what friction allows.
    assert np.max(np.abs(f[..., 0]) / np.maximum(f[..., 2], 1e-6)) > 0.9 * cfg.mu


def test_no_stance_leg_gives_zero_forces(rigid_body) -> None:
    cfg = mpc_config(horizon=4)
    mpc = ConvexMpc(cfg, rigid_body.mass, rigid_body.inertia_base)
    res = mpc.solve(_problem(rigid_body, np.zeros((4, 4), dtype=bool)))
    assert np.all(res.forces == 0.0)


def test_solver_slots_are_reused(rigid_body) -> None:
    cfg = mpc_config(solver='osqp')
    mpc = ConvexMpc(cfg, rigid_body.mass, rigid_body.inertia_base)
    contact = np.ones((cfg.horizon, 4), dtype=bool)
    mpc.solve(_problem(rigid_body, contact))
    slot = mpc._slots[contact.sum() * 3]
    res = mpc.solve(_problem(rigid_body, contact))
    assert mpc._slots[contact.sum() * 3] is slot
    assert res.iterations <= 25  # warm-started from the identical problem
