"""The bring-up's supervision with stand-in node processes (small Python scripts in place of
sim, controller and planner): the sim finishing is success, a non-sim exit is a failure even
with 0, `--restart on-failure` restarts a crashed node up to the limit, the run has a
timeout, and SIGTERM/SIGINT to the bring-up stop the whole graph."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from gaitnet_tools import bringup
from gaitnet_tools.bringup import EXIT_TIMEOUT, Graph, GraphConfig, supervise
import pytest

# A stand-in node: writes its pid, says it is ready, then runs its behaviour.
NODE = """
import os, sys, time
from pathlib import Path
name, behaviour, folder = sys.argv[1], sys.argv[2], Path(sys.argv[3])
(folder / f'{name}.{os.getpid()}.pid').write_text('')
starts = len(list(folder.glob(f'{name}.*.pid')))
kind, _, arg = behaviour.partition(':')
if kind == 'late_restart' and starts > 1:  # ready only arg s after each restart
    time.sleep(float(arg))
print(f'{name} ready: stand-in', flush=True)
if kind == 'quit':  # exits at once after saying ready
    sys.exit(int(arg))
if kind == 'exit':
    time.sleep(0.3)
    sys.exit(int(arg))
if kind == 'crash_first':  # exits 3 on its first start, runs on after a restart
    if starts == 1:
        time.sleep(0.3)
        sys.exit(3)
time.sleep(float(arg or 600))
"""


@pytest.fixture
def stand_ins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    script = tmp_path / 'node.py'
    script.write_text(NODE)
    behaviours: dict[str, str] = {}

    def command(_cfg: GraphConfig, node: str) -> list[str]:
        return [sys.executable, str(script), node, behaviours[node], str(tmp_path)]

    monkeypatch.setattr(bringup, 'node_command', command)
    graphs: list[Graph] = []

    def make(**nodes: str) -> Graph:
        behaviours.clear()
        behaviours.update(nodes)
        graph = Graph(GraphConfig(nodes=tuple(nodes), log_dir=tmp_path / 'logs'))
        graphs.append(graph)
        graph.start(ready_timeout=30)
        return graph

    yield make
    for graph in graphs:
        graph.stop()


def live(graph: Graph) -> list[str]:
    return [n for n, p in graph.procs.items() if p.poll() is None]


def test_the_sim_finishing_is_success(stand_ins) -> None:
    graph = stand_ins(sim='run:1.0', controller='run', planner='run')
    assert supervise(graph, timeout=30) == 0
    graph.stop()
    assert live(graph) == []


def test_a_non_sim_node_exiting_0_is_a_failure(stand_ins) -> None:
    graph = stand_ins(sim='run', controller='exit:0', planner='run')
    lines: list[str] = []
    assert supervise(graph, timeout=30, log=lines.append) == 1
    assert 'controller exited with code 0 before the sim finished' in lines[-1]


def test_a_node_that_exits_right_after_ready_is_ready_then_a_failure(stand_ins) -> None:
    # The log is read before the exit is looked at: start-up succeeds, supervision fails it.
    graph = stand_ins(sim='run', controller='quit:0', planner='run')
    lines: list[str] = []
    assert supervise(graph, timeout=30, log=lines.append) == 1
    assert 'controller exited with code 0 before the sim finished' in lines[-1]


def test_restart_waits_for_ready_and_closes_the_logs(stand_ins, tmp_path: Path) -> None:
    graph = stand_ins(sim='run', controller='late_restart:1.0')
    # the first start's ready line is in the log already: the restart waits for its own
    with pytest.raises(RuntimeError, match='controller did not become ready'):
        graph.restart('controller', ready_timeout=0.3)
    t0 = time.monotonic()
    graph.restart('controller', ready_timeout=30)
    assert time.monotonic() - t0 >= 1.0
    assert len(list(tmp_path.glob('controller.*.pid'))) == 3
    files = list(graph.files.values())
    assert files and not any(f.closed for f in files)
    graph.stop()
    assert all(f.closed for f in files) and not graph.files


def test_a_crash_stops_the_graph_with_its_code(stand_ins) -> None:
    graph = stand_ins(sim='run', controller='run', planner='exit:7')
    assert supervise(graph, restart='never', timeout=30) == 7


def test_on_failure_restarts_up_to_the_limit(stand_ins, tmp_path: Path) -> None:
    graph = stand_ins(sim='run', controller='exit:5', planner='run')
    lines: list[str] = []
    assert supervise(graph, restart='on-failure', max_restarts=2, timeout=60,
                     log=lines.append) == 5
    assert len(list(tmp_path.glob('controller.*.pid'))) == 3  # the start and 2 restarts
    assert 'restarted 2 times' in lines[-1]


def test_on_failure_restart_recovers_a_crashed_node(stand_ins, tmp_path: Path) -> None:
    graph = stand_ins(sim='run:3.0', controller='crash_first', planner='run')
    lines: list[str] = []
    assert supervise(graph, restart='on-failure', max_restarts=2, timeout=60,
                     log=lines.append) == 0
    assert len(list(tmp_path.glob('controller.*.pid'))) == 2
    assert any('controller exited with code 3; restarting it (1 of 2)' in t for t in lines)


def test_the_run_times_out(stand_ins) -> None:
    graph = stand_ins(sim='run', controller='run', planner='run')
    t0 = time.monotonic()
    assert supervise(graph, timeout=1.0) == EXIT_TIMEOUT
    assert time.monotonic() - t0 < 5.0
    assert sorted(live(graph)) == ['controller', 'planner', 'sim']  # the caller stops them


def test_restart_policy_is_checked(stand_ins) -> None:
    graph = stand_ins(sim='run')
    with pytest.raises(ValueError, match='restart'):
        supervise(graph, restart='always')


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_bringup_stops_the_whole_graph(tmp_path: Path, sig) -> None:
    script = tmp_path / 'node.py'
    script.write_text(NODE)
    runner = tmp_path / 'run_bringup.py'
    runner.write_text(textwrap.dedent(f"""
        import sys
        from gaitnet_tools import bringup
        bringup.node_command = lambda cfg, node: [sys.executable, {str(script)!r}, node, 'run',
                                                  {str(tmp_path)!r}]
        sys.exit(bringup.main(['--log-dir', {str(tmp_path / 'logs')!r}, '--duration', '0']))
    """))
    proc = subprocess.Popen([sys.executable, str(runner)], stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))
    end = time.monotonic() + 60
    while len(list(tmp_path.glob('*.pid'))) < 3:
        assert proc.poll() is None and time.monotonic() < end, proc.stderr.read()
        time.sleep(0.05)
    time.sleep(0.3)  # the bring-up is in its supervision loop
    pids = [int(p.name.split('.')[1]) for p in tmp_path.glob('*.pid')]
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig, err
    assert 'stopping the graph' in err
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
