"""The named episode protocols (gaitnet_sim.protocol): the thesis code's termination
thresholds and reset randomisation, applied to the sim, deterministic per seed."""

from __future__ import annotations

import math

from gaitnet_common.constants import FOOT_RADIUS, STAND_JOINT_POS
from gaitnet_sim import terminations
from gaitnet_sim.protocol import EXTENDED, PROJECT, THESIS, protocol
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np
import pytest


def tilted_gravity(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.sin(a), 0.0, -math.cos(a)]])


def codes(cfg: terminations.TerminationConfig, tilt_deg: float = 0.0, z: float = 0.28,
          foot_z: float = 0.0) -> str | None:
    code = terminations.check_batch(cfg, np.array([False]), np.array([[0.0, 0.0, z]]),
                                    tilted_gravity(tilt_deg), np.full((1, 4), foot_z),
                                    np.array([False]), np.array([False]))[0]
    return terminations.termination_of(code).reason


def test_thesis_thresholds() -> None:
    t = THESIS.termination
    assert codes(t, tilt_deg=19.5) is None
    assert codes(t, tilt_deg=20.5) == terminations.BAD_ORIENTATION
    assert codes(t, z=0.151) is None and codes(t, z=0.149) == terminations.ROOT_HEIGHT
    assert codes(t, foot_z=-0.049) is None
    assert codes(t, foot_z=-0.051) == terminations.FOOT_IN_VOID
    # the project's earlier protocol is more lenient on all three
    p = PROJECT.termination
    assert codes(p, tilt_deg=50.0) is None and codes(p, z=0.13) is None
    assert codes(p, foot_z=-0.04) is None
    with pytest.raises(ValueError, match='unknown protocol'):
        protocol('easy')
    # the extended block keeps the thesis' terminations and reset under its own name
    assert protocol('extended') is EXTENDED and EXTENDED.name == 'extended'
    assert EXTENDED.termination == THESIS.termination
    assert (EXTENDED.init_xy_range, EXTENDED.init_joint_scale) == (
        THESIS.init_xy_range, THESIS.init_joint_scale)


def test_thesis_reset_jitter_is_seeded_and_in_range() -> None:
    terrain = TerrainConfig(kind='strip', void_density=0.2, seed=0)
    plain = Go1Sim(PROJECT.apply(SimConfig(terrain=terrain)))
    sim = Go1Sim(THESIS.apply(SimConfig(terrain=terrain)))
    home = plain.reset(seed=4)
    seen = []
    for seed in (4, 5, 6, 4):
        s = sim.reset(seed=seed)
        dxy = s.base_pos[:2] - home.base_pos[:2]
        assert np.all(np.abs(dxy) <= 0.1) and np.any(dxy != 0.0)
        stand = np.array(STAND_JOINT_POS)
        nonzero = np.abs(stand) > 1e-9
        ratio = s.q[nonzero] / stand[nonzero]
        assert np.all((ratio >= 0.45) & (ratio <= 0.55)), ratio
        assert np.allclose(s.base_quat, [1.0, 0.0, 0.0, 0.0])  # yaw 0, as the evaluation
        # the lowest foot starts just above the platform: the base is raised, not sunk
        lowest = s.base_pos[2] + s.foot_pos_base[:, 2].min() - FOOT_RADIUS
        assert 0.0 < lowest < 0.01, lowest
        seen.append((tuple(s.base_pos), tuple(s.q)))
    assert seen[0] == seen[3] and seen[0] != seen[1]  # per seed, deterministic


def test_sim_node_parameters_name_the_protocol() -> None:
    params = dict(p.split(':=') for p in THESIS.sim_params())
    assert float(params['termination.max_tilt']) == pytest.approx(math.radians(20))
    assert float(params['termination.min_base_height']) == 0.15
    assert params['init_joint_scale'] == '[0.45, 0.55]'
    assert THESIS.to_dict()['foot_void_z'] == pytest.approx(-0.05)
