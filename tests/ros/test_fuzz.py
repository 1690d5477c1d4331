"""The fuzz suite over real DDS (bench/fuzz.py, short): invalid messages on every topic a
node subscribes to, at 1 kHz, while sim + controller + planner run in realtime and the robot
walks. No node crashes, the robot stays up, every rejection is counted in /diagnostics by
the nodes that subscribe, the controller's command rate recovers within 1 s, and the second
publisher on the 1 kHz topics is detected."""

from __future__ import annotations

import pytest

from bench.fuzz import TOPICS, run_fuzz

PER_TOPIC = 250  # x 7 topics at 1 kHz: 1.75 s of flood


@pytest.mark.slow
def test_fuzz_flood_is_rejected_counted_and_survived(tmp_path) -> None:
    report = run_fuzz(PER_TOPIC, rate=1000.0, seed=23, log_dir=tmp_path)
    summary = report.summary()
    print(summary)
    assert all(report.sent[t] == PER_TOPIC for t in TOPICS), summary
    # every generator kind ran on every topic
    assert all(len(k) >= 2 for k in report.kinds.values()), report.kinds
    assert all(code is None for code in report.crashed.values()), summary
    assert report.min_z > 0.2, summary
    assert not report.missing(), (report.missing(), summary)
    # The controller's command rate after the flood, in sim time (commands per state: the
    # wall rate follows the machine's load). On a loaded machine the per-second share
    # swings by 2x without any flood, so the test compares 3 s windows with a margin; the
    # 1 s / 95 % criterion is reported by `python -m bench fuzz`. A flood that leaves the
    # controller slow (e.g. a log line per rejected message) fails this.
    before = report.answered(-3.0, 0.0)
    after = report.answered(report.flood_s + 1.0, report.flood_s + 4.0)
    assert after >= 0.6 * before, (before, after, summary)
    # The fuzzer was a second publisher on both 1 kHz topics: detected, counted and warned.
    ctrl, sim = report.diag['gaitnet_control'], report.diag['gaitnet_sim']
    planner = report.diag['gaitnet_planner']
    # Messages with real-looking headers reached the tick checks of every stream.
    for diag, key in ((ctrl, 'rejected_robot_state_out_of_order'),
                      (ctrl, 'rejected_robot_state_far_future'),
                      (ctrl, 'rejected_heightmap_far_future'),
                      (planner, 'rejected_planner_state_far_future'),
                      (planner, 'rejected_heightmap_out_of_order'),
                      (planner, 'rejected_controller_status_out_of_order'),
                      (planner, 'rejected_controller_status_far_future'),
                      (sim, 'rejected_joint_command_out_of_order'), (sim, 'stale_commands')):
        assert int(diag.get(key, '0')) > 0, (key, summary)
    assert int(ctrl['publishers_robot_state']) >= 2, summary
    assert int(ctrl['second_publisher_events_robot_state']) >= 1, summary
    assert int(sim['publishers_joint_command']) >= 2, summary
    assert int(sim['second_publisher_events_joint_command']) >= 1, summary
    for name in ('controller', 'sim'):
        log = (tmp_path / f'{name}.log').read_text()
        assert 'detected second_publisher' in log, name
        # one line per cause per second: far fewer lines than rejections
        assert log.count('rejected ') < 200, (name, log.count('rejected '))
