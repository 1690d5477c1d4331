"""Collect footstep cost-map training data on flat ground (thesis 3.3.2).

    python training/collect_costmaps.py --out data/costmaps --budget-minutes 45
    python training/collect_costmaps.py --out data/costmaps --budget-minutes 30 --resume
    python training/collect_costmaps.py --out /tmp/cm --smoke

One *iteration* expands one tree node (a saved sim + controller state and a command u): for
each leg and each cell of its 5x5 grid (0.075 m pitch around the nominal foot) that single
footstep (0.2 s swing) is executed at 1 kHz from the node's state and the rollout runs on
for a short settle; the seven cost factors of gaitnet_training/costs.py are measured. This is the
thesis' 100 parallel robots in 4 groups of 25: the 100 rollouts run as one batch (`--batch`
robots at a time, default all 100) on the rollout engine (gaitnet_training/rollout.py: a Collector
holds `batch` flat-terrain Go1Sims and one BatchController). Each robot is restored from
the node's Snapshot (Go1Sim.snapshot + BatchController.snapshot, through their public
restore, with fresh MPC solvers), so an outcome depends on the node, u and the footstep
alone: not on the batch size, the robot's row or the rollouts run before (tested). The
integrated factors (vz^2, roll/pitch rate, tau^2, qacc^2, tracking error) are summed per
tick over the batch. A rollout has fallen when its sim reports a failure or its controller
enters DAMPING (the engine ends it there, checked every tick); the collector's sims check
failures only, no time-out or out-of-bounds (collector_sim_config), so a tree can run past
any episode length. Costs -> per-leg maps normalised to [0, 1] (failed -> 1) -> one
sample. The 10 best non-failed outcomes (of the 100) become child nodes; random leaves are
expanded; u is resampled from (-0.2, 0.2) x (-0.2, 0.2) x (-0.4, 0.4) every
`resample_every` tree levels; an iteration in which more than half the rollouts fell is
dropped and the samples of its parent and grandparent are discarded (their subtree leaves
leave the frontier). A tree is restarted from a fresh stand (on the engine's robot 0)
after `tree_iterations` iterations or when its frontier is empty.

Output: OUT/w<worker>_s<shard>/ rosbag2 MCAP bag folders (gaitnet_tools.bag_format), closed
every `shard_iterations` iterations, plus OUT/w<worker>_state.pkl (the search state) written
right after each shard closes, so a kill loses at most one shard and `--resume` continues.
The state is a pickle of project and numpy types only, read back by read_state through a
restricted unpickler (StateUnpickler) that refuses any other global, so a crafted file
cannot run code; train_costmap.py reads it the same way.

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

from dataclasses import asdict, dataclass, field, replace
import functools
import math
import os
from pathlib import Path
import pickle
import shutil
import signal
import threading
import time
from typing import Any

from gaitnet_common.constants import COSTMAP_GRID, COSTMAP_PITCH, NOMINAL_FOOT_XY, NUM_LEGS
from gaitnet_common.types import FootstepAction
from gaitnet_control.batch_controller import BatchController, ControllerSnapshot
from gaitnet_control.controller import Controller, ControllerConfig
from gaitnet_planner.observations import build_xc
from gaitnet_sim.sim import Go1Sim, SimConfig, SimSnapshot
from gaitnet_sim.terminations import (
    BAD_ORIENTATION,
    FOOT_IN_VOID,
    ROOT_HEIGHT,
    TerminationConfig,
)
from gaitnet_sim.terrain import TerrainConfig
from gaitnet_tools.bag_format import BagWriter
import numpy as np
from tqdm import tqdm

from gaitnet_training import costs
from gaitnet_training.cli import parse_dataclass
from gaitnet_training.fanout import check_backend, fan_out
from gaitnet_training.outputs import atomic_write_text
from gaitnet_training.rollout import Rollout

GRID = COSTMAP_GRID  # cost-map cells per side
PITCH = COSTMAP_PITCH  # m between cells
SAMPLE_TOPIC = '/costmap/sample'
DISCARD_TOPIC = '/costmap/discard'
MSG_TYPE = 'std_msgs/msg/Float32MultiArray'
SAMPLE_SEGMENTS: tuple[tuple[str, int], ...] = (
    ('xc', 18), ('maps', NUM_LEGS * GRID * GRID), ('costs', NUM_LEGS * GRID * GRID),
    ('factors', costs.NUM_FACTORS * NUM_LEGS * GRID * GRID), ('meta', 7),
)
META_FIELDS: tuple[str, ...] = ('worker', 'tree', 'node', 'parent', 'depth', 'fallen', 'branch')
U_RANGE = np.array([0.2, 0.2, 0.4])


@dataclass
class Args:
    out: str = 'data/costmaps'
    """output folder (bag shards + search state)"""
    budget_minutes: float = 45.0
    """wall-time budget of this invocation, min (the run stops cleanly after it)"""
    seed: int = 0
    """seed of the search (worker k draws from the seed sequence (seed, k))"""
    workers: int = 1
    """worker processes (or Ray actors), each with its own trees and shards"""
    backend: str = 'mp'
    """the workers on a local process pool ('mp') or on Ray actors ('ray': a local instance
    unless --ray-address names a cluster; OUT must then be storage every node shares)"""
    ray_address: str = ''
    """with --backend ray: the cluster to join (e.g. 'auto' or 'HEAD_IP:6379')"""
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
    batch: int = 100
    """robots the engine steps together (an iteration's 100 rollouts run in
    ceil(100 / batch) batches; the factors do not depend on it)"""
    mpc_solver: str = ''
    """QP solver of the rollouts' MPC (gaitnet_control.mpc.SOLVERS; '' = the controller's
    default, ControllerConfig.mpc_solver, the one the planner is deployed with)"""


# ----------------------------------------------------------------------------- the engine

# The collector's sims end a rollout on failures only: on flat ground a time-out (a tree
# can run past any episode_duration) or leaving the terrain's task area is no fall, and
# the engine stops every robot whose sim reports done.
FAILURE_TERMS: tuple[str, ...] = (BAD_ORIENTATION, ROOT_HEIGHT, FOOT_IN_VOID)
ROLLOUTS = NUM_LEGS * GRID * GRID  # rollouts per iteration


def collector_sim_config() -> SimConfig:
    """Flat terrain; only the failure terms end an episode (see FAILURE_TERMS)."""
    return SimConfig(terrain=TerrainConfig(kind='flat'),
                     termination=TerminationConfig(enabled=FAILURE_TERMS))


@dataclass
class Snapshot:
    """A robot to continue: its sim (Go1Sim.snapshot) and controller (BatchController
    .snapshot of its row); restored into any row of a Collector with fresh MPC solvers."""

    sim: SimSnapshot
    controller: ControllerSnapshot


def snapshot(sim: Go1Sim, ctrl: Controller) -> Snapshot:
    """The state of a single-robot pair (e.g. a policy's episode) as a node snapshot."""
    return Snapshot(sim.snapshot(), ctrl.snapshot())


@dataclass
class Outcome:
    factors: np.ndarray  # (NUM_FACTORS,), nan when failed
    failed: bool
    fell: bool
    end: Snapshot | None


class Collector:
    """`batch` flat-terrain sims and one BatchController on the rollout engine
    (gaitnet_training/rollout.py), which steps the single-footstep rollouts of a node together.

    Every rollout starts from the node's snapshot restored with fresh MPC solvers, so its
    outcome depends on the snapshot, the command and the footstep alone (not on the batch
    size, its row, or the rollouts run before it). Footsteps are submitted as a ROS message
    carries them (Rollout.submit: float32 fields). Falls: the engine ends a robot whose
    sim reports a failure or whose controller enters DAMPING (damping_ends), every tick.
    """

    def __init__(self, batch: int = ROLLOUTS, cfg: ControllerConfig | None = None) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f'batch must be a positive integer, got {batch!r}')
        cfg = cfg or ControllerConfig()
        self.n = int(batch)
        self.sims = [Go1Sim(collector_sim_config()) for _ in range(self.n)]
        self.ctrl = BatchController(self.n, cfg)
        self.eng = Rollout(self.sims, self.ctrl, damping_ends=True, on_tick=self._measure)
        self.fresh = BatchController(1, cfg).snapshot(0)  # a just-constructed controller
        self.u = np.zeros((self.n, 3))
        self.acc = np.zeros((self.n, 5))  # per-tick sums of the five integrated factors
        self._vj = [sim.index.qvel_joints for sim in self.sims]

    def _measure(self, eng: Rollout, rows: np.ndarray) -> None:
        """Add the state after each physics step to the sums (called after control of every
        tick with the state read at its start; the start state, tick 0, is not counted)."""
        rows = rows[eng.ticks_of[rows] > 0]
        if rows.size == 0:
            return
        s, u = eng.states, self.u[rows]
        v, w, tau = s.base_lin_vel[rows], s.base_ang_vel[rows], s.tau[rows]
        qdd = np.stack([self.sims[i].data.qacc[self._vj[i]] for i in rows])
        acc = self.acc
        acc[rows, 0] += v[:, 2] * v[:, 2]
        acc[rows, 1] += w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1]
        acc[rows, 2] += (tau * tau).sum(axis=1)
        acc[rows, 3] += (qdd * qdd).sum(axis=1)
        acc[rows, 4] += ((u[:, 0] - v[:, 0]) ** 2 + (u[:, 1] - v[:, 1]) ** 2
                         + (u[:, 2] - w[:, 2]) ** 2)

    def restore(self, i: int, snap: Snapshot) -> None:
        """Row i continues from `snap` (sim + controller, fresh MPC solvers)."""
        self.sims[i].restore(snap.sim)
        self.ctrl.restore(i, snap.controller, fresh_solvers=True)

    def rollouts(self, start: Snapshot, u: np.ndarray, steps: list[tuple[int, float, float]],
                 args: Args, keep_end: bool = True) -> list[Outcome]:
        """One footstep (leg, dx, dy) per robot from `start` at command u, all stepped
        together: swing_duration + settle s; factors measured over those ticks."""
        if not 0 < len(steps) <= self.n:
            raise ValueError(f'{len(steps)} rollouts for a batch of {self.n}')
        nan = np.full(costs.NUM_FACTORS, np.nan)
        out: list[Outcome | None] = [None] * len(steps)
        go = []
        for i, (leg, dx, dy) in enumerate(steps):
            self.restore(i, start)
            self.ctrl.set_command(i, u)
            self.u[i] = u
            ok, _ = self.eng.submit(i, FootstepAction(leg, float(dx), float(dy),
                                                      args.swing_duration))
            if ok:
                go.append(i)
            else:
                out[i] = Outcome(nan, True, False, None)
        rows = np.array(go, dtype=np.int64)
        ticks = int(round((args.swing_duration + args.settle) / self.sims[0].cfg.physics_dt))
        if rows.size:
            self.acc[rows] = 0.0
            self.eng.start(rows)  # read + control of tick 1 (the footstep starts there)
            self.eng.advance(ticks, rows, final=True)
            live = rows[self.eng.active[rows]]
            if live.size:  # the state after the last physics step
                self.eng.read(live)
                self._measure(self.eng, live)
        states = self.eng.states
        for i in rows:
            term = self.eng.term[i]
            if term.done:
                if not term.terminated:
                    raise RuntimeError(f'rollout ended by {term.reason}, which '
                                       'collector_sim_config disables')
                out[i] = Outcome(nan, True, True, None)
                continue
            leg = steps[i][0]
            contact = np.asarray(states.foot_contact[i], dtype=bool)
            if self.ctrl.in_swing[i, leg] or not contact[leg] or contact.sum() < 3:
                out[i] = Outcome(nan, True, False, None)
                continue
            sim = self.sims[i]
            com = sim.data.subtree_com[sim.index.base_body][:2]
            feet_world = sim.data.site_xpos[sim.index.foot_sites][:, :2]
            factors = np.empty(costs.NUM_FACTORS)
            factors[:5] = self.acc[i] / ticks
            factors[5] = costs.inscribed_circle_radius(com, feet_world[contact])
            factors[6] = costs.foot_hip_distance(states.foot_pos_base[i, :, :2],
                                                 np.array(NOMINAL_FOOT_XY))
            end = Snapshot(sim.snapshot(), self.ctrl.snapshot(i)) if keep_end else None
            out[i] = Outcome(factors, False, False, end)
        return out  # type: ignore[return-value]

    def stand(self, settle: float) -> Snapshot:
        """A fresh stand on row 0: reset, stand up, then `settle` s in WALK at u = 0."""
        sim, ctrl, eng = self.sims[0], self.ctrl, self.eng
        sim.reset(seed=0)
        ctrl.restore(0, self.fresh, fresh_solvers=True)
        ctrl.set_command(0, np.zeros(3))
        row = np.array([0])
        walk_ticks = int(round(settle / sim.cfg.physics_dt))
        eng.start(row, observe=walk_ticks > 0)
        walked = 0
        while walked < walk_ticks:
            walked += ctrl.mode_of(0).value == 'WALK'
            eng.advance(1, row, final=walked >= walk_ticks)
            if not eng.active[0]:
                raise RuntimeError(f'the robot fell while standing up ({eng.term[0].reason})')
            if sim.tick > 10000:
                raise RuntimeError('controller did not reach WALK in 10 s')
        return Snapshot(sim.snapshot(), ctrl.snapshot(0))


