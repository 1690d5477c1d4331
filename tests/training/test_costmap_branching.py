"""Branching rollouts from one saved sim + controller state on the collector's engine
(collect_costmaps.Collector): snapshots, repeats, batch-size independence, search states."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
import pickle

from gaitnet_training import collect_costmaps as cc
from gaitnet_training import train_costmap as tc
import numpy as np
import pytest

# The smoke run's durations: 0.1 s swings + 0.02 s settle (120 ticks per rollout).
ARGS = cc.Args(swing_duration=0.1, settle=0.02, root_settle=0.05)


@pytest.fixture(scope='module')
def batched() -> cc.Collector:
    return cc.Collector(cc.ROLLOUTS)


@pytest.fixture(scope='module')
def root(batched: cc.Collector) -> cc.Node:
    st = cc.SearchState(0, np.random.default_rng(0))
    return cc.new_root(batched, st, ARGS)


@pytest.fixture(scope='module')
def iteration(batched: cc.Collector, root: cc.Node) -> tuple:
    st = cc.SearchState(0, np.random.default_rng(0))
    return cc.run_iteration(batched, st, root, ARGS)


def nan_equal(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_array_equal(a, b)  # nan == nan for assert_array_equal


def test_batched_iteration_equals_one_robot_at_a_time(iteration, root) -> None:
    sample, best = iteration
    assert sample is not None and len(best) == ARGS.keep_best
    assert np.isfinite(sample['factors']).mean() > 0.5, 'most footsteps succeed on flat'
    one = cc.Collector(1)
    st = cc.SearchState(0, np.random.default_rng(0))
    sample1, best1 = cc.run_iteration(one, st, root, ARGS)
    assert st.rollouts == cc.ROLLOUTS
    for key in ('xc', 'factors', 'raw', 'maps'):
        nan_equal(sample[key], sample1[key])
    assert sample['fallen'] == sample1['fallen']
    assert [(c, leg) for c, _, leg in best] == [(c, leg) for c, _, leg in best1]
    for (_, a, _), (_, b, _) in zip(best, best1):
        np.testing.assert_array_equal(a.end.sim.physics, b.end.sim.physics)
        np.testing.assert_array_equal(a.end.controller.arrays['forces'],
                                      b.end.controller.arrays['forces'])


def test_rollouts_repeat_after_other_rollouts(batched, root, iteration) -> None:
    """A node's rollouts give identical factors when run again after other rollouts (here
    another node's, in the same rows and in other rows): fresh solvers on every restore."""
    sample, best = iteration
    steps = cc.grid_steps()[::10]  # 10 rollouts over all four legs
    first = batched.rollouts(root.snap, root.u, steps, ARGS)
    child = best[0][1].end
    batched.rollouts(child, root.u, cc.grid_steps()[5:25], ARGS)
    again = batched.rollouts(root.snap, root.u, steps, ARGS)
    for k, (a, b) in enumerate(zip(first, again)):
        nan_equal(a.factors, b.factors)
        leg, i, j = np.unravel_index(10 * k, (cc.NUM_LEGS, cc.GRID, cc.GRID))
        nan_equal(a.factors, sample['factors'][:, leg, i, j])  # as in the whole iteration
        if not a.failed:
            np.testing.assert_array_equal(a.end.sim.physics, b.end.sim.physics)


def test_a_rollout_measures_the_footstep(batched, root) -> None:
    steps = [(0, 0.075, 0.0), (3, -0.15, 0.15)]
    out = batched.rollouts(root.snap, root.u, steps, ARGS)
    assert not out[0].failed and not out[0].fell
    assert out[0].factors[5] > 0.0  # COM inside the support polygon after a normal step
    assert out[0].end.sim.tick == root.snap.sim.tick + 120
    assert not batched.ctrl.in_swing[0].any()


def test_a_time_out_never_ends_a_rollout(root) -> None:
    """The collector's sims have no time-out: a node past any episode length still rolls."""
    col = cc.Collector(1)
    late = cc.Snapshot(replace(root.snap.sim, tick=10**7), root.snap.controller)
    out = col.rollouts(late, root.u, [(0, 0.0, 0.0)], ARGS)
    assert not out[0].failed, col.eng.term[0]


def test_stand_repeats(batched, root) -> None:
    again = batched.stand(ARGS.root_settle)
    np.testing.assert_array_equal(again.sim.physics, root.snap.sim.physics)
    assert again.sim.tick == root.snap.sim.tick
    assert batched.ctrl.mode_of(0).value == 'WALK'


def test_search_state_round_trip(tmp_path: Path, root) -> None:
    st = cc.SearchState(0, np.random.default_rng(5), frontier=[root])
    st.collect_seconds = 12.5
    cc.save_state(tmp_path, st)
    back = cc.read_state(cc.state_path(tmp_path, 0))  # the restricted unpickler
    assert back.collect_seconds == 12.5 and back.rng.random() == st.rng.random()
    np.testing.assert_array_equal(back.frontier[0].snap.sim.physics, root.snap.sim.physics)
    assert tc.collect_seconds(cc.state_path(tmp_path, 0)) == 12.5
    resumed = cc.load_or_init_state(tmp_path, 0, cc.Args(resume=True))
    assert len(resumed.frontier) == 1


def test_resume_refuses_snapshots_of_another_form(tmp_path: Path, root) -> None:
    old = cc.Node(0, 0, -1, 0, -1, root.u, cc.Snapshot.__new__(cc.Snapshot))
    old.snap.__dict__.update(physics=root.snap.sim.physics, tick=0)  # the old layout
    (tmp_path / 'w0_state.pkl').write_bytes(pickle.dumps(
        cc.SearchState(0, np.random.default_rng(0), frontier=[old])))
    with pytest.raises(SystemExit, match='another form'):
        cc.load_or_init_state(tmp_path, 0, cc.Args(resume=True))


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
