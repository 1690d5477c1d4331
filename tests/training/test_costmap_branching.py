"""Branching rollouts from one saved sim + controller state (collect_costmaps snapshots)."""

from __future__ import annotations

import collect_costmaps as cc
from gaitnet_control.controller import Controller
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np
import pytest
import train_costmap as tc


@pytest.fixture(scope='module')
def root() -> tuple[Go1Sim, Controller, cc.Node, cc.Args]:
    args = cc.Args(swing_duration=0.2, settle=0.05, root_settle=0.05)
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    ctrl = Controller()
    st = cc.SearchState(0, np.random.default_rng(0))
    return sim, ctrl, cc.new_root(sim, ctrl, st, args), args


def test_rollout_repeats_from_a_snapshot(root) -> None:
    sim, ctrl, node, args = root
    a = cc.rollout(sim, ctrl, node.snap, node.u, 0, 0.075, 0.0, args, True)
    cc.rollout(sim, ctrl, node.snap, node.u, 3, -0.15, 0.15, args, False)  # another branch
    b = cc.rollout(sim, ctrl, node.snap, node.u, 0, 0.075, 0.0, args, True)
    assert not a.failed and not b.failed
    # the shared OSQP solvers are reset on restore: a branch repeats (to rounding; without
    # the reset the warm starts left by other branches change the factors by ~1%)
    np.testing.assert_allclose(a.factors, b.factors, rtol=1e-8)
    np.testing.assert_allclose(a.end.physics, b.end.physics, rtol=1e-8, atol=1e-10)
    assert a.factors[5] > 0.0  # COM inside the support polygon after a normal step


def test_snapshot_restores_state(root) -> None:
    sim, ctrl, node, _ = root
    cc.restore(sim, ctrl, node.snap)
    s1 = sim.state()
    assert ctrl.mode.value == 'WALK' and not ctrl.legs.in_swing().any()
    for _ in range(30):
        sim.step(ctrl.step(sim.state()))
    cc.restore(sim, ctrl, node.snap)
    s2 = sim.state()
    assert s2.tick == s1.tick
    np.testing.assert_array_equal(s1.base_pos, s2.base_pos)
    np.testing.assert_array_equal(s1.foot_pos_base, s2.foot_pos_base)


def test_mirror_is_an_involution_with_swapped_legs() -> None:
    rng = np.random.default_rng(0)
    xc = rng.normal(size=(3, 18)).astype(np.float32)
    maps = rng.uniform(size=(3, 4, 5, 5)).astype(np.float32)
    mx, mm = tc.mirror(xc, maps)
    x2, m2 = tc.mirror(mx, mm)
    np.testing.assert_array_equal(x2, xc)
    np.testing.assert_array_equal(m2, maps)
    np.testing.assert_array_equal(mx[:, 0:2], xc[:, 2:4] * [1, -1])  # FL <- mirrored FR
    np.testing.assert_array_equal(mm[:, 0], maps[:, 1, :, ::-1])  # and its map, dy flipped
    np.testing.assert_array_equal(mx[:, 15:18], xc[:, 15:18] * [1, -1, -1])  # u