def controller_config(args: Args) -> ControllerConfig:
    """The rollouts' controller: the default one, with --mpc-solver if given."""
    cfg = ControllerConfig()
    if args.mpc_solver:
        cfg = replace(cfg, mpc_solver=args.mpc_solver)  # validated (ValueError)
    return cfg


def grid_offsets() -> np.ndarray:
    """(GRID, GRID, 2) dx, dy of each cell: row -> dx, column -> dy."""
    c = (np.arange(GRID) - (GRID - 1) / 2) * PITCH
    return np.stack(np.meshgrid(c, c, indexing='ij'), axis=-1)


def grid_steps() -> list[tuple[int, float, float]]:
    """The ROLLOUTS footsteps of an iteration, (leg, dx, dy) in [leg, row, col] order."""
    offsets = grid_offsets()
    return [(leg, float(offsets[i, j, 0]), float(offsets[i, j, 1]))
            for leg in range(NUM_LEGS) for i in range(GRID) for j in range(GRID)]


@dataclass
class Node:
    id: int
    tree: int
    parent: int  # -1 for a root
    depth: int
    branch: int  # the depth-1 ancestor (its own id at depth 1, -1 for a root)
    u: np.ndarray
    snap: Snapshot  # the sim + controller state to expand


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


def new_root(col: Collector, st: SearchState, args: Args) -> Node:
    """A fresh stand (Collector.stand: reset, stand up, WALK for root_settle s at u = 0)."""
    node = Node(st.next_node, st.next_tree, -1, 0, -1, random_u(st.rng),
                col.stand(args.root_settle))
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


