"""Bring-up: start sim, controller and planner as separate processes and supervise them.

`ros2 run gaitnet_tools bringup [--mode lockstep] [--policy gaitnet] [--foxglove] ...` (the
same graph as launch/gaitnet.launch.py on machines with a real ROS 2 install; `--foxglove`
adds the Foxglove bridge on ws://127.0.0.1:8765). Each node is started
with its package's params file (share/<pkg>/config/*.yaml) plus the overrides given here;
the bring-up waits until each node but the sim (started last, supervised from its start) has
announced itself, then supervises:

- The sim exiting 0 (max_duration reached) is success: the graph is stopped, exit 0.
- Any other exit (a crash, or a non-sim node exiting at all, even with 0, before the sim
  finished) is a failure: with `--restart on-failure` the node is restarted, up to
  `--max-restarts` times per node; otherwise the graph is stopped and the exit is non-zero
  (the node's code, 1 for a 0, 128 + N for a node killed by signal N).
- SIGINT or SIGTERM to the bring-up stops the whole graph; exit 128 + the signal number.
- Every wait has a timeout: start-up per node (60 s, a restart's too), the run
  (`--timeout`, by default 60 x the duration + 120 s of wall time when a duration is set;
  exit 124 when it runs out), and each stop (SIGINT, then SIGTERM, then SIGKILL, 5 s apart).
  A restarted node that exits again before it is ready counts as its next failure; one that
  runs but is not ready in time fails the bring-up.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import IO

from gaitnet_planner.registry import DEFAULT_POLICY, POLICY_NAMES

NODES = {  # node name -> (package, executable, params file)
    'sim': ('gaitnet_sim', 'sim', 'sim.yaml'),
    'controller': ('gaitnet_control', 'controller', 'controller.yaml'),
    'planner': ('gaitnet_planner', 'planner', 'planner.yaml'),
    'foxglove_bridge': ('gaitnet_tools', 'foxglove_bridge', ''),  # optional: --foxglove
}
READY_TEXT = 'ready'  # each node logs '<name> ready: ...' once it is up
RESTART_POLICIES = ('never', 'on-failure')
EXIT_TIMEOUT = 124  # the run outlived --timeout (as timeout(1))


@dataclass
class GraphConfig:
    """What to run: the demo and the end-to-end tests fill this in."""

    mode: str = 'lockstep'  # 'lockstep' | 'realtime'
    nodes: tuple[str, ...] = ('sim', 'controller', 'planner')
    terrain: str = 'strip'
    void_density: float = 0.2
    seed: int = 0
    duration: float = 20.0  # s of sim time; the sim exits after it (0 = forever)
    policy: str = DEFAULT_POLICY  # a name of gaitnet_planner.registry
    extra: dict[str, list[str]] = field(default_factory=dict)  # node -> ['name:=value', ...]
    log_dir: Path | None = None  # per-node stdout/stderr logs (None: inherit the terminal)
    foxglove_port: int = 8765  # the bridge's WebSocket port (with 'foxglove_bridge' in nodes)

    def overrides(self, node: str) -> list[str]:
        lockstep = self.mode == 'lockstep'
        common = [f'mode:={self.mode}']
        per_node = {
            'sim': [f'terrain.kind:={self.terrain}', f'terrain.void_density:={self.void_density}',
                    f'terrain.seed:={self.seed}', f'max_duration:={self.duration}'],
            'controller': [f'wait_for_planner:={str(lockstep and "planner" in self.nodes)}'],
            'planner': [f'policy:={self.policy}', f'seed:={self.seed}'],
        }[node]
        return common + per_node + self.extra.get(node, [])


def share_dir(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(package))


def node_command(cfg: GraphConfig, node: str) -> list[str]:
    from ament_index_python.packages import get_package_prefix

    package, exe, params = NODES[node]
    path = Path(get_package_prefix(package)) / 'lib' / package / exe
    if node == 'foxglove_bridge':
        return [str(path), '--port', str(cfg.foxglove_port)]
    args = [str(path), '--ros-args']
    params_file = share_dir(package) / 'config' / params
    if params_file.is_file():
        args += ['--params-file', str(params_file)]
    for item in cfg.overrides(node):
        args += ['-p', item]
    return args


class Graph:
    """The running node processes."""

    def __init__(self, cfg: GraphConfig) -> None:
        self.cfg = cfg
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.files: dict[str, IO[str]] = {}  # the open log of each node (closed by stop)

    def start(self, ready_timeout: float = 60.0) -> None:
        """Start the nodes, the consumers first; each but the sim is waited for (ready)."""
        # The consumers first, so that the sim's first lockstep state finds them listening.
        order = [n for n in ('foxglove_bridge', 'planner', 'controller', 'sim')
                 if n in self.cfg.nodes]
        for node in order:
            if self.cfg.log_dir is not None:
                self.cfg.log_dir.mkdir(parents=True, exist_ok=True)
                self.logs[node] = self.cfg.log_dir / f'{node}.log'
            self.launch(node, 'w')
            if node != 'sim':
                self.wait_ready(node, ready_timeout)

    def launch(self, node: str, mode: str) -> int:
        """Start one node's process, its output to its log opened with `mode` ('w', 'a');
        returns where in the log its output starts."""
        out: IO[str] | int = subprocess.DEVNULL
        offset = 0
        if node in self.logs:
            out = self.files[node] = self.logs[node].open(mode)
            offset = out.tell()
        self.procs[node] = subprocess.Popen(node_command(self.cfg, node),
                                            env=dict(os.environ, PYTHONUNBUFFERED='1'),
                                            stdout=out, stderr=subprocess.STDOUT)
        return offset

    def wait_ready(self, node: str, timeout: float, offset: int = 0) -> None:
        """Until the node's log (from byte `offset`) has the ready text; a node that exits
        before it has is a start-up failure. The log is read before the exit is looked at,
        so a node that said ready and exited at once is ready (its exit is the
        supervision's)."""
        log = self.logs.get(node)
        if log is None:  # no log to read: give it the time to start
            time.sleep(2.0)
            return
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            exited = self.procs[node].poll() is not None
            with log.open('rb') as f:
                f.seek(offset)
                if READY_TEXT.encode() in f.read():
                    return
            if exited:  # and the log, read after the exit, has no ready text
                raise RuntimeError(f'{node} exited with code {self.procs[node].returncode} '
                                   f'during start-up{self.tail(node)}')
            time.sleep(0.1)
        raise RuntimeError(f'{node} did not become ready in {timeout:.0f} s{self.tail(node)}')

    def tail(self, node: str, lines: int = 15) -> str:
        log = self.logs.get(node)
        if log is None or not log.exists():
            return ''
        text = log.read_text(errors='replace').splitlines()[-lines:]
        return '\n--- ' + node + ' log ---\n' + '\n'.join(text)

    def wait(self, timeout: float | None = None) -> tuple[str, int]:
        """Until the sim exits or any node dies: (which node, its exit code)."""
        end = None if timeout is None else time.monotonic() + timeout
        while end is None or time.monotonic() < end:
            for node, proc in self.procs.items():
                code = proc.poll()
                if code is not None:
                    return node, code
            time.sleep(0.05)
        return 'timeout', -1

    def stop(self, node: str | None = None, grace: float = 5.0) -> None:
        """Stop one node or all (SIGINT, SIGTERM, SIGKILL, `grace` s apart); their logs are
        closed."""
        names = [node] if node else list(self.procs)
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            live = [n for n in names if self.procs[n].poll() is None]
            if not live:
                break
            for n in live:
                self.procs[n].send_signal(sig)
            end = time.monotonic() + grace
            while time.monotonic() < end and any(self.procs[n].poll() is None for n in live):
                time.sleep(0.05)
        for n in names:
            if n in self.files:
                self.files.pop(n).close()

    def restart(self, node: str, ready_timeout: float = 60.0) -> None:
        """Stop the node and start it again, its output appended to its log; waits until
        it is ready as start() does (each node but the sim)."""
        self.stop(node)
        offset = self.launch(node, 'a')
        if node != 'sim':
            self.wait_ready(node, ready_timeout, offset)


class Stopped(Exception):
    """SIGINT or SIGTERM reached the bring-up."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def signals_stop(cleanup: Callable[[], None]) -> Iterator[None]:
    """SIGINT and SIGTERM raise Stopped inside the block; `cleanup` (stopping the graph) runs
    when the block ends, however it ends, with both signals ignored while it runs, so that a
    second signal cannot orphan the nodes."""

    def on_signal(signum: int, _frame) -> None:
        raise Stopped(signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)
        try:
            cleanup()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def exit_code(code: int) -> int:
    """A failed node's exit code as the bring-up's: 1 for 0, 128 + N for killed by N."""
    return code if code > 0 else 128 - code if code < 0 else 1


def supervise(graph: Graph, restart: str = 'never', max_restarts: int = 3,
              timeout: float | None = None, log=None) -> int:
    """Run the started graph until the sim finishes (0), a node fails beyond the restart
    policy (non-zero) or `timeout` s of wall time pass (EXIT_TIMEOUT); the caller stops it."""
    if restart not in RESTART_POLICIES:
        raise ValueError(f'restart must be one of {RESTART_POLICIES}, got {restart!r}')
    say = log or (lambda text: print(f'bringup: {text}', file=sys.stderr, flush=True))
    restarts: dict[str, int] = {}
    end = None if timeout is None else time.monotonic() + timeout
    while True:
        slice_s = 0.5 if end is None else min(0.5, end - time.monotonic())
        if slice_s <= 0:
            say(f'the graph ran past the timeout of {timeout:.0f} s; stopping it')
            return EXIT_TIMEOUT
        node, code = graph.wait(timeout=slice_s)
        if node == 'timeout':
            continue
        if node == 'sim' and code == 0:
            say('the sim finished; stopping the graph')
            return 0
        why = (f'{node} exited with code {code}'
               + (' before the sim finished' if node != 'sim' and code == 0 else ''))
        done = restarts.get(node, 0)
        if restart == 'on-failure' and done < max_restarts:
            restarts[node] = done + 1
            say(f'{why}; restarting it ({done + 1} of {max_restarts})')
            try:
                graph.restart(node)
            except RuntimeError as exc:
                if graph.procs[node].poll() is None:
                    raise  # it runs but never became ready: the bring-up fails
                say(str(exc))  # it exited again while starting: the next failure
            continue
        say(f'{why}; stopping the graph'
            + (f' (restarted {done} times)' if restart == 'on-failure' else ''))
        return exit_code(code)


def parse_args(argv: list[str]) -> tuple[GraphConfig, str, int, float | None]:
    """(graph config, restart policy, max restarts per node, run timeout in s or None)."""
    p = argparse.ArgumentParser(prog='bringup', description=__doc__.splitlines()[0])
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--no-planner', action='store_true', help='sim + controller only')
    p.add_argument('--terrain', choices=('flat', 'strip', 'curriculum'), default='strip')
    p.add_argument('--void-density', type=float, default=0.2)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--duration', type=float, default=20.0, help='s of sim time (0 = forever)')
    p.add_argument('--policy', choices=POLICY_NAMES, default=DEFAULT_POLICY,
                   help=f'planner policy (default {DEFAULT_POLICY}; gaitnet_planner.registry)')
    p.add_argument('--log-dir', type=Path, default=None)
    p.add_argument('--foxglove', action='store_true',
                   help='also run the Foxglove bridge (gaitnet_tools foxglove_bridge)')
    p.add_argument('--foxglove-port', type=int, default=8765,
                   help='WebSocket port of the bridge (default 8765; 0 = any free port)')
    p.add_argument('--restart', choices=RESTART_POLICIES, default='never',
                   help='a failed node: restart it (on-failure) or stop the graph (never)')
    p.add_argument('--max-restarts', type=int, default=3,
                   help='restarts per node with --restart on-failure (default 3)')
    p.add_argument('--timeout', type=float, default=None,
                   help='s of wall time for the whole run (default: 60 x --duration + 120; '
                        'none with --duration 0); exit 124 past it')
    a = p.parse_args(argv)
    if a.max_restarts < 0:
        p.error('--max-restarts must be >= 0')
    if a.timeout is not None and not a.timeout > 0:
        p.error('--timeout must be > 0 s')
    from gaitnet_sim.terrain import MAX_STRIP_VOID_DENSITY
    if not 0.0 <= a.void_density <= MAX_STRIP_VOID_DENSITY:
        p.error(f'--void-density must be in [0, {MAX_STRIP_VOID_DENSITY}]')
    if not 0 <= a.foxglove_port <= 65535:
        p.error('--foxglove-port must be a port number (0 = any free port)')
    nodes = ('sim', 'controller') if a.no_planner else ('sim', 'controller', 'planner')
    nodes += ('foxglove_bridge',) if a.foxglove else ()
    cfg = GraphConfig(mode=a.mode, nodes=nodes, terrain=a.terrain,
                      void_density=a.void_density, seed=a.seed, duration=a.duration,
                      policy=a.policy, log_dir=a.log_dir, foxglove_port=a.foxglove_port)
    timeout = a.timeout if a.timeout is not None else (
        60.0 * a.duration + 120.0 if a.duration > 0 else None)
    return cfg, a.restart, a.max_restarts, timeout


def main(argv: list[str] | None = None) -> int:
    cfg, restart, max_restarts, timeout = parse_args(sys.argv[1:] if argv is None else argv)
    graph = Graph(cfg)
    try:
        with signals_stop(graph.stop):
            graph.start()
            return supervise(graph, restart, max_restarts, timeout)
    except RuntimeError as exc:
        print(f'bringup: {exc}', file=sys.stderr)
        return 1
    except Stopped as exc:
        print(f'bringup: {exc}: stopping the graph', file=sys.stderr)
        return 128 + exc.signum


if __name__ == '__main__':
    sys.exit(main())
