"""gaitnet_common.guard's stream checks without ROS: tick order per input, message headers,
robot-state bounds, and the second-publisher watch."""

from __future__ import annotations

from types import SimpleNamespace

from gaitnet_common.guard import (
    STATE_MAX_ABS,
    PublisherWatch,
    TickOrder,
    check_header,
    check_state,
)
from gaitnet_common.types import RobotState


def test_tick_order_rejects_past_duplicate_and_far_future_ticks() -> None:
    order = TickOrder(max_jump=1000, resync_after=50)
    assert order.check(10) == ''  # the first tick is taken as it comes
    assert order.check(11) == ''
    assert order.check(11) == 'duplicate'
    assert order.check(3) == 'out_of_order'
    assert order.check(0) == 'out_of_order'
    assert order.check(11 + 1001) == 'far_future'
    assert order.check(11 + 1000) == ''  # at the bound: accepted
    # relative to a reference (e.g. the newest state) when that is ahead of the stream
    assert order.check(5000, ref=4500) == ''
    assert order.check(5000 + 40) == ''
    assert order.check(20000, ref=6000) == 'far_future'
    assert order.last == 5040


def test_tick_order_equal_ticks_and_resync() -> None:
    status = TickOrder(max_jump=1000, allow_equal=True)
    assert status.check(40) == '' and status.check(40) == ''  # a re-send of the same tick
    assert status.check(0) == 'out_of_order'
    # The stream moved on (this node stalled): after resync_after far-future ticks in a row,
    # each following the one before, it is followed again.
    order = TickOrder(max_jump=1000, resync_after=3)
    assert order.check(10) == ''
    assert [order.check(t) for t in (5000, 5001, 5003)] == ['far_future', 'far_future', '']
    assert order.last == 5003 and order.check(5004) == ''
    # Far ticks that do not follow each other (forged) never resync, however many.
    assert all(order.check(5004 + 10 ** 6 * k) == 'far_future' for k in range(1, 20))
    # Nor does a stream that went back (a replay): a new episode resets the order instead.
    assert all(order.check(t) == 'out_of_order' for t in range(100, 200))
    assert order.check(5005) == ''
    order.reset()
    assert order.check(0) == ''


def test_after_a_new_episode_a_stray_first_tick_cannot_capture_the_stream() -> None:
    # A new episode starts at tick 0: a replayed or forged first tick far ahead of it is
    # rejected, and the live stream from tick 0 is taken.
    order = TickOrder(max_jump=1000, resync_after=50)
    assert order.check(7000) == ''
    order.reset(start=0)
    assert order.check(10 ** 6) == 'far_future'
    assert order.check(0) == '' and order.check(1) == ''
    order.reset(start=0)
    assert order.check(1000) == ''  # at the bound: accepted
    order.reset(start=0)
    assert order.check(1001) == 'far_future'
    # a stream that moved on is still followed after resync_after far ticks in a row
    order = TickOrder(max_jump=1000, resync_after=3)
    order.reset(start=0)
    assert [order.check(t) for t in (5000, 5001, 5002)] == ['far_future', 'far_future', '']
    # at node start (the stream's start unknown) the first tick is taken as it comes
    order.reset()
    assert order.check(10 ** 6) == ''


def _header(frame: str, sec: int = 1, nanosec: int = 0) -> SimpleNamespace:
    return SimpleNamespace(frame_id=frame, stamp=SimpleNamespace(sec=sec, nanosec=nanosec))


def test_check_header() -> None:
    assert check_header(_header('odom'), ('odom',)) == ''
    assert 'frame_id' in check_header(_header('map'), ('odom',))
    assert 'stamp' in check_header(_header('odom', sec=-1), ('odom',))
    assert 'stamp' in check_header(_header('odom', nanosec=10 ** 9), ('odom',))
    assert check_header(_header(''), ('',)) == ''


def test_check_state_bounds() -> None:
    s = RobotState()
    assert check_state(s) == ''
    s.q[3] = -STATE_MAX_ABS * 10
    assert 'q' in check_state(s)
    s = RobotState()
    s.base_pos[2] = 1e300
    assert 'base_pos' in check_state(s)


def test_publisher_watch_counts_and_warns_once_per_period() -> None:
    sub = SimpleNamespace(topic_name='/gaitnet/robot_state', n=1)
    sub.get_publisher_count = lambda: sub.n
    lines: list[str] = []
    watch = PublisherWatch(sub, 'robot_state', lines.append, period=10.0)
    assert watch.check() == 1 and not lines
    sub.n = 2
    for _ in range(5):
        watch.check()
    assert watch.values() == {'publishers_robot_state': '2',
                              'second_publisher_events_robot_state': '1'}
    assert len(lines) == 1 and '2 publishers on /gaitnet/robot_state' in lines[0]
    sub.n = 1
    watch.check()
    sub.n = 3
    watch.check()
    assert watch.values()['second_publisher_events_robot_state'] == '2'


def test_publisher_watch_poll_checks_at_most_every_interval() -> None:
    sub = SimpleNamespace(topic_name='/gaitnet/robot_state', n=1, queries=0)

    def count() -> int:
        sub.queries += 1
        return sub.n

    sub.get_publisher_count = count
    now = {'t': 10.0}
    watch = PublisherWatch(sub, 'robot_state', lambda _line: None, interval=0.1,
                           clock=lambda: now['t'])
    for _ in range(1000):  # a burst of messages within one interval: one graph query
        watch.poll()
    assert sub.queries == 1
    # a second publisher for 0.3 s, between two diagnostics a second apart: seen
    sub.n = 2
    for _ in range(300):
        now['t'] += 0.001
        watch.poll()
    sub.n = 1
    now['t'] += 0.1
    watch.poll()
    assert watch.events == 1 and watch.publishers == 1
    assert sub.queries <= 6
