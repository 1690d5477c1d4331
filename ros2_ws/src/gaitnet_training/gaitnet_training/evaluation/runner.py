"""The evaluation's episodes: a worker process's sim, controller factory and policy
(WORKER, built by init_worker from a PolicySpec), one episode or a batch side by side on the
batched engine, the CSV row of an episode, and the run over worker processes (a local
process pool, or Ray actors on a local instance or a cluster) with the signal handling that
stops it cleanly. trace_episode runs the same episodes."""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import sys
import threading
from typing import Any

import numpy as np

from gaitnet_training.evaluation.spec import PolicySpec, Task, build_policy
from gaitnet_training.loop import EpisodeResult, run_episode, run_episodes

# ---------------------------------------------------------------------------- workers

WORKER: dict[str, Any] = {}


def init_worker(spec: PolicySpec, duration: float) -> None:
    """Build this process's sim, controller factory and policy (WORKER) for episodes of
    `duration` s; trace_episode.py uses the same ones."""
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    import torch
    torch.set_num_threads(1)
    from gaitnet_control.controller import Controller, ControllerConfig
    from gaitnet_sim.sim import Go1Sim
    WORKER['sim'] = Go1Sim(spec.sim_config(duration))
    overrides = spec.controller_overrides()
    WORKER['make_controller'] = lambda: Controller(ControllerConfig(**overrides))
    WORKER['controller_config'] = ControllerConfig(**overrides)
    WORKER['policy'] = build_policy(spec)
    WORKER['spec'] = spec
    WORKER['duration'] = duration
    WORKER.pop('sims', None)
    WORKER.pop('policies', None)


def run_task_episode(task: Task, controller: Any = None) -> EpisodeResult:
    """One episode of the grid in this (initialised) worker; training/trace_episode.py runs
    the same one. controller: a fresh one per episode when None (a reused one carries its MPC
    solvers' warm start over, see loop.py, and an episode would depend on the worker's
    history)."""
    return run_episode(WORKER['sim'], controller or WORKER['make_controller'](),
                       WORKER['policy'], task.velocity, task.seed, WORKER['duration'],
                       terrain=task.terrain(WORKER['duration']))


def task_row(task: Task) -> dict[str, Any]:
    return episode_row(task, run_task_episode(task))


def run_task_batch(tasks: list[Task]) -> list[EpisodeResult]:
    """Episodes of the grid side by side on the batched engine (loop.run_episodes), in this
    (initialised) worker: the same results as run_task_episode one by one (fresh
    controllers, one sim and policy per robot); each result's wall_time is its share of the
    batch's (see loop.run_episodes)."""
    from gaitnet_control.batch_controller import BatchController
    from gaitnet_sim.sim import Go1Sim
    sims, policies = WORKER.setdefault('sims', [WORKER['sim']]), WORKER.setdefault(
        'policies', [WORKER['policy']])
    while len(sims) < len(tasks):
        sims.append(Go1Sim(WORKER['spec'].sim_config(WORKER['duration'])))
        policies.append(build_policy(WORKER['spec']))
    n = len(tasks)
    terrains = [t.terrain(WORKER['duration']) for t in tasks]
    ctrl = BatchController(n, WORKER['controller_config'])
    results = run_episodes(sims[:n], ctrl, policies[:n], [t.velocity for t in tasks],
                           [t.seed for t in tasks], WORKER['duration'], terrains=terrains)
    return results


def task_rows(tasks: list[Task]) -> list[dict[str, Any]]:
    return [episode_row(t, r) for t, r in zip(tasks, run_task_batch(tasks))]