# What a search state may contain: classes of these modules and the numpy reconstructors
# below. Anything else (os.system, eval, ...) is refused.
_STATE_MODULES = ('gaitnet_training', 'gaitnet_common', 'gaitnet_control', 'gaitnet_sim',
                  'gaitnet_planner', 'numpy', 'collections')
_STATE_FUNCTIONS = {
    ('numpy._core.multiarray', 'scalar'), ('numpy.core.multiarray', 'scalar'),
    ('numpy._core.multiarray', '_reconstruct'), ('numpy.core.multiarray', '_reconstruct'),
    ('numpy._core.numeric', '_frombuffer'), ('numpy.core.numeric', '_frombuffer'),
    ('numpy.random._pickle', '__generator_ctor'),
    ('numpy.random._pickle', '__bit_generator_ctor'),
    ('numpy.random._pickle', '__randomstate_ctor'),
    ('numpy.random.bit_generator', '__pyx_unpickle_SeedSequence'),
    ('copyreg', '_reconstructor'),
}
_STATE_BUILTINS = {'dict', 'list', 'tuple', 'set', 'frozenset', 'int', 'float', 'complex',
                   'bool', 'str', 'bytes', 'bytearray', 'slice', 'range', 'object'}


class StateUnpickler(pickle.Unpickler):
    """A restricted unpickler for search states (`w*_state.pkl`).

    Only the classes of the project's and numpy's modules, the numpy reconstructors and
    plain builtin types load; any other global raises pickle.UnpicklingError, so a crafted
    file cannot run code. States whose classes are named `__main__.X` (a collector run as a
    script) or `collect_costmaps.X` (one imported from training/) resolve in this module.
    """

    def find_class(self, module: str, name: str) -> Any:
        if module in ('__main__', 'collect_costmaps'):
            module = __name__
        if module == 'builtins' and name in _STATE_BUILTINS:
            return super().find_class(module, name)
        if (module, name) in _STATE_FUNCTIONS:
            return super().find_class(module, name)
        if module.split('.')[0] in _STATE_MODULES:
            obj = super().find_class(module, name)
            if isinstance(obj, type):
                return obj
        raise pickle.UnpicklingError(f'refusing to load {module}.{name} from a search state')


