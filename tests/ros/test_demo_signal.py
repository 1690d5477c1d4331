"""`make demo` (gaitnet_tools.demo) stopped by SIGTERM while the graph runs: it stops every
node and the recorder, exits 128 + 15, leaves no process of its own running, and the bag
keeps what was recorded."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from gaitnet_training.bagio import info
from nodes import wait_log


def descendants(pid: int) -> set[int]:
    """Every live process below `pid` (children, grandchildren, ...)."""
    parents: dict[int, int] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rpartition(')')[2].split()[1])
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parents.items() if pp == p]
        found.update(kids)
        todo.extend(kids)
    return found


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f'/proc/{pid}/stat')
    return stat.exists() and stat.read_text().rpartition(')')[2].split()[0] != 'Z'


def test_sigterm_stops_the_graph_and_the_recorder(tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'gaitnet_tools.demo', '--no-render', '--duration', '60',
         '--void-density', '0', '--out', str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED='1'))
    try:
        wait_log(tmp_path / 'bag_logs' / 'sim.log', 'sim ready', 120)
        time.sleep(3.0)  # the graph is walking
        below = descendants(proc.pid)
        assert len(below) >= 4, below  # recorder, sim, controller, planner (at least)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert 'SIGTERM' in err and 'stopped the graph' in err
    left = [p for p in below if alive(p)]
    assert not left, f'processes left running: {left}'
    summary = info(out)
    assert summary.message_count > 0
