"""BatchController: N robots in one batch equal N separate runs, masks, snapshots, the
action rules through the batch API, and the ControllerConfig range checks."""

from __future__ import annotations

import copy
from dataclasses import dataclass
import math

from control_harness import make_sim
from gaitnet_common.types import FootstepAction, RobotState, RobotStateBatch
from gaitnet_control.batch_controller import BatchController
from gaitnet_control.config import ControllerConfig, Mode
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner
import numpy as np
import pytest

CFG = ControllerConfig(mpc_prepare_solvers=False)


@dataclass
class Spec:
    """One robot of the equivalence runs: its terrain, command, gait and faults."""

    terrain: str
    void_density: float
    seed: int
    u: tuple[float, float, float]
    pattern: str
    heights: str  # 'map': height maps at 25 Hz; 'function': the terrain's height_at
    stale_at: int = -1  # tick whose state is reported 0.3 s old (DAMPING, then STANDUP)
    nan_at: int = -1  # tick whose state holds a NaN


SPECS = (
    Spec('flat', 0.0, 0, (0.15, 0.0, 0.0), 'crawl', 'function'),
    Spec('strip', 0.2, 1, (0.1, 0.0, 0.0), 'diagonal', 'map'),
    Spec('strip', 0.1, 2, (0.05, 0.03, 0.2), 'crawl', 'map', stale_at=1700),
    Spec('flat', 0.0, 3, (0.0, 0.0, 0.3), 'diagonal', 'function', nan_at=1650),
)
TICKS = 2000  # 2 s: stand-up, stand, then 1 s of walking with swings and MPC solves


class _Robot:
    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.sim = make_sim(spec.terrain, spec.void_density, spec.seed)
        self.state = self.sim.reset(spec.seed)
        self.planner = ScriptedPlanner(ScriptedConfig(pattern=spec.pattern,
                                                      swing_duration=0.2))
        self.u = np.array(spec.u)

    def start(self, ctrl: BatchController, i: int) -> None:
        ctrl.set_command(i, self.u)
        if self.spec.heights == 'function':
            ctrl.set_height_function(i, self.sim.terrain.height_at)

    def inputs(self, ctrl: BatchController, i: int, k: int) -> tuple[RobotState, float]:
        """Planner and height-map inputs of tick k; the (possibly faulty) state and age."""
        if k % 40 == 0:
            if self.spec.heights == 'map':
                ctrl.update_heightmap(i, self.sim.heightmap())
            ctrl.submit_action(i, self.planner(self.state, self.u, ctrl.status(i)))
        state, age = self.state, 0.0
        if k == self.spec.stale_at:
            age = 0.3
        if k == self.spec.nan_at:
            state = RobotState(**{**state.__dict__, 'qd': np.full(12, np.nan)})
        return state, age


def _run(specs: tuple[Spec, ...], together: bool) -> tuple[np.ndarray, list[list[str]]]:
    """Commands (N, T, 5, 12) and mode sequences of the robots, in one batch or one by one."""
    n = len(specs)
    groups = [list(range(n))] if together else [[i] for i in range(n)]
    taus = np.zeros((n, TICKS, 5, 12))
    modes: list[list[str]] = [[] for _ in range(n)]
    for group in groups:
        robots = [_Robot(specs[i]) for i in group]
        ctrl = BatchController(len(group), CFG)
        for j, r in enumerate(robots):
            r.start(ctrl, j)
        states = RobotStateBatch.empty(len(group))
        ages = np.zeros(len(group))
        for k in range(TICKS):
            for j, r in enumerate(robots):
                state, ages[j] = r.inputs(ctrl, j, k)
                states.set_row(j, state)
            cmds = ctrl.step(states, ages)
            for j, r in enumerate(robots):
                cmd = cmds.row(j)
                taus[group[j], k] = (cmd.q, cmd.qd, cmd.kp, cmd.kd, cmd.tau)
                modes[group[j]].append(ctrl.mode_of(j).value)
                r.sim.step(cmd)
                r.state = r.sim.state()
    return taus, modes


def test_a_batch_of_four_equals_four_separate_runs() -> None:
    together, modes = _run(SPECS, together=True)
    alone, modes_alone = _run(SPECS, together=False)
    assert modes == modes_alone
    np.testing.assert_array_equal(together, alone)
    # The runs did what they were meant to exercise: two walk on, two were damped (stale,
    # NaN) and stand up again.
    assert [m[-1] for m in modes] == ['WALK', 'WALK', 'STANDUP', 'STANDUP']
    assert 'DAMPING' in modes[2] and 'DAMPING' in modes[3]
    swinging = np.abs(together[:, 1000:, 4]).max(axis=(1, 2))
    assert np.all(swinging > 0.0)


