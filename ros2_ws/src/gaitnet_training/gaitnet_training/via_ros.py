"""`evaluate.py --via-ros`: episodes of the grid through the real ROS graph, checked in-process.

Each episode starts the three node processes (planner, controller, sim; lockstep over Fast
DDS, exactly as `ros2 run gaitnet_tools bringup`), commands the cell's forward speed on
/cmd_vel before the first tick, and lets the sim run to the episode duration or to its
first failure termination (`exit_on_termination`). The same episode (same seed, policy and
command) is then run in-process with gaitnet_training.loop, and both outcomes are written side
by side: the in-process grid is only the graph's grid if they agree.

Outputs in DIR: via_ros.csv (one row per episode, graph and in-process columns and whether
they agree) and via_ros.json (the agreement summary). Resumable like the grid: episodes
already in via_ros.csv are not rerun.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import json
import math
from pathlib import Path
import re
import time
from typing import Any

from gaitnet_tools.command_node import CommandNode

from gaitnet_training.results_io import PROVENANCE

ROS_FIELDS = ('cell', 'void_density', 'velocity', 'trial', 'seed',
              'ros_survived', 'ros_reason', 'ros_time', 'ros_distance', 'ros_steps',
              'inproc_survived', 'inproc_reason', 'inproc_time', 'inproc_distance',
              'inproc_steps', 'agree', 'ros_wall_s', 'ros_real_time_factor', PROVENANCE)
DISTANCE_TOLERANCE = 0.01  # m: the graph and the loop may differ in the last float digits
TIME_TOLERANCE = 0.0015  # s: one physics tick
TERMINATION_RE = re.compile(r'termination at t = ([0-9.]+) s: (\w+)')
STOPPED_RE = re.compile(r'sim stopped at t = ([0-9.]+) s')


class _Probe(CommandNode):
    """A node in the evaluating process: sends the command, watches state and status."""

    def __init__(self, speed: float) -> None:
        from gaitnet_msgs.msg import ControllerStatus, RobotState
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        super().__init__('evaluate_via_ros', speed, 0.02)
        self.last_x = math.nan
        self.last_tick = -1
        self.accepted = 0
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(RobotState, 'gaitnet/robot_state', self._state, reliable)
        self.node.create_subscription(ControllerStatus, 'gaitnet/controller_status',
                                      self._status, reliable)
        self.spin()

    def _state(self, m: Any) -> None:
        if int(m.tick) >= self.last_tick:
            self.last_tick = int(m.tick)
            self.last_x = m.base_pose.position.x

    def _status(self, m: Any) -> None:
        self.accepted = max(self.accepted, int(m.accepted_actions))


@dataclass
class GraphEpisode:
    survived: bool
    reason: str
    time: float
    distance: float
    steps: int
    wall_s: float


def start_x(task: Any, spec: Any) -> float:
    """x of the base after the sim's reset for this episode (the sim node's first state).

    The probe may match the sim after its first lockstep ticks went by; the reset state is
    deterministic, so it is computed here rather than taken from the first message seen.
    """
    from gaitnet_sim.sim import Go1Sim
    from gaitnet_sim.terrain import TerrainConfig

    terrain = TerrainConfig(kind='strip', void_density=task.void_density, seed=task.seed)
    sim = Go1Sim(spec.sim_config(1.0))  # the evaluation's sim, reset jitter included
    return float(sim.reset(task.seed, terrain=terrain).base_pos[0])


def planner_params(spec: Any, seed: int) -> list[str]:
    params = [f'seed:={seed}']
    if spec.costmap:
        params.append(f'costmap_model:={spec.costmap}')
    if spec.gaitnet:
        params.append(f'gaitnet_model:={spec.gaitnet}')
    if spec.support_margin is not None:
        params += ['support_filter:=true', f'min_support_margin:={spec.support_margin}']
    params.append(f'overlap_min_speed:={spec.overlap_min_speed or 0.0}')  # None: off
    return params


def run_graph_episode(spec: Any, task: Any, duration: float, log_dir: Path,
                      timeout: float = 1800.0) -> GraphEpisode:
    """One episode through the three-node lockstep graph; RuntimeError if the graph fails."""
    from gaitnet_tools.bringup import Graph, GraphConfig

    common = dict(mode='lockstep', terrain='strip', void_density=task.void_density,
                  seed=task.seed, duration=duration, policy=spec.kind, log_dir=log_dir)
    overrides = [f'{k}:={v}' for k, v in spec.controller_overrides().items()]
    consumers = Graph(GraphConfig(nodes=('planner', 'controller'),
                                  extra={'planner': planner_params(spec, task.seed),
                                         'controller': overrides},
                                  **common))
    from gaitnet_sim.protocol import protocol
    # The evaluation's strip for this cell (longer than the default at speeds above 0.2 m/s)
    sim_params = ['exit_on_termination:=true', *protocol(spec.protocol).sim_params(),
                  f'terrain.strip_length:={float(task.terrain(duration).strip_length)!r}']
    sim = Graph(GraphConfig(nodes=('sim',), extra={'sim': sim_params},
                            **common))
    probe = _Probe(task.velocity)
    wall0 = time.monotonic()
    try:
        consumers.start()  # the controller waits for the planner ('planner' in its nodes)
        end = time.monotonic() + 30.0
        while probe.subscribers() < 2:  # controller and planner hold u before tick 0
            if time.monotonic() > end:
                raise RuntimeError('controller and planner did not subscribe to cmd_vel')
            time.sleep(0.05)
        time.sleep(0.5)
        wall0 = time.monotonic()
        sim.start()
        node, code = sim.wait(timeout=timeout)
        if node != 'sim' or code != 0:
            raise RuntimeError(f'sim ended with {node} code {code}{sim.tail("sim")}')
        dead = [n for n, p in consumers.procs.items() if p.poll() is not None]
        if dead:
            raise RuntimeError(f'{dead} died during the episode'
                               + ''.join(consumers.tail(n) for n in dead))
        wall = time.monotonic() - wall0
        time.sleep(0.3)  # the last state and status messages
    finally:
        sim.stop()
        consumers.stop()
        probe.close()
    log = (log_dir / 'sim.log').read_text(errors='replace')
    term = TERMINATION_RE.search(log)
    stopped = STOPPED_RE.search(log)
    t_end = float(stopped.group(1)) if stopped else math.nan
    distance = probe.last_x - start_x(task, spec)
    return GraphEpisode(survived=term is None, reason=term.group(2) if term else 'time_out',
                        time=t_end, distance=float(distance), steps=probe.accepted,
                        wall_s=wall)


def agree(ros: GraphEpisode, row: dict[str, Any]) -> bool:
    """Same outcome, reason, end time (one tick), distance (1 cm) and step count.

    The graph's step count is the controller's accepted_actions of its last status; the
    acceptance of the final decision is reported one planner period later, which may fall
    after the episode's end, so the graph may show one step fewer than the loop counted.
    """
    return (bool(ros.survived) == bool(int(row['survived'])) and ros.reason == row['reason']
            and abs(ros.time - float(row['time'])) <= TIME_TOLERANCE
            and abs(ros.distance - float(row['distance'])) <= DISTANCE_TOLERANCE
            and int(row['steps']) - 1 <= ros.steps <= int(row['steps']))


def run(tasks: list[Any], spec: Any, duration: float, out: Path, run_task: Any,
        init_worker: Any, progress: bool = True, tag: str = '') -> dict[str, Any]:
    """Run the tasks through the graph and in-process; write via_ros.csv/json in out.
    tag: the run's provenance (results_io.provenance_tag), carried by every row; rows of
    another tag (or none: a legacy file) are not added to (ValueError)."""
    from tqdm import tqdm

    path = out / 'via_ros.csv'
    rows = []
    if path.is_file():
        with path.open(newline='') as f:
            rows = list(csv.DictReader(f))
    others = sorted({r.get(PROVENANCE) or '(none)' for r in rows} - {tag})
    if others:
        raise ValueError(f'{path} holds episodes of another run ({others[0]}; this is {tag}):'
                         ' use another directory')
    done = {(r['cell'], int(r['trial'])) for r in rows}
    todo = [t for t in tasks if t.key not in done]
    if todo:
        init_worker(spec, duration)
    new_file = not path.is_file() or path.stat().st_size == 0
    with path.open('a', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=ROS_FIELDS)
        if new_file:
            writer.writeheader()
        for task in tqdm(todo, disable=not progress or not todo, unit='ep', desc='via ROS'):
            ros = run_graph_episode(spec, task, duration,
                                    out / 'ros_logs' / f'{task.cell}_t{task.trial}')
            ref = run_task(task)
            row = {'cell': task.cell, 'void_density': f'{task.void_density:.2f}',
                   'velocity': f'{task.velocity:.2f}', 'trial': task.trial, 'seed': task.seed,
                   'ros_survived': int(ros.survived), 'ros_reason': ros.reason,
                   'ros_time': f'{ros.time:.3f}', 'ros_distance': f'{ros.distance:.4f}',
                   'ros_steps': ros.steps, 'inproc_survived': ref['survived'],
                   'inproc_reason': ref['reason'], 'inproc_time': ref['time'],
                   'inproc_distance': ref['distance'], 'inproc_steps': ref['steps'],
                   'agree': int(agree(ros, ref)), 'ros_wall_s': f'{ros.wall_s:.1f}',
                   'ros_real_time_factor': f'{ros.time / max(ros.wall_s, 1e-9):.3f}',
                   PROVENANCE: tag}
            writer.writerow(row)
            f.flush()
            rows.append({k: str(v) for k, v in row.items()})
    keys = {t.key for t in tasks}
    mine = [r for r in rows if (r['cell'], int(r['trial'])) in keys]
    summary = {
        'policy': spec.name, 'episodes': len(mine),
        'agree': sum(int(r['agree']) for r in mine),
        'ros_survival': (sum(int(r['ros_survived']) for r in mine) / len(mine)
                         if mine else math.nan),
        'inproc_survival': (sum(int(r['inproc_survived']) for r in mine) / len(mine)
                            if mine else math.nan),
        'max_distance_diff_m': max((abs(float(r['ros_distance']) - float(r['inproc_distance']))
                                    for r in mine), default=math.nan),
        'ros_wall_s': sum(float(r['ros_wall_s']) for r in mine),
        'rule': f'agree = same survival, reason, end time (+-{TIME_TOLERANCE} s), distance '
                f'(+-{DISTANCE_TOLERANCE} m) and accepted steps (the graph may miss the '
                'final acceptance: its status comes one planner period later)',
    }
    (out / 'via_ros.json').write_text(json.dumps(summary, indent=1, allow_nan=True) + '\n')
    return summary


__all__ = ['GraphEpisode', 'ROS_FIELDS', 'agree', 'run', 'run_graph_episode']
