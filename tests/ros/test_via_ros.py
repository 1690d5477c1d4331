"""`evaluate.py --via-ros`: episodes through the three-node lockstep graph agree with the
in-process loop (same survival, reason, end time, distance and step count)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from gaitnet_training import make_results
from gaitnet_training.evaluation import cli as evaluate
from gaitnet_training.results_io import provenance_tag


def test_via_ros_agrees_with_in_process(tmp_path: Path) -> None:
    # The shipped GaitNet: a learned policy with seeded cost-map noise, so the planner
    # node's seeding must match the in-process episode's too; it puts two legs in swing.
    out = tmp_path / 'via_ros'
    args = ['--via-ros', '--policy', 'gaitnet_dagger', '--void-densities', '0.1',
            '--velocities', '0.15', '--trials', '1', '--duration', '2.5', '--seed', '3',
            '--no-progress', '--out', str(out)]
    assert evaluate.main(args) == 0, (out / 'via_ros.csv').read_text()
    with (out / 'via_ros.csv').open(newline='') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1
    row = rows[0]
    assert row['agree'] == '1', row
    assert int(row['ros_steps']) > 0, 'the GaitNet stepped through the graph'
    config = json.loads((out / 'config.json').read_text())
    assert row['provenance'] == provenance_tag(row['provenance'].rpartition('/')[0], config)
    summary = json.loads((out / 'via_ros.json').read_text())
    assert summary['episodes'] == 1 and summary['agree'] == 1
    # Resumed: nothing is rerun.
    assert evaluate.main(args) == 0
    with (out / 'via_ros.csv').open(newline='') as f:
        assert len(list(csv.DictReader(f))) == 1
    # docs/RESULTS.md shows the check.
    page = tmp_path / 'RESULTS.md'
    assert make_results.main(['--results', str(tmp_path), '--out', str(page)]) == 0
    assert 'The ROS graph gives the same episodes' in page.read_text()
    assert '1/1 agree' in page.read_text()
