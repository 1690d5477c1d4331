"""Collect footstep cost-map training data on flat ground (thesis 3.3.2).

    python training/collect_costmaps.py --out data/costmaps --budget-minutes 45
    python training/collect_costmaps.py --out data/costmaps --budget-minutes 30 --resume
    python training/collect_costmaps.py --out /tmp/cm --smoke

One *iteration* expands one tree node (a saved sim + controller state and a command u): for
each leg and each cell of its 5x5 grid (0.075 m pitch around the nominal foot) the state is
restored, that single footstep (0.2 s swing) is executed at 1 kHz, and the rollout runs on
for a short settle; the seven cost factors of training/costs.py are measured. This is the
thesis' 100 parallel robots in 4 groups of 25, run one after another from one MuJoCo state
(mj_getState/mj_setState) and one controller snapshot. Costs -> per-leg maps normalised to
[0, 1] (failed -> 1) -> one sample. The 10 best non-failed outcomes (of the 100) become
child nodes; random leaves are expanded; u is resampled from
(-0.2, 0.2) x (-0.2, 0.2) x (-0.4, 0.4) every `resample_every` tree levels; an iteration in
which more than half the rollouts fell is dropped and the samples of its parent and
grandparent are discarded (their subtree leaves leave the frontier). A tree is restarted
from a fresh stand after `tree_iterations` iterations or when its frontier is empty.

Output: OUT/w<worker>_s<shard>/ rosbag2 MCAP bag folders (gaitnet_tools.bag_format), closed
every `shard_iterations` iterations, plus OUT/w<worker>_state.pkl (the search state) written
right after each shard closes, so a kill loses at most one shard and `--resume` continues.

Topic /costmap/sample, std_msgs/msg/Float32MultiArray, one message per sample. The layout's
dims are consecutive segments of `data` (label, size; stride = size), SAMPLE_SEGMENTS:
    xc (18)        x_c of the start state (gaitnet_planner.observations.build_xc)
    maps (100)     4 legs x 5 x 5 normalised costs, [leg, row = dx index, col = dy index]
    costs (100)    the raw costs (inf = failed)
    factors (700)  7 factors x 4 legs x 5 x 5 (costs.FACTOR_NAMES order; nan = failed)
    meta (7)       worker, tree, node, parent, depth, rollouts fallen, branch (depth-1 node)
Topic /costmap/discard, std_msgs/msg/Float32MultiArray: meta-less list of node ids whose
samples are withdrawn (layout dim 'discarded_nodes').
"""

from __future__ import annotations

import argparse
import copy
from dataclasses import MISSING, asdict, dataclass, field, fields
import math
import os
from pathlib import Path
import pickle
import shutil
import signal
import sys
import time
from typing import Any

import costs
from gaitnet_common.constants import NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_common.types import FootstepAction
from gaitnet_control.controller import Controller, ControllerConfig
from gaitnet_planner.observations import build_xc
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_tools.bag_format import BagWriter
import mujoco
import numpy as np
from tqdm import tqdm

