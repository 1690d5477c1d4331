"""Termination terms fire on the situations they name, failures before time-outs."""

from __future__ import annotations

from pathlib import Path

from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terminations import TerminationConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np
import pytest


def strip_sim(**kwargs: object) -> Go1Sim:
    return Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip', void_density=0.4, seed=11),
                            **kwargs))


def void_cell_centre(sim: Go1Sim) -> tuple[float, float]:
    """Centre of the first hole after the platform."""
    i, j = np.argwhere(~sim.terrain.solid)[0]
    return sim.terrain.cell_center(int(i), int(j))


def test_fresh_episode_is_running() -> None:
    term = strip_sim().termination()
    assert not term.done and term.reason is None


def test_foot_pushed_into_a_void_triggers_foot_in_void() -> None:
    sim = strip_sim()
    hx, hy = void_cell_centre(sim)
    fl = sim.state().foot_pos_base[0]
    # Put the FL foot centre over the hole, 5 cm below the surface.
    sim.data.qpos[0:3] = (hx - fl[0], hy - fl[1], -0.05 - fl[2])
    sim.forward()
    assert sim.data.site_xpos[sim.index.foot_sites[0], 2] == pytest.approx(-0.05)
    term = sim.termination()
    assert term.terminated and not term.time_out and term.reason == 'foot_in_void'


def test_foot_resting_on_solid_ground_does_not_trigger() -> None:
    sim = strip_sim()
    sim.data.qpos[2] -= 0.02  # feet 2 cm into the platform
    sim.forward()
    assert not sim.termination().done


def test_robot_walking_off_the_strip_side_falls_into_the_void() -> None:
    sim = strip_sim()
    sim.data.qpos[1] = 0.75  # beside the strip, over the void, damping only
    sim.forward()
    reasons = []
    for _ in range(500):
        sim.step()
        reasons.append(sim.termination().reason)
    assert 'foot_in_void' in reasons
    assert reasons[0] is None


def test_bad_orientation() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    roll = 1.2
    sim.data.qpos[2] = 0.6
    sim.data.qpos[3:7] = (np.cos(roll / 2), np.sin(roll / 2), 0, 0)
    sim.forward()
    assert sim.termination().reason == 'bad_orientation'
    roll = 0.8
    sim.data.qpos[3:7] = (np.cos(roll / 2), np.sin(roll / 2), 0, 0)
    sim.forward()
    assert not sim.termination().done


def test_root_height_below_minimum() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    sim.data.qpos[:] = sim.model.key('down').qpos
    sim.data.qpos[2] = 0.1
    sim.forward()
    assert sim.data.site_xpos[sim.index.foot_sites, 2].min() > 0.0
    term = sim.termination()
    assert term.terminated and term.reason == 'root_height_below_minimum'


def test_time_out_is_not_a_failure() -> None:
    sim = strip_sim(episode_duration=0.01)
    for _ in range(9):
        sim.step()
    assert not sim.termination().done
    sim.step()
    term = sim.termination()
    assert term.time_out and not term.terminated and term.reason == 'time_out'


def test_out_of_bounds_is_a_time_out_and_failures_win() -> None:
    sim = strip_sim()
    sim.data.qpos[0:3] = (6.3, 0.0, 1.0)  # past the end of the strip, in the air
    sim.forward()
    term = sim.termination()
    assert term.time_out and not term.terminated and term.reason == 'terrain_out_of_bounds'
    sim.data.qpos[2] = 0.05  # also below the minimum height and feet below the surface
    sim.forward()
    assert sim.termination().terminated


def test_disabled_terms_do_not_fire() -> None:
    cfg = TerminationConfig(enabled=('time_out',))
    sim = strip_sim(termination=cfg)
    sim.data.qpos[0:3] = (6.3, 0.0, 0.05)
    sim.forward()
    assert not sim.termination().done
    with pytest.raises(ValueError, match='unknown termination'):
        TerminationConfig(enabled=('falling',)).validate()


def test_physics_blow_up_is_reported_not_hidden(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the cwd
    sim = strip_sim()
    sim.data.qvel[6] = 1e12  # MuJoCo rejects this and resets the data by itself
    sim.step()
    term = sim.termination()
    assert sim.unstable and term.terminated and term.reason == 'physics_unstable'
    sim.reset()
    assert not sim.unstable and not sim.termination().done
