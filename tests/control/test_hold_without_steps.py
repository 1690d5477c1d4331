"""With a velocity command but no footstep actions the robot stands over its support."""

from __future__ import annotations

from gaitnet_control.controller import Controller, ControllerConfig
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np


def test_no_footsteps_means_no_drift_off_the_support() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    ctrl = Controller()
    ctrl.set_command(np.array([0.2, 0.1, 0.0]))
    start = None
    for _ in range(5000):  # 1 s stand-up and settle, then 4 s in WALK without actions
        state = sim.state()
        sim.step(ctrl.step(state))
        if start is None and ctrl.mode.value == 'WALK':
            start = state.base_pos.copy()
    end = sim.state()
    assert ctrl.mode.value == 'WALK'
    assert end.base_pos[2] > 0.25
    limit = ControllerConfig().support_lead_limit
    assert np.hypot(*(end.base_pos[:2] - start[:2])) < limit + 0.03