GRID = 5
PITCH = 0.075
SAMPLE_TOPIC = '/costmap/sample'
DISCARD_TOPIC = '/costmap/discard'
MSG_TYPE = 'std_msgs/msg/Float32MultiArray'
SAMPLE_SEGMENTS: tuple[tuple[str, int], ...] = (
    ('xc', 18), ('maps', NUM_LEGS * GRID * GRID), ('costs', NUM_LEGS * GRID * GRID),
    ('factors', costs.NUM_FACTORS * NUM_LEGS * GRID * GRID), ('meta', 7),
)
META_FIELDS: tuple[str, ...] = ('worker', 'tree', 'node', 'parent', 'depth', 'fallen', 'branch')
U_RANGE = np.array([0.2, 0.2, 0.4])
SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass
class Args:
    out: str = 'data/costmaps'
    """output folder (bag shards + search state)"""
    budget_minutes: float = 45.0
    """wall-time budget of this invocation, min (the run stops cleanly after it)"""
    seed: int = 0
    """seed of the search (worker k draws from the seed sequence (seed, k))"""
    workers: int = 1
    """worker processes, each with its own trees and shards"""
    resume: bool = False
    """continue the search saved in OUT (otherwise OUT must hold no state)"""
    smoke: bool = False
    """tiny run for tests: 1 iteration, 0.1 s swings, 0.02 s settle (seconds)"""
    iterations: int = 0
    """stop after this many iterations per worker (0 = budget only)"""
    swing_duration: float = 0.2
    """s, swing time of every footstep (thesis data collection: 0.2 s)"""
    settle: float = 0.05
    """s, rollout time after the swing's planned end"""
    root_settle: float = 0.3
    """s in WALK (u = 0) before a new tree's root state is taken"""
    keep_best: int = 10
    """best outcomes per iteration kept as children"""
    resample_every: int = 2
    """a child at a depth divisible by this gets a new random u"""
    tree_iterations: int = 12
    """iterations per tree before a fresh tree is started"""
    fall_fraction: float = 0.5
    """an iteration with more than this share of fallen rollouts is dropped"""
    shard_iterations: int = 8
    """iterations per bag shard (= checkpoint period)"""
    fall_check_ticks: int = 10
    """control ticks between fall checks inside a rollout"""


def parse_args(cls: type, argv: list[str] | None = None) -> Any:
    """A dataclass instance from the command line: --field-name, bools as flags."""
    parser = argparse.ArgumentParser(description=sys.modules['__main__'].__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = _field_docs(cls)
    for f in fields(cls):
        name = '--' + f.name.replace('_', '-')
        default = f.default if f.default is not MISSING else f.default_factory()
        if isinstance(default, bool):
            parser.add_argument(name, action=argparse.BooleanOptionalAction, default=default,
                                help=docs.get(f.name, ''))
        else:
            parser.add_argument(name, type=type(default), default=default,
                                help=f'{docs.get(f.name, "")} (default: {default})')
    return cls(**vars(parser.parse_args(argv)))


def _field_docs(cls: type) -> dict[str, str]:
    """Field docstrings (the string literal under each field) of a dataclass."""
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body
    docs = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) \
                and isinstance(b.value, ast.Constant):
            docs[a.target.id] = str(b.value.value)
    return docs


# ----------------------------------------------------------------------------- snapshots


@dataclass
class Snapshot:
    """Everything needed to continue a robot: MuJoCo integration state + sim command fields
    + the controller's state (its kinematics model and OSQP solvers are recomputed or
    re-warm-started every tick, so they are shared, not copied)."""

    physics: np.ndarray
    tick: int
    command: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    has_command: bool
    controller: dict[str, Any]


_SHARED_CONTROLLER_FIELDS = ('kin', 'mpc')


def snapshot(sim: Go1Sim, ctrl: Controller) -> Snapshot:
    physics = np.empty(mujoco.mj_stateSize(sim.model, SPEC))
    mujoco.mj_getState(sim.model, sim.data, physics, SPEC)
    command = (sim._kp.copy(), sim._kd.copy(), sim._offset.copy(), sim._tau.copy())
    state = {k: v for k, v in ctrl.__dict__.items() if k not in _SHARED_CONTROLLER_FIELDS}
    return Snapshot(physics, sim.tick, command, sim.has_command, copy.deepcopy(state))


def restore(sim: Go1Sim, ctrl: Controller, snap: Snapshot) -> None:
    mujoco.mj_setState(sim.model, sim.data, snap.physics, SPEC)
    sim.forward()
    sim.tick = snap.tick
    sim._kp, sim._kd, sim._offset = (a.copy() for a in snap.command[:3])
    sim._tau = snap.command[3].copy()
    sim.has_command = snap.has_command
    ctrl.__dict__.update(copy.deepcopy(snap.controller))
    reset_solvers(ctrl)


