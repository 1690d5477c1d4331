"""Simulator core costs: physics + state readout per tick, height scans, resets.

Real-time factor (rtf) = physics_dt / (step + state time): how many simulated seconds one
core runs per wall-clock second for one robot. The machine is shared, so the tick rows also
give the thread CPU time per tick (cpu_us, time.thread_time over a whole block) and its
real-time factor (rtf_cpu): what one uncontended core would do.
"""

from __future__ import annotations

import time

from gaitnet_common.constants import NUM_JOINTS, STAND_JOINT_POS
from gaitnet_common.types import JointCommand
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import numpy as np

from bench.harness import Results, summarize

TERRAINS = {
    'flat': TerrainConfig(kind='flat'),
    'strip40': TerrainConfig(kind='strip', void_density=0.4, seed=1),
    'curriculum9': TerrainConfig(kind='curriculum', level=9, seed=1),
}


def stand_command() -> JointCommand:
    return JointCommand(q=np.array(STAND_JOINT_POS), kp=np.full(NUM_JOINTS, 60.0),
                        kd=np.full(NUM_JOINTS, 2.0))


def time_ticks(results: Results, name: str, sim: Go1Sim, commands: list[JointCommand | None],
               n: int, blocks: int = 3) -> None:
    """Per-tick cost of step(command) + state(), with the real-time factor.

    The machine is shared, so the tick is timed in `blocks` blocks of n ticks and the block
    with the lowest median is reported (the others were slowed by other jobs).
    """
    for i in range(500):  # let the robot settle after the spawn drop
        sim.step(commands[i % len(commands)])
    best, cpu = None, np.inf
    for _ in range(blocks):
        samples = np.empty(n)
        c0 = time.thread_time()
        for i in range(n):
            cmd = commands[i % len(commands)]
            t0 = time.perf_counter()
            sim.step(cmd)
            sim.state()
            samples[i] = (time.perf_counter() - t0) * 1e6
        cpu = min(cpu, (time.thread_time() - c0) / n * 1e6)
        if best is None or np.median(samples) < np.median(best):
            best = samples
    m = summarize(name, best, 'us', ncon=int(sim.data.ncon), blocks=blocks,
                  cpu_us=round(cpu, 1), rtf_cpu=round(sim.cfg.physics_dt * 1e6 / cpu, 1))
    m.extra['rtf_p50'] = round(sim.cfg.physics_dt * 1e6 / m.p50, 1)
    m.extra['rtf_mean'] = round(sim.cfg.physics_dt * 1e6 / m.mean, 1)
    results.add(m)


def run(results: Results) -> None:
    rng = np.random.default_rng(0)
    flail = [JointCommand(tau=rng.uniform(-20, 20, NUM_JOINTS), kd=np.full(NUM_JOINTS, 0.5))
             for _ in range(50)]
    for label, terrain in TERRAINS.items():
        sim = Go1Sim(SimConfig(terrain=terrain))
        # A new command every tick, as the controller sends them (includes validation).
        time_ticks(results, f'sim.step+state {label} standing', sim, [stand_command()], 3000)
        sim.reset()
        time_ticks(results, f'sim.step+state {label} random torques', sim, flail, 3000)
        sim.reset()
        for _ in range(200):
            sim.step(stand_command())
        results.time(f'sim.state {label}', sim.state, 3000)
        results.time(f'sim.termination {label}', sim.termination, 3000)
        results.time(f'sim.heightmap {label} (4x25x25 rays)', sim.heightmap, 100,
                     ngeom=int(sim.model.ngeom))
    sim = Go1Sim(SimConfig(terrain=TERRAINS['strip40']))
    results.time('sim.reset same terrain', sim.reset, 50)
    seeds = iter(range(10_000))
    results.time('sim.reset new terrain (model build)', lambda: sim.reset(seed=next(seeds)),
                 10, warmup=2, unit='ms')