def _walking_batch(n: int) -> tuple[BatchController, list, RobotStateBatch]:
    sims = [make_sim() for _ in range(n)]
    ctrl = BatchController(n, CFG)
    states = RobotStateBatch.stack([s.reset(0) for s in sims])
    for _ in range(1100):
        cmds = ctrl.step(states)
        for i, s in enumerate(sims):
            s.step(cmds.row(i))
            states.set_row(i, s.state())
    assert all(ctrl.mode_of(i) is Mode.WALK for i in range(n))
    return ctrl, sims, states


def test_inactive_robots_are_untouched() -> None:
    ctrl, sims, states = _walking_batch(2)
    before = ctrl.snapshot(1)
    ticks = ctrl.tick.copy()
    out = ctrl.step(states, active=np.array([True, False]))
    after = ctrl.snapshot(1)
    for k, v in before.arrays.items():
        np.testing.assert_array_equal(after.arrays[k], v, err_msg=k)
    for k, v in before.leg_arrays.items():
        np.testing.assert_array_equal(after.leg_arrays[k], v, err_msg=k)
    np.testing.assert_array_equal(out.tau[1], before.arrays['cmd_tau'])
    assert (ctrl.tick - ticks).tolist() == [1, 0]


def test_snapshot_restore_reproduces_the_commands_bit_identically() -> None:
    """A snapshot taken mid-walk, restored with fresh solvers into another robot of another
    batch, steps exactly as the original continuing from the same point (whose solvers
    were fresh there too)."""
    ctrl, sims, states = _walking_batch(1)
    sim = sims[0]
    planner = ScriptedPlanner(ScriptedConfig(pattern='crawl', swing_duration=0.2))
    u = np.array([0.1, 0.0, 0.0])
    ctrl.set_command(0, u)
    for k in range(300):  # walk with swings
        if k % 40 == 0:
            ctrl.submit_action(0, planner(states.row(0), u, ctrl.status(0)))
        sim.step(ctrl.step(states).row(0))
        states.set_row(0, sim.state())
    ctrl.restore(0, ctrl.snapshot(0), fresh_solvers=True)
    snap = ctrl.copy_snapshot(ctrl.snapshot(0))
    sim_snap = sim.snapshot()
    planner_snap = copy.deepcopy(planner)  # the crawl keeps its place in the cycle

    def continue_walk(c: BatchController, i: int) -> np.ndarray:
        sim.restore(sim_snap)
        walker = copy.deepcopy(planner_snap)
        rows = RobotStateBatch.empty(c.n)
        rows.set_row(i, sim.state())
        out = []
        for k in range(300):
            if k % 40 == 0:
                c.submit_action(i, walker(rows.row(i), u, c.status(i)))
            cmd = c.step(rows, active=np.arange(c.n) == i).row(i)
            out.append(cmd.tau)
            sim.step(cmd)
            rows.set_row(i, sim.state())
        return np.array(out)

    original = continue_walk(ctrl, 0)
    solves = int(ctrl.mpc_solves[0])
    other = BatchController(3, CFG)
    other.restore(2, snap, fresh_solvers=True)
    again = continue_walk(other, 2)
    np.testing.assert_array_equal(again, original)
    assert int(other.mpc_solves[2]) == solves and other.swing_count[2].sum() > 0
    assert other.mode_of(0) is Mode.STANDUP and other.tick[0] == 0  # others untouched


def test_actions_through_the_batch_keep_their_reasons() -> None:
    ctrl, sims, states = _walking_batch(2)
    assert ctrl.submit_action(0, FootstepAction(leg=0, dx=0.02, duration=0.25))[0]
    assert ctrl.submit_action(0, FootstepAction(leg=0, duration=0.2)) == (
        False, 'leg FL is already in swing')
    assert ctrl.submit_action(0, FootstepAction(leg=3, duration=0.25))[0]
    assert ctrl.submit_action(0, FootstepAction(leg=1, duration=0.2)) == (
        False, '2 legs already in swing (max 2)')
    assert ctrl.submit_action(1, FootstepAction(leg=1, duration=0.35)) == (
        False, 'duration 0.350 s outside [0.1, 0.3] s')
    assert ctrl.submit_action(1, FootstepAction(leg=5)) == (
        False, 'leg 5 out of range (-1 = none, 0..3 = FL, FR, RL, RR)')
    assert ctrl.submit_action(1, FootstepAction()) == (True, 'no action')
    counts = ctrl.swing_count.copy()
    ctrl.step(states)
    assert ctrl.in_swing.tolist() == [[True, False, False, True], [False] * 4]
    assert (ctrl.swing_count - counts).tolist() == [[1, 0, 0, 1], [0] * 4]
    assert np.all(ctrl.swing_start_time[0, [0, 3]] == states.time[0])
    s0, s1 = ctrl.status(0), ctrl.status(1)
    assert (s0.accepted, s0.rejected, s1.accepted, s1.rejected) == (2, 2, 0, 2)
    assert 'out of range' in s1.last_reject_reason


