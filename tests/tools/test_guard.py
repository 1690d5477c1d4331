"""gaitnet_common.guard without ROS: counted, rate-limited rejections; height-map bounds;
/cmd_vel clamping."""

from __future__ import annotations

from gaitnet_common.guard import (
    THESIS_COMMAND_LIMITS,
    InputGuard,
    check_heightmap,
    check_limits,
    clamp_command,
    cmd_vel_problem,
)
from gaitnet_common.types import HeightMap
import numpy as np
import pytest


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_one_line_per_cause_per_second_and_every_rejection_counted() -> None:
    lines: list[str] = []
    clock = FakeClock()
    guard = InputGuard(lines.append, clock=clock)
    for _ in range(1000):
        guard.reject('heightmap', 'bad')
        clock.t += 0.001  # 1 kHz for 1 s
    guard.reject('cmd_vel', 'nan')
    assert guard.counts == {'heightmap': 1000, 'cmd_vel': 1}
    assert guard.total == 1001 and guard.last_reason == 'cmd_vel: nan'
    assert len([x for x in lines if 'heightmap' in x]) == 1
    clock.t += 1.0
    guard.reject('heightmap', 'bad')
    assert lines[-1] == 'rejected heightmap: bad (and 999 more since the last line)'


def test_wrapped_callback_never_raises() -> None:
    lines: list[str] = []
    guard = InputGuard(lines.append)

    def cb(msg: float) -> float:
        return 1.0 / msg

    wrapped = guard.wrap('robot_state', cb)
    assert wrapped(2.0) == 0.5
    assert wrapped(0.0) is None
    assert guard.counts == {'robot_state': 1} and 'ZeroDivisionError' in lines[0]


def hm(rows: int = 25, cols: int = 25, resolution: float = 0.015,
       height: float = 0.0) -> HeightMap:
    return HeightMap(heights=np.full((4, rows, cols), height, np.float32),
                     valid=np.ones((4, rows, cols), bool), centers=np.zeros((4, 2)),
                     yaw=0.0, resolution=resolution, tick=0)


@pytest.mark.parametrize('bad, why', [
    (hm(rows=10, cols=10), 'grid 10x10'),
    (hm(resolution=1e-310), 'resolution'),
    (hm(resolution=5.0), 'resolution'),
    (hm(height=1e30), 'height'),
])
def test_heightmap_bounds(bad: HeightMap, why: str) -> None:
    assert why in check_heightmap(bad, 25, 25)
    assert check_heightmap(hm(), 25, 25) == ''


def test_cmd_vel_is_clamped_to_the_thesis_ranges() -> None:
    u, changed = clamp_command(np.array([2.0, -0.1, -3.0]), THESIS_COMMAND_LIMITS)
    np.testing.assert_array_equal(u, [0.2, -0.1, -0.4])
    assert changed
    u, changed = clamp_command(np.array([0.1, 0.0, 0.2]), THESIS_COMMAND_LIMITS)
    assert not changed
    with pytest.raises(ValueError, match='cmd_vel_limits'):
        check_limits((0.2, float('nan'), 0.4), 'cmd_vel_limits')


def test_implausible_cmd_vel_is_rejected_not_clamped() -> None:
    assert cmd_vel_problem(np.array([2.0, -0.1, -3.0])) == ''  # clamped, as above
    assert cmd_vel_problem(np.array([10.0, 0.0, -10.0])) == ''
    assert 'beyond 10 m/s' in cmd_vel_problem(np.array([0.0, 1e300, 0.0]))
    assert 'beyond 10 m/s' in cmd_vel_problem(np.array([0.0, 0.0, -10.5]))
    assert 'not finite' in cmd_vel_problem(np.array([np.nan, 0.0, 0.0]))