def reset_solvers(ctrl: Controller) -> None:
    """The controller's OSQP solvers to one start (zero warm start, initial rho), so that a
    rollout from a snapshot does not depend on the rollouts run before it. Only the sizes
    with at most one leg in swing are used here (one footstep at a time): ~1 ms each."""
    mpc = ctrl.mpc
    smallest = 3 * (NUM_LEGS - 1) * mpc.cfg.horizon
    for n, slot in mpc._slots.items():
        if n < smallest:
            continue
        slot.solver.update_settings(rho=mpc.cfg.rho)
        slot.solver.warm_start(x=np.zeros(n), y=np.zeros(5 * n // 3))


# ----------------------------------------------------------------------------- rollouts


@dataclass
class Node:
    id: int
    tree: int
    parent: int  # -1 for a root
    depth: int
    branch: int  # the depth-1 ancestor (its own id at depth 1, -1 for a root)
    u: np.ndarray
    snap: Snapshot


@dataclass
class Rollout:
    factors: np.ndarray  # (NUM_FACTORS,), nan when failed
    failed: bool
    fell: bool
    end: Snapshot | None


def grid_offsets() -> np.ndarray:
    """(GRID, GRID, 2) dx, dy of each cell: row -> dx, column -> dy."""
    c = (np.arange(GRID) - (GRID - 1) / 2) * PITCH
    return np.stack(np.meshgrid(c, c, indexing='ij'), axis=-1)


def fell(sim: Go1Sim, ctrl: Controller) -> bool:
    term = sim.termination()
    return bool(term.terminated) or ctrl.mode.value == 'DAMPING'


def rollout(sim: Go1Sim, ctrl: Controller, start: Snapshot, u: np.ndarray, leg: int,
            dx: float, dy: float, args: Args, keep_end: bool) -> Rollout:
    """One footstep from `start`; factors measured over swing + settle."""
    restore(sim, ctrl, start)
    nan = np.full(costs.NUM_FACTORS, np.nan)
    ctrl.set_command(u)
    ok, _ = ctrl.submit_action(FootstepAction(leg, float(dx), float(dy),
                                              args.swing_duration))
    if not ok:
        return Rollout(nan, True, False, None)
    ticks = int(round((args.swing_duration + args.settle) / sim.cfg.physics_dt))
    vj = sim._vj
    acc = np.zeros(5)
    state = sim.state()
    for t in range(ticks):
        sim.step(ctrl.step(state))
        state = sim.state()
        v, w = state.base_lin_vel, state.base_ang_vel
        acc[0] += v[2] * v[2]
        acc[1] += w[0] * w[0] + w[1] * w[1]
        acc[2] += float(state.tau @ state.tau)
        qdd = sim.data.qacc[vj]
        acc[3] += float(qdd @ qdd)
        acc[4] += (u[0] - v[0]) ** 2 + (u[1] - v[1]) ** 2 + (u[2] - w[2]) ** 2
        if (t + 1) % args.fall_check_ticks == 0 and fell(sim, ctrl):
            return Rollout(nan, True, True, None)
    if fell(sim, ctrl):
        return Rollout(nan, True, True, None)
    contact = np.asarray(state.foot_contact, dtype=bool)
    if ctrl.legs.swings[leg] is not None or not contact[leg] or contact.sum() < 3:
        return Rollout(nan, True, False, None)
    d = sim.data
    com = d.subtree_com[sim.index.base_body][:2]
    feet_world = d.site_xpos[sim.index.foot_sites][:, :2]
    factors = np.empty(costs.NUM_FACTORS)
    factors[:5] = acc / ticks
    factors[5] = costs.inscribed_circle_radius(com, feet_world[contact])
    factors[6] = costs.foot_hip_distance(state.foot_pos_base[:, :2], np.array(NOMINAL_FOOT_XY))
    return Rollout(factors, False, False, snapshot(sim, ctrl) if keep_end else None)


# ----------------------------------------------------------------------------- search state


@dataclass
class SearchState:
    worker: int
    rng: np.random.Generator
    next_node: int = 0
    next_tree: int = 0
    next_shard: int = 0
    tree_done: int = 0  # iterations run in the current tree
    frontier: list[Node] = field(default_factory=list)
    parents: dict[int, int] = field(default_factory=dict)  # expanded/created node -> parent
    samples: int = 0
    discarded: int = 0
    dropped: int = 0
    iterations: int = 0
    rollouts: int = 0
    collect_seconds: float = 0.0


def random_u(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-U_RANGE, U_RANGE)


def new_root(sim: Go1Sim, ctrl: Controller, st: SearchState, args: Args) -> Node:
    """A fresh stand: reset, stand up, WALK for root_settle s at u = 0."""
    sim.reset(seed=0)
    ctrl.reset()
    ctrl.set_command(np.zeros(3))
    state = sim.state()
    walk_ticks = 0
    while walk_ticks < int(round(args.root_settle / sim.cfg.physics_dt)):
        sim.step(ctrl.step(state))
        state = sim.state()
        walk_ticks += ctrl.mode.value == 'WALK'
        if sim.tick > 10000:
            raise RuntimeError('controller did not reach WALK in 10 s')
    node = Node(st.next_node, st.next_tree, -1, 0, -1, random_u(st.rng), snapshot(sim, ctrl))
    st.parents[node.id] = -1
    st.next_node += 1
    st.next_tree += 1
    st.tree_done = 0
    return node


def ancestors(st: SearchState, node_id: int) -> list[int]:
    out = []
    p = st.parents.get(node_id, -1)
    while p >= 0:
        out.append(p)
        p = st.parents.get(p, -1)
    return out


def pack_sample(xc: np.ndarray, maps: np.ndarray, raw: np.ndarray, factors: np.ndarray,
                meta: list[float]) -> bytes:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension
    parts = [xc, maps, raw, factors, np.asarray(meta, dtype=float)]
    msg = Float32MultiArray()
    for (label, size), part in zip(SAMPLE_SEGMENTS, parts, strict=True):
        if part.size != size:
            raise ValueError(f'segment {label}: {part.size} values, expected {size}')
        msg.layout.dim.append(MultiArrayDimension(label=label, size=size, stride=size))
    msg.data = np.concatenate([p.ravel() for p in parts]).astype(np.float32).tolist()
    return serialize_message(msg)


def pack_discard(node_ids: list[int]) -> bytes:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension
    msg = Float32MultiArray()
    msg.layout.dim.append(MultiArrayDimension(label='discarded_nodes', size=len(node_ids),
                                              stride=len(node_ids)))
    msg.data = [float(n) for n in node_ids]
    return serialize_message(msg)


def unpack_sample(data: list[float] | np.ndarray) -> dict[str, np.ndarray]:
    """A sample message's data -> {'xc': (18,), 'maps': (4, 5, 5), 'costs': (4, 5, 5),
    'factors': (7, 4, 5, 5), 'meta': {...}}."""
    flat = np.asarray(data, dtype=np.float32)
    out: dict[str, Any] = {}
    i = 0
    for label, size in SAMPLE_SEGMENTS:
        out[label] = flat[i:i + size]
        i += size
    out['maps'] = out['maps'].reshape(NUM_LEGS, GRID, GRID)
    out['costs'] = out['costs'].reshape(NUM_LEGS, GRID, GRID)
    out['factors'] = out['factors'].reshape(costs.NUM_FACTORS, NUM_LEGS, GRID, GRID)
    out['meta'] = {k: int(v) for k, v in zip(META_FIELDS, out['meta'])}
    return out


class ShardWriter:
    """Bag shards OUT/w<k>_s<n>/, each closed after `shard_iterations` iterations."""

    def __init__(self, out: Path, st: SearchState) -> None:
        self.out, self.st = out, st
        self.bag: BagWriter | None = None
        self.t_ns = 0

    def _open(self) -> BagWriter:
        if self.bag is None:
            self.bag = BagWriter(self.out / f'w{self.st.worker}_s{self.st.next_shard:05d}')
            self.bag.add_topic(SAMPLE_TOPIC, MSG_TYPE)
            self.bag.add_topic(DISCARD_TOPIC, MSG_TYPE)
        return self.bag

    def write(self, topic: str, data: bytes) -> None:
        self.t_ns += 1_000_000
        self._open().write(topic, data, self.st.next_shard * 10**12 + self.t_ns)

    def close(self) -> None:
        if self.bag is not None:
            self.bag.close()
            self.bag = None
            self.st.next_shard += 1
            self.t_ns = 0


def state_path(out: Path, worker: int) -> Path:
    return out / f'w{worker}_state.pkl'


def save_state(out: Path, st: SearchState) -> None:
    tmp = state_path(out, st.worker).with_suffix('.tmp')
    with open(tmp, 'wb') as f:
        pickle.dump(st, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, state_path(out, st.worker))


def load_or_init_state(out: Path, worker: int, args: Args) -> SearchState:
    path = state_path(out, worker)
    if path.exists() and not args.resume:
        raise SystemExit(f'{path} exists: pass --resume to continue, or use another --out')
    if path.exists():
        with open(path, 'rb') as f:
            st: SearchState = pickle.load(f)
    else:
        st = SearchState(worker, np.random.default_rng([args.seed, worker]))
    # Shards not covered by the saved state (killed mid-shard) are removed: the state
    # replays them.
    for d in out.glob(f'w{worker}_s*'):
        if d.is_dir() and int(d.name.split('_s')[1]) >= st.next_shard:
            shutil.rmtree(d)
    return st


# ----------------------------------------------------------------------------- the search


def run_iteration(sim: Go1Sim, ctrl: Controller, st: SearchState, node: Node,
                  args: Args) -> tuple[dict[str, Any] | None, list[tuple[float, Rollout, int]]]:
    """All 4 x 25 rollouts from `node`. Returns (sample or None if dropped, ranked outcomes)."""
    restore(sim, ctrl, node.snap)
    xc = build_xc(sim.state(), node.u)
    offsets = grid_offsets()
    factors = np.full((costs.NUM_FACTORS, NUM_LEGS, GRID, GRID), np.nan)
    failed = np.zeros((NUM_LEGS, GRID, GRID), dtype=bool)
    n_fell = 0
    outcomes: list[tuple[float, Rollout, int]] = []
    for leg in range(NUM_LEGS):
        for i in range(GRID):
            for j in range(GRID):
                r = rollout(sim, ctrl, node.snap, node.u, leg, *offsets[i, j], args, True)
                st.rollouts += 1
                factors[:, leg, i, j] = r.factors
                failed[leg, i, j] = r.failed
                n_fell += r.fell
                if not r.failed:
                    cost = float(costs.combine(r.factors))
                    outcomes.append((cost, r, leg))
    if n_fell > args.fall_fraction * NUM_LEGS * GRID * GRID:
        return None, []
    raw = costs.combine(np.moveaxis(factors, 0, -1), failed)
    maps = costs.normalize_maps(raw)
    outcomes.sort(key=lambda o: o[0])
    sample = dict(xc=xc, maps=maps, raw=raw, factors=factors, fallen=n_fell)
    return sample, outcomes[:args.keep_best]


def worker_main(worker: int, args: Args) -> dict[str, Any]:
    import torch
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    st = load_or_init_state(out, worker, args)
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    ctrl = Controller(ControllerConfig())
    writer = ShardWriter(out, st)
    stop = {'flag': False}

    def on_signal(signum: int, frame: object) -> None:
        stop['flag'] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    t_start = time.monotonic()
    budget = args.budget_minutes * 60.0
    done_here = 0
    shard_iters = 0
    bar = tqdm(desc=f'w{worker}', unit='it', mininterval=10.0, position=worker,
               initial=st.iterations)
    while not stop['flag'] and time.monotonic() - t_start < budget \
            and not (args.iterations and done_here >= args.iterations):
        t_it = time.monotonic()
        if not st.frontier or st.tree_done >= args.tree_iterations:
            st.frontier = [new_root(sim, ctrl, st, args)]
        node = st.frontier.pop(int(st.rng.integers(len(st.frontier))))
        sample, best = run_iteration(sim, ctrl, st, node, args)
        st.iterations += 1
        st.tree_done += 1
        done_here += 1
        if sample is None:
            st.dropped += 1
            withdrawn = ancestors(st, node.id)[:2]
            if withdrawn:
                writer.write(DISCARD_TOPIC, pack_discard(withdrawn))
                st.discarded += len(withdrawn)
                top = withdrawn[-1]
                st.frontier = [n for n in st.frontier
                               if n.id != top and top not in ancestors(st, n.id)]
        else:
            meta = [worker, node.tree, node.id, node.parent, node.depth, sample['fallen'],
                    node.branch]
            writer.write(SAMPLE_TOPIC, pack_sample(sample['xc'], sample['maps'],
                                                   sample['raw'], sample['factors'], meta))
            st.samples += 1
            for _, r, _leg in best:
                depth = node.depth + 1
                u = random_u(st.rng) if depth % args.resample_every == 0 else node.u
                child = Node(st.next_node, node.tree, node.id, depth,
                             node.branch if node.depth >= 1 else st.next_node, u, r.end)
                st.parents[child.id] = node.id
                st.next_node += 1
                st.frontier.append(child)
        st.collect_seconds += time.monotonic() - t_it
        shard_iters += 1
        if shard_iters >= args.shard_iterations:
            writer.close()
            save_state(out, st)
            shard_iters = 0
        bar.update(1)
        rate = st.samples / max(st.collect_seconds, 1e-9) * 60.0
        bar.set_postfix(samples=st.samples, dropped=st.dropped, per_min=f'{rate:.2f}',
                        refresh=False)
    writer.close()
    save_state(out, st)
    bar.close()
    summary = {k: v for k, v in asdict(st).items()
               if k in ('worker', 'samples', 'discarded', 'dropped', 'iterations', 'rollouts',
                        'collect_seconds', 'next_tree')}
    summary['samples_per_minute'] = st.samples / max(st.collect_seconds, 1e-9) * 60.0
    return summary


def main(argv: list[str] | None = None) -> int:
    args = parse_args(Args, argv)
    if args.smoke:
        args.iterations = args.iterations or 1
        args.swing_duration = 0.1
        args.settle = 0.02
        args.root_settle = 0.02
        args.shard_iterations = 1
        args.budget_minutes = min(args.budget_minutes, 2.0)
    if args.workers < 1:
        raise SystemExit('--workers must be >= 1')
    print(f'collect_costmaps: {asdict(args)}', flush=True)
    if args.workers == 1:
        summaries = [worker_main(0, args)]
    else:
        import multiprocessing as mp
        with mp.get_context('spawn').Pool(args.workers) as pool:
            summaries = pool.starmap(worker_main, [(k, args) for k in range(args.workers)])
    for s in summaries:
        print('collect_costmaps: ' + ', '.join(
            f'{k}={v:.2f}' if isinstance(v, float) else f'{k}={v}' for k, v in s.items()),
            flush=True)
    total = sum(s['samples'] for s in summaries)
    print(f'collect_costmaps: {total} samples in {Path(args.out)}', flush=True)
    return 0 if math.isfinite(total) else 1


if __name__ == '__main__':
    sys.exit(main())
