"""Physics of a batch over 2 threads: does MuJoCo's step release the GIL enough to pay here?

SimBatch steps its robots one after another in one thread. This bench times the same
MuJoCo calls (mj_step2 then mj_step1, as Go1Sim.step) for N_ROBOTS standing robots in one
thread, and split in two halves over a 2-thread pool, side by side in one run (alternating
blocks, best block of each). The ratio says whether threading the batch's physics would
pay on this machine; bench_env's "2 processes" row is the process-level alternative.
MuJoCo's `rollout` module is not timed: it runs whole mj_step calls from a given state, so
it would change the step split (mj_step2 + mj_step1) that the sim's readout relies on.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import time

from gaitnet_sim.sim import Go1Sim, SimConfig
import mujoco
import numpy as np

from bench.harness import Results, summarize

N_ROBOTS = 16
TICKS = 200  # per block
BLOCKS = 5


def _step(sims: list[Go1Sim], ticks: int) -> None:
    for _ in range(ticks):
        for sim in sims:
            mujoco.mj_step2(sim.model, sim.data)
            mujoco.mj_step1(sim.model, sim.data)


def run(results: Results) -> None:
    sims = [Go1Sim(SimConfig()) for _ in range(N_ROBOTS)]
    for sim in sims:
        sim.reset(0)
    halves = [sims[:N_ROBOTS // 2], sims[N_ROBOTS // 2:]]
    one, two = [], []
    with ThreadPoolExecutor(2) as pool:
        for _ in range(BLOCKS):
            t0 = time.perf_counter()
            _step(sims, TICKS)
            one.append((time.perf_counter() - t0) / (TICKS * N_ROBOTS) * 1e6)
            t0 = time.perf_counter()
            for _ in range(TICKS):
                list(pool.map(lambda part: _step(part, 1), halves))
            two.append((time.perf_counter() - t0) / (TICKS * N_ROBOTS) * 1e6)
    a = results.add(summarize(f'physics/{N_ROBOTS} robots, 1 thread (per robot-tick)',
                              np.array(one), 'us'))
    b = results.add(summarize(f'physics/{N_ROBOTS} robots, 2 threads (per robot-tick)',
                              np.array(two), 'us'))
    print(f'  2 threads / 1 thread speed-up (best blocks): {min(one) / min(two):.2f}x '
          f'(p50 {a.p50 / b.p50:.2f}x)', flush=True)
