"""Scripted planner: sequences, footholds that follow the command, void avoidance."""

from __future__ import annotations

from types import SimpleNamespace

from gaitnet_common.constants import FL, FOOT_RADIUS, FR, NOMINAL_FOOT_XY, RL, RR
from gaitnet_common.types import HeightMap, RobotState
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner, heightmap_void_query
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


def _standing(shift: dict[int, float] | None = None, body_back: float = 0.0,
              time: float = 0.0) -> RobotState:
    """Feet at their nominal spots (base frame), foot l moved by shift[l] in x; the whole
    stance moved forward by body_back (the body behind its feet)."""
    s = _state()
    s.time = time
    for leg in range(4):
        s.foot_pos_base[leg] = [NOMINAL_FOOT_XY[leg][0] + body_back + (shift or {}).get(leg, 0.0),
                                NOMINAL_FOOT_XY[leg][1], -0.28]
    return s


def test_free_steps_the_leg_that_lags_most() -> None:
    p = ScriptedPlanner(ScriptedConfig(pattern='free', raibert_gain=0.0))
    u = np.array([0.1, 0.0, 0.0])
    assert p(_standing({FR: -0.08}), u, _status()).leg == FR
    p.reset()
    assert p(_standing({RL: -0.08}), u, _status()).leg == RL
    # Faster commands, shorter swings.
    p.reset()
    slow = p(_standing(), np.array([0.05, 0.0, 0.0]), _status()).duration
    p.reset()
    fast = p(_standing(), np.array([0.2, 0.0, 0.0]), _status()).duration
    assert fast < slow <= 0.24


def test_free_waits_with_a_leg_whose_lift_off_would_tip_the_body() -> None:
    # The body 8 cm behind its feet: lifting a hind leg leaves the base ~4.5 cm outside
    # the other three feet's triangle, so the lagging RL leg gives way to a front leg.
    p = ScriptedPlanner(ScriptedConfig(pattern='free', raibert_gain=0.0))
    u = np.array([0.1, 0.0, 0.0])
    action = p(_standing({RL: -0.08}, body_back=0.08), u, _status())
    assert action.leg in (FL, FR)


def test_free_lifts_the_diagonal_partner_late_in_a_swing() -> None:
    cfg = ScriptedConfig(pattern='free', raibert_gain=0.0)
    u = np.array([0.1, 0.0, 0.0])
    p = ScriptedPlanner(cfg)
    first = p(_standing({FL: -0.1, RR: -0.06}), u, _status())
    assert first.leg == FL
    swing_fl = (True, False, False, False)
    # Early in FL's swing: wait; past free_overlap_phase: RR (its partner, lagging most).
    assert p(_standing({RR: -0.06}, time=0.04), u, _status(swing_fl)).is_noop
    late = cfg.free_overlap_phase * first.duration + 0.01
    assert p(_standing({RR: -0.06}, time=late), u, _status(swing_fl)).leg == RR
    # Not when another leg lags more than the partner, and never a third leg.
    p = ScriptedPlanner(cfg)
    p(_standing({FL: -0.1}), u, _status())
    assert p(_standing({FR: -0.08, RR: -0.03}, time=late), u, _status(swing_fl)).is_noop
    assert p(_standing(time=late), u, _status((True, False, False, True))).is_noop