def read_state(path: Path) -> SearchState:
    """A search state file through StateUnpickler; ValueError if it is not one."""
    try:
        with open(path, 'rb') as f:
            st = StateUnpickler(f).load()
    except (pickle.UnpicklingError, EOFError, AttributeError, ValueError, TypeError,
            ImportError, IndexError) as exc:
        raise ValueError(f'{path} is not a collect_costmaps.py search state '
                         f'({type(exc).__name__}: {exc})') from None
    if type(st).__name__ != 'SearchState' or not hasattr(st, 'collect_seconds'):
        raise ValueError(f'{path} is not a collect_costmaps.py search state '
                         f'(it holds a {type(st).__name__})')
    return st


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
        try:
            st = read_state(path)
        except ValueError as exc:
            raise SystemExit(f'collect_costmaps: error: {exc}') from None
        if not all(isinstance(n.snap, Snapshot) and isinstance(n.snap.__dict__.get('sim'),
                                                               SimSnapshot)
                   and isinstance(n.snap.__dict__.get('controller'), ControllerSnapshot)
                   for n in st.frontier):
            raise SystemExit(f'collect_costmaps: error: {path} holds node snapshots of '
                             'another form (an older collector): continue it with that '
                             'version, or collect into another --out')
    else:
        st = SearchState(worker, np.random.default_rng([args.seed, worker]))
    # Shards not covered by the saved state (killed mid-shard) are removed: the state
    # replays them.
    for d in out.glob(f'w{worker}_s*'):
        if d.is_dir() and int(d.name.split('_s')[1]) >= st.next_shard:
            shutil.rmtree(d)
    return st


