"""Scripted planner: sequences, footholds that follow the command, void avoidance."""

from __future__ import annotations

from types import SimpleNamespace

from gaitnet_common.constants import FL, FOOT_RADIUS, FR, NOMINAL_FOOT_XY, RL, RR
from gaitnet_common.types import HeightMap, RobotState
from gaitnet_control.scripted import ScriptedConfig, ScriptedPlanner, heightmap_void_query
import numpy as np
import pytest


def _status(in_swing=(False,) * 4, mode='WALK'):
    return SimpleNamespace(mode=mode, in_swing=np.array(in_swing))


def _state() -> RobotState:
    s = RobotState()
    s.base_pos[:] = [1.0, 0.0, 0.28]
    return s


def test_crawl_order_one_leg_at_a_time() -> None:
    p = ScriptedPlanner(ScriptedConfig(pattern='crawl'))
    u = np.zeros(3)
    legs = [p(_state(), u, _status()).leg for _ in range(4)]
    assert legs == [RL, FL, RR, FR]
    assert p(_state(), u, _status((True, False, False, False))).is_noop
    assert p(_state(), u, _status(mode='STAND')).is_noop


def test_diagonal_pairs_overlap() -> None:
    p = ScriptedPlanner(ScriptedConfig(pattern='diagonal', swing_duration=0.2))
    u = np.zeros(3)
    assert p(_state(), u, _status()).leg == FL
    assert p(_state(), u, _status((True, False, False, False))).leg == RR
    assert p(_state(), u, _status((True, False, False, True))).is_noop
    assert p(_state(), u, _status()).leg == FR


def test_footholds_follow_the_command() -> None:
    p = ScriptedPlanner(ScriptedConfig(pattern='crawl', raibert_gain=0.0))
    dx, dy = p.foothold(_state(), np.array([0.2, 0.0, 0.0]), FL)
    lead = 0.24 + 0.5 * (p.cycle_time() - 0.24)
    assert (dx, dy) == pytest.approx((0.2 * lead, 0.0))
    # Turning in place: a foothold rotated about the body centre.
    dx, dy = p.foothold(_state(), np.array([0.0, 0.0, 0.4]), FR)
    nx, ny = NOMINAL_FOOT_XY[FR]
    a = 0.4 * lead
    assert dx == pytest.approx(np.cos(a) * nx - np.sin(a) * ny - nx)
    assert dy == pytest.approx(np.sin(a) * nx + np.cos(a) * ny - ny)


def test_foothold_moves_off_a_void() -> None:
    def is_void(x, y):  # a hole covering the nominal FL foothold
        return (np.abs(np.asarray(x) - 1.19) < 0.06) & (np.abs(np.asarray(y) - 0.13) < 0.06)

    p = ScriptedPlanner(ScriptedConfig(pattern='crawl', raibert_gain=0.0), is_void)
    dx, dy = p.foothold(_state(), np.zeros(3), FL)
    x, y = 1.0 + NOMINAL_FOOT_XY[FL][0] + dx, NOMINAL_FOOT_XY[FL][1] + dy
    ang = np.linspace(0, 2 * np.pi, 16)
    r = FOOT_RADIUS + 0.009
    assert not is_void(x + r * np.cos(ang), y + r * np.sin(ang)).any()
    assert np.hypot(dx, dy) < 0.12


def test_heightmap_void_query() -> None:
    valid = np.ones((4, 5, 5), dtype=bool)
    valid[0, 2, 3] = False  # FL patch: one cell left (+y) of its centre
    centers = np.array([[0.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [-1.0, -1.0]])
    hm = HeightMap(np.zeros((4, 5, 5), np.float32), valid, centers, 0.0, 0.05)
    q = heightmap_void_query(hm)
    assert list(q(np.array([0.0, 0.0, 5.0]), np.array([0.0, 0.05, 5.0]))) == [False, True, True]