def episode_row(task: Task, r: EpisodeResult) -> dict[str, Any]:
    durations = r.swing_durations
    errors = r.landing_errors
    return {
        'cell': task.cell, 'void_density': f'{task.void_density:.2f}',
        'velocity': f'{task.velocity:.2f}', 'trial': task.trial, 'seed': task.seed,
        'survived': int(r.survived), 'reason': r.reason, 'time': f'{r.time:.3f}',
        'distance': f'{r.distance:.4f}', 'mean_speed': f'{r.mean_speed:.4f}',
        'steps': r.steps, 'steps_per_s': f'{r.steps_per_second:.3f}',
        'swings_n': len(durations),
        'swing_mean': f'{np.mean(durations):.4f}' if durations else 'nan',
        'landing_error_median': f'{np.median(errors):.4f}' if errors else 'nan',
        'rejected': sum(r.rejected.values()) - r.rejected_not_walking,
        'wall_time': f'{r.wall_time:.3f}', 'ticks': r.ticks,
        'swing_durations': ' '.join(f'{d:.3f}' for d in durations),
        'swings': ' '.join(f'{s.leg}:{s.start:.3f}:{s.duration:.3f}' for s in r.swings),
    }


STOPPED_SIGINT = 'interrupted (SIGINT)'
STOPPED_SIGTERM = 'terminated (SIGTERM)'
# The shell's convention for a run ended by a signal: 128 + the signal number.
STOP_EXIT_STATUS = {STOPPED_SIGINT: 128 + signal.SIGINT, STOPPED_SIGTERM: 128 + signal.SIGTERM}


class Terminated(BaseException):
    """SIGTERM arrived: stop like Ctrl-C, keeping the finished episodes (a BaseException,
    like KeyboardInterrupt, so that no `except Exception` on the way swallows it)."""


def _on_signal(signum: int, frame: Any) -> None:
    # The first signal stops the run; any further one during the clean-up is ignored, so
    # that the pool is terminated and the summary written whatever else is pressed.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


@contextlib.contextmanager
def stop_on_signals() -> Any:
    """Ctrl-C and SIGTERM end a run cleanly (finished episodes kept, summary written).

    A shell starts a background job (`nohup ... &`) with SIGINT ignored, and Python then
    leaves it ignored: SIGINT is re-armed here, and SIGTERM (what `kill` sends) does the
    same, so a long background grid can be stopped without losing its summary. The previous
    handlers come back afterwards.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # handlers can only be set from the main thread
        return
    old = {signal.SIGINT: signal.signal(signal.SIGINT, _on_signal),
           signal.SIGTERM: signal.signal(signal.SIGTERM, _on_signal)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def run_identity(spec: PolicySpec) -> dict[str, Any]:
    """What every Ray worker must share with the driver: the commit and the checkpoints."""
    from gaitnet_training.evaluation.report import git_commit
    from gaitnet_training.evaluation.spec import checkpoint_digests
    return {'commit': git_commit(), 'checkpoints': checkpoint_digests(spec)}


def execute(tasks: list[Task], spec: PolicySpec, duration: float, workers: int,
            batch: int, progress: bool, backend: str = 'mp',
            ray_address: str | None = None) -> Any:
    """Rows of the tasks' episodes as they finish: `batch` episodes side by side per
    worker process (a batch's rows come together), on `workers` processes of `backend`
    (gaitnet_training.fanout: a local process pool, in this process when 1, or Ray actors).
    The rows are the same whichever ran them (seeds are per episode), wall times aside."""
    from tqdm import tqdm

    from gaitnet_training.fanout import fan_out
    bar = tqdm(total=len(tasks), disable=not progress or not tasks, unit='ep',
               desc=spec.name, file=sys.stderr)
    # No more robots per process than keep every worker busy: 16 tasks on 8 workers are 8
    # batches of 2, not 2 of 8.
    batch = max(1, min(batch, math.ceil(len(tasks) / max(workers, 1))))
    chunks = [tasks[i:i + batch] for i in range(0, len(tasks), batch)]
    batches = fan_out(task_rows, chunks, workers, backend, ray_address, init=init_worker,
                      initargs=(spec, duration),
                      identity=functools.partial(run_identity, spec))
    try:
        for rows in batches:
            for row in rows:
                yield row
                bar.update()
    finally:
        batches.close()
        bar.close()