# ----------------------------------------------------------------------------- the search


def run_iteration(col: Collector, st: SearchState, node: Node, args: Args
                  ) -> tuple[dict[str, Any] | None, list[tuple[float, Outcome, int]]]:
    """All 4 x 25 rollouts from `node` on the engine, `col.n` robots at a time. Returns
    (sample or None if dropped, the keep_best ranked outcomes (cost, outcome, leg))."""
    col.sims[0].restore(node.snap.sim)
    xc = build_xc(col.sims[0].state(), node.u)
    steps = grid_steps()
    outs: list[Outcome] = []
    for k in range(0, ROLLOUTS, col.n):
        outs += col.rollouts(node.snap, node.u, steps[k:k + col.n], args)
    st.rollouts += len(outs)
    factors = np.stack([o.factors for o in outs], axis=1).reshape(
        costs.NUM_FACTORS, NUM_LEGS, GRID, GRID)
    failed = np.array([o.failed for o in outs]).reshape(NUM_LEGS, GRID, GRID)
    n_fell = sum(o.fell for o in outs)
    if n_fell > args.fall_fraction * ROLLOUTS:
        return None, []
    outcomes = [(float(costs.combine(o.factors)), o, steps[k][0])
                for k, o in enumerate(outs) if not o.failed]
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
    col = Collector(args.batch, controller_config(args))
    writer = ShardWriter(out, st)
    stop = {'flag': False}

    def on_signal(signum: int, frame: object) -> None:
        stop['flag'] = True

    if threading.current_thread() is threading.main_thread():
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
            st.frontier = [new_root(col, st, args)]
        node = st.frontier.pop(int(st.rng.integers(len(st.frontier))))
        sample, best = run_iteration(col, st, node, args)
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


