"""Kinematics cost per robot: the loop over Kinematics.update (MuJoCo per robot, as
BatchController._update_kinematics does it) against one BatchKinematics.update over the batch,
at N = 1, 4, 16 and 64, side by side in one run.

Inputs are random in-range states (the cost does not depend on them), passed as full-batch
arrays with every row selected, as the controller's tick passes them. The two variants
alternate in rounds so that both see the same load; a sample is one round's mean time per
call divided by N.
"""

from __future__ import annotations

import time

from gaitnet_common.constants import JOINT_NAMES, go1_xml_path
from gaitnet_control.batch_kinematics import BatchKinematics
from gaitnet_control.kinematics import Kinematics
import mujoco
import numpy as np

from bench.harness import Results, summarize

SIZES = (1, 4, 16, 64)
ROUNDS = 40
CALLS_PER_ROUND = 1024  # robot updates per round (calls = this / N)


def _states(model: mujoco.MjModel, n: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(n)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    ranges = np.array([model.jnt_range[model.joint(j).id] for j in JOINT_NAMES])
    return (rng.uniform(-1.0, 1.0, (n, 3)), quat,
            rng.uniform(ranges[:, 0], ranges[:, 1], (n, 12)), rng.normal(size=(n, 3)),
            rng.normal(size=(n, 3)), rng.normal(size=(n, 12)))


def _per_robot_us(fn, calls: int, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / (calls * n) * 1e6


def run(results: Results) -> None:
    model = mujoco.MjModel.from_xml_path(str(go1_xml_path()))
    for n in SIZES:
        pos, quat, q, v, w, qd = _states(model, n)
        rows = np.arange(n)
        kins = [Kinematics(model) for _ in range(n)]
        batch = BatchKinematics(n, model)

        def loop() -> None:
            for i in rows:
                kins[i].update(pos[i], quat[i], q[i], v[i], w[i], qd[i])

        def vectorised() -> None:
            batch.update(pos, quat, q, v, w, qd, rows=rows)

        calls = max(CALLS_PER_ROUND // n, 1)
        old, new = np.empty(ROUNDS), np.empty(ROUNDS)
        for fn in (loop, vectorised):  # warm-up
            _per_robot_us(fn, 10, n)
        for r in range(ROUNDS):
            old[r] = _per_robot_us(loop, calls, n)
            new[r] = _per_robot_us(vectorised, calls, n)
        ratio = float(np.median(old) / np.median(new))
        results.add(summarize(f'kinematics/loop_Kinematics N={n} (per robot)', old, 'us'))
        results.add(summarize(f'kinematics/BatchKinematics N={n} (per robot)', new, 'us',
                              ratio_p50=round(ratio, 2)))
        print(f'kinematics N={n}: loop / batch per-robot p50 ratio = {ratio:.2f}', flush=True)
