"""The in-process closed loop: per-tick call order, episode figures, failures."""

from __future__ import annotations

from typing import Any

from gaitnet_control.batch_controller import BatchController
from gaitnet_control.controller import Controller
from gaitnet_planner.scripted_policy import ScriptedPolicy
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terminations import TerminationConfig
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_training.loop import run_episode
from gaitnet_training.rollout import Rollout
import pytest


class Recorder:
    """Wraps an object and logs the names of the methods called on it."""

    def __init__(self, target: Any, name: str, log: list[str]) -> None:
        self._target, self._name, self._log = target, name, log

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._target, attr)
        if not callable(value):
            return value

        def call(*args: Any, **kwargs: Any) -> Any:
            self._log.append(f'{self._name}.{attr}')
            return value(*args, **kwargs)
        return call


@pytest.fixture(scope='module')
def sim() -> Go1Sim:
    return Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip', void_density=0.1)))


@pytest.fixture(scope='module')
def controller() -> Controller:
    return Controller()


def test_tick_order_matches_the_lockstep_graph(sim: Go1Sim, controller: Controller,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The engine's stages in the graph's order: per tick, state (read), ctrl.step
    (control), at a planner tick the height map, status, decision and action, then the
    physics step and the termination check (on the state after it, which physics reads in
    its step loop: reading changes nothing)."""
    log: list[str] = []
    calls = [(Rollout, '', s) for s in ('read', 'control', 'physics', 'terminate', 'heightmap',
                                        'submit')]
    calls += [(BatchController, 'ctrl.', s) for s in ('set_command', 'step', 'update_heightmap',
                                                      'status', 'submit_action')]
    for cls, prefix, name in calls:
        def wrapped(self: Any, *args: Any, _run: Any = getattr(cls, name),
                    _name: str = prefix + name, **kwargs: Any) -> Any:
            log.append(_name)
            return _run(self, *args, **kwargs)
        monkeypatch.setattr(cls, name, wrapped)
    policy = Recorder(ScriptedPolicy(), 'policy', log)
    run_episode(sim, controller, policy, 0.1, seed=1, duration=0.081)
    start = log.index('read')
    assert 'ctrl.set_command' in log[:start] and 'policy.reset' in log[:start]
    planner = ['heightmap', 'ctrl.update_heightmap', 'ctrl.status', 'policy.decide', 'submit',
               'ctrl.submit_action']
    expected = ['read', 'control', 'ctrl.step']
    for k in range(81):
        expected += planner if k % 40 == 0 else []
        expected += ['physics', 'terminate']  # physics reads the new state
        expected += ['control', 'ctrl.step'] if k < 80 else []  # nothing after the last tick
    ticks = [e for e in log[start:] if e in set(expected)]
    assert ticks == expected


def test_scripted_episode_walks_forward(sim: Go1Sim, controller: Controller) -> None:
    r = run_episode(sim, controller, ScriptedPolicy(), 0.15, seed=3, duration=3.0)
    assert r.survived and r.reason == 'time_out'
    assert r.ticks == 3000 and abs(r.time - 3.0) < 1e-6
    assert 0.9 < r.walk_start < 1.1  # STANDUP + STAND before WALK
    assert r.rejected_not_walking == 25  # one decision per 40 ticks before WALK
    assert r.decisions == 75
    assert r.steps >= 6 and len(r.swings) >= 6
    assert all(0.1 <= d <= 0.3 for d in r.swing_durations)
    assert r.distance > 0.1 and 0.05 < r.mean_speed < 0.3
    assert len(r.landing_errors) == len(r.swings)
    assert r.trajectory is None and r.realtime_factor > 0.0


def test_episode_is_deterministic_and_records(sim: Go1Sim, controller: Controller) -> None:
    a = run_episode(sim, Controller(), ScriptedPolicy(), 0.1, seed=5, duration=1.5,
                    record=True, record_every=50)
    b = run_episode(sim, Controller(), ScriptedPolicy(), 0.1, seed=5, duration=1.5)
    assert a.distance == b.distance and a.swings == b.swings and a.steps == b.steps
    assert a.trajectory is not None and a.trajectory.shape == (30, sim.model.nq)
    assert a.trajectory_dt == pytest.approx(0.05)


@pytest.mark.parametrize(('termination', 'reason'), [
    ({'min_base_height': 0.4}, 'root_height_below_minimum'),
    ({'out_of_bounds_buffer': 0.6}, 'terrain_out_of_bounds'),
])
def test_failure_reasons_are_recorded(controller: Controller, termination: dict[str, float],
                                      reason: str) -> None:
    # Thresholds that fire at once: the loop stops, records the reason, and (for the
    # strip's out-of-bounds, a time-out for training) counts the episode as a failure.
    cfg = SimConfig(terrain=TerrainConfig(kind='strip'),
                    termination=TerminationConfig(**termination))
    r = run_episode(Go1Sim(cfg), controller, ScriptedPolicy(), 0.1, seed=0, duration=1.0)
    assert not r.survived and r.reason == reason
    assert r.ticks == 1 and r.decisions == 1 and r.rejected_not_walking == 1 and r.steps == 0


def test_bad_command_is_an_error(sim: Go1Sim, controller: Controller) -> None:
    with pytest.raises(ValueError):
        run_episode(sim, controller, ScriptedPolicy(), [0.1, 0.0], seed=0, duration=0.1)