def test_batch_inputs_are_checked() -> None:
    ctrl = BatchController(2, CFG)
    with pytest.raises(ValueError, match='the controller 2'):
        ctrl.step(RobotStateBatch.empty(3))
    with pytest.raises(ValueError, match='out of range'):
        ctrl.reset([2])
    with pytest.raises(ValueError, match='positive integer'):
        BatchController(0)
    assert not ctrl.set_command(1, np.array([math.nan, 0.0, 0.0]))
    assert ctrl.input_rejects.tolist() == [0, 1]
    cmd = ctrl.notify_stale(0, 0.3)
    assert ctrl.mode_of(0) is Mode.DAMPING and ctrl.mode_of(1) is Mode.STANDUP
    assert np.all(cmd.kd == CFG.damping_kd) and np.all(cmd.tau == 0.0)


@pytest.mark.parametrize('field, value, fragment', [
    ('torque_limit', 0.0, 'torque_limit must be a finite number > 0'),
    ('torque_limit', math.inf, 'torque_limit'),
    ('tilt_limit', math.pi, 'tilt_limit must be a finite number in (0, 3.14159)'),
    ('tilt_limit', math.nan, 'tilt_limit'),
    ('swing_kp', (1.0, -1.0, 1.0), 'swing_kp must be a finite number >= 0 (each entry)'),
    ('swing_kd', (1.0, 1.0), 'swing_kd needs 3 entries'),
    ('mpc_weights', (1.0,) * 11, 'mpc_weights needs 12 entries'),
    ('stance_hold_kp', -1.0, 'stance_hold_kp must be a finite number >= 0'),
    ('standup_duration', 0.0, 'standup_duration must be a finite number > 0'),
    ('control_dt', -0.001, 'control_dt'),
    ('mpc_period_ticks', 0, 'mpc_period_ticks must be an integer >= 1'),
    ('mpc_horizon', 2.5, 'mpc_horizon must be an integer'),
    ('max_swing_legs', 5, 'max_swing_legs must be an integer in [1, 4]'),
    ('min_stance_legs', 4, 'min_stance_legs must be an integer in [0, 3]'),
    ('max_duration', 0.05, 'max_duration must be finite and >= min_duration'),
    ('f_max', 0.0, 'f_max must be a finite number > 0'),
    ('f_min', 200.0, 'f_max must be finite and > f_min'),
    ('mu', 0.0, 'mu must be a finite number > 0'),
    ('contact_loss_replan', 1, 'contact_loss_replan must be a bool'),
    ('mpc_solver', 'nope', 'mpc_solver must be one of osqp, daqp'),
])
def test_config_fields_are_range_checked(field: str, value: object, fragment: str) -> None:
    with pytest.raises(ValueError) as err:
        ControllerConfig(**{field: value})
    assert fragment in str(err.value)


def test_the_default_config_passes_its_checks() -> None:
    cfg = ControllerConfig()
    assert cfg.mpc_config().solver == cfg.mpc_solver == 'daqp'


def test_state_batch_arrays_stay_views_of_values() -> None:
    """The controller's finite check reads RobotStateBatch.values, whose views the float
    arrays are: copies (copy, deepcopy, and the rebuild pickling uses) keep that, and
    rebinding an array is refused."""

    b = RobotStateBatch.empty(3)
    b.q[1, 2] = 5.0
    rebuild, args = b.__reduce__()
    for c in (b.copy(), copy.deepcopy(b), rebuild(*args)):
        np.testing.assert_array_equal(c.q, b.q)
        c.qd[0, 3] = np.nan
        assert not np.isfinite(c.values[0]).all() and np.isfinite(b.values[0]).all()
    with pytest.raises(AttributeError, match='view of values'):
        b.q = np.zeros((3, 12))
    nan_state = RobotStateBatch.empty(2)
    nan_state.foot_pos_base[1, 2, 0] = np.inf
    assert np.isfinite(nan_state.values.sum(axis=1)).tolist() == [True, False]