RUN_TOKEN = '.collect_run'  # written by the driver; each worker checks it sees the same


def _worker_job(job: tuple[int, Args]) -> dict[str, Any]:
    """worker_main(k, args), with this process's signal handlers as they were afterwards: a
    pool worker left with worker_main's would ignore the pool's SIGTERM when it ends."""
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    try:
        return worker_main(*job)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def collector_identity(out: Path) -> dict[str, Any]:
    """What every Ray worker must share with the driver: the commit, and OUT (the token the
    driver wrote there)."""
    from gaitnet_training.evaluation.report import git_commit

    token = out / RUN_TOKEN
    return {'commit': git_commit(),
            'out': token.read_text().strip() if token.is_file() else f'no {token} here'}


def main(argv: list[str] | None = None) -> int:
    args = parse_dataclass(Args, argv, __doc__)
    if args.smoke:
        args.iterations = args.iterations or 1
        args.swing_duration = 0.1
        args.settle = 0.02
        args.root_settle = 0.02
        args.shard_iterations = 1
        args.budget_minutes = min(args.budget_minutes, 2.0)
    if args.workers < 1:
        raise SystemExit('--workers must be >= 1')
    if not 1 <= args.batch <= ROLLOUTS:
        raise SystemExit(f'--batch must be in 1..{ROLLOUTS}')
    try:
        controller_config(args)
    except ValueError as exc:
        raise SystemExit(f'collect_costmaps: error: {exc}') from None
    if (why := check_backend(args.backend, args.ray_address or None)) is not None:
        raise SystemExit(f'collect_costmaps: error: {why}')
    # Absolute: on a Ray cluster every worker resolves it in its own working directory.
    out = Path(args.out).resolve()
    args = replace(args, out=str(out))
    for k in range(args.workers):  # before any worker starts (a worker's exit would hang)
        if state_path(out, k).exists() and not args.resume:
            raise SystemExit(f'{state_path(out, k)} exists: pass --resume to continue, or use '
                             'another --out')
    print(f'collect_costmaps: {asdict(args)}', flush=True)
    out.mkdir(parents=True, exist_ok=True)
    # Every worker writes its shards into OUT: on a cluster it must see the driver's folder.
    atomic_write_text(out / RUN_TOKEN, f'{os.getpid()}-{time.time_ns()}\n')
    jobs = fan_out(_worker_job, [(k, args) for k in range(args.workers)], args.workers,
                   args.backend, args.ray_address or None, ordered=True,
                   identity=functools.partial(collector_identity, out))
    # Pool workers stop themselves on Ctrl-C (it reaches the process group: each saves its
    # state and returns its summary), so the driver waits for them instead of terminating
    # the pool under them.
    pool = args.backend == 'mp' and args.workers > 1
    old_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN) if pool else None
    try:
        summaries = list(jobs)
    finally:
        jobs.close()
        if pool:
            signal.signal(signal.SIGINT, old_sigint)
    for s in summaries:
        print('collect_costmaps: ' + ', '.join(
            f'{k}={v:.2f}' if isinstance(v, float) else f'{k}={v}' for k, v in s.items()),
            flush=True)
    total = sum(s['samples'] for s in summaries)
    print(f'collect_costmaps: {total} samples in {Path(args.out)}', flush=True)
    return 0 if math.isfinite(total) else 1
