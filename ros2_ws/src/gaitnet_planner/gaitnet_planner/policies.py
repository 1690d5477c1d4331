"""Planner policies: one footstep decision per call from state, terrain, command and swings.

Policy protocol (gaitnet_planner.decision): reset(seed), decide(state, heightmap, u,
in_swing) -> Decision.
- SingleLegPolicy (thesis 4.3 baseline, ContactNet-like): cost maps without noise, the
  lowest-cost valid candidate over all legs, one leg at a time (no action while any leg is
  in swing), fixed 0.2 s swing.
- GaitNetPolicy: cost maps -> candidates (seeded noise) -> GaitNet actor, argmax + mean
  duration by default or sampled; cost/duration ablations come from the checkpoint config.
make_policy(PlannerConfig) builds either one from checkpoints (the planner node's entry).

The batch helpers (candidate_config, costmap_batch, candidates_batch, make_obs,
footsteps_from_actions) are the same steps for N robots, in torch, for the in-process
training and evaluation loops; the policies themselves run numpy snapshots of the models
(networks.CostMapInference, GaitNetActorInference) on one thread.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
import re
from typing import Any

from gaitnet_common.constants import NO_ACTION, NUM_LEGS, SWING_DURATION_RANGE, XC_DIM
from gaitnet_common.geometry import quat_to_mat, support_margins
from gaitnet_common.params import check_ranges, param
from gaitnet_common.types import FootstepAction, HeightMap, RobotState
import numpy as np
import torch

from gaitnet_planner.candidates import (
    CandidateConfig,
    Candidates,
    make_candidates,
    make_candidates_batch,
)
from gaitnet_planner.checkpoints import (
    CheckpointError,
    checkpoint_meta,
    default_model_path,
    find_model,
    load_costmap,
    load_gaitnet,
    model_dirs,
)
from gaitnet_planner.decision import Decision, Policy
from gaitnet_planner.networks import (
    CostMapInference,
    CostMapModel,
    GaitNetActorCritic,
    GaitNetActorInference,
    GaitNetConfig,
    GaitNetObs,
)
from gaitnet_planner.observations import build_xc, build_xg
from gaitnet_planner.registry import (
    ABLATION_COST,
    ABLATION_DURATION,
    DEFAULT_POLICY,
    KIND_SCRIPTED,
    KIND_SINGLE_LEG,
    POLICY_NAMES,
    policy_entry,
)
from gaitnet_planner.scripted import PATTERNS, ScriptedConfig
from gaitnet_planner.scripted_policy import ScriptedPolicy

POLICY_KINDS = POLICY_NAMES  # the policy names of gaitnet_planner.registry


@dataclass
class PlannerConfig:
    """Planner node parameters (config/planner.yaml mirrors these defaults but `policy`,
    whose default is the registry's alone)."""

    policy: str = param(
        DEFAULT_POLICY,
        'a name of gaitnet_planner.registry.POLICIES', choices=POLICY_KINDS)
    costmap_model: str = param('', "checkpoint path; '' = the net a GaitNet policy was "
                                   "trained with (by sha256), models/costmap.pt for single_leg")
    gaitnet_model: str = param('', "checkpoint path; '' = models/<policy>.pt")
    sample: bool = param(False, 'GaitNet: sample the action instead of argmax + mean duration')
    noise: bool = param(
        True,
        'GaitNet: exploration noise on the cost maps (always off for single_leg)')
    noise_std: float = param(0.05, 'std of the cost-map noise (costs span [0, 1])', lo=0.0)
    top_k: int = param(
        0,
        "candidates per leg; 0 = the GaitNet checkpoint's (8 for single_leg)", lo=0)
    extra_margin: float = param(
        0.0,
        'm, extra clearance from voids beyond the foot radius', lo=0.0)
    support_filter: bool = param(
        False,
        "Support filter (not in the thesis): no step for a leg whose liftoff leaves the base's "
        "ground projection more than -min_support_margin m outside the other feet's triangle")
    min_support_margin: float = param(
        -0.03,
        'm, signed (gaitnet_common.geometry.support_margins)', lo=-1.0, hi=1.0)
    # On in the planner (docs/ppo_training.md); GaitNetPolicy's own default is off.
    overlap_min_speed: float = param(
        0.12,
        'm/s, overlap rule (not in the thesis): while a leg is in swing, GaitNet may lift a '
        'second one only when the commanded planar speed is at least this; 0 = always (the '
        'thesis)', lo=0.0)
    seed: int = param(0, 'seed of the noise and the sampling', lo=0)
    swing_duration: float = param(
        0.2,
        "s, single_leg's fixed swing duration",
        lo=SWING_DURATION_RANGE[0], hi=SWING_DURATION_RANGE[1])
    scripted_pattern: str = param(
        'crawl',
        'scripted: crawl | diagonal | free (gaitnet_planner.scripted)', choices=tuple(PATTERNS))
    stale_timeout_s: float = param(
        0.5,
        's, older state/heightmap inputs -> no decision', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_ranges(self)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def costmap_batch(model: CostMapModel, xc: np.ndarray) -> np.ndarray:
    """(N, 18) x_c -> (N, 4, 5, 5) float32 cost maps, no gradient."""
    with torch.inference_mode():
        return model(torch.from_numpy(np.ascontiguousarray(xc, dtype=np.float32))).numpy()


def make_obs(xg: np.ndarray, candidates: Candidates) -> GaitNetObs:
    """GaitNet inputs from x_g (N, 25) and batched candidates (N, K) (or (25,) and (K,))."""
    xg = np.asarray(xg, dtype=np.float32)
    feats = candidates.features()
    noaction = candidates.noaction
    if xg.ndim == 1:
        xg, feats, noaction = xg[None], feats[None], noaction[None]
    return GaitNetObs(torch.from_numpy(xg), torch.from_numpy(feats),
                      torch.from_numpy(np.ascontiguousarray(noaction)))


def footstep_from_choice(candidates: Candidates, index: int, duration: float,
                         probability: float = 1.0,
                         duration_range: tuple[float, float] = SWING_DURATION_RANGE
                         ) -> FootstepAction:
    """The FootstepAction of candidate row `index` of one robot's (K,) candidates."""
    if candidates.noaction[index]:
        return FootstepAction(leg=NO_ACTION, probability=probability)
    lo, hi = duration_range
    return FootstepAction(leg=int(candidates.legs[index]), dx=float(candidates.dx[index]),
                          dy=float(candidates.dy[index]),
                          duration=float(np.clip(duration, lo, hi)), probability=probability)


def candidate_config(gaitnet_cfg: GaitNetConfig, **overrides: Any) -> CandidateConfig:
    """The CandidateConfig whose K_total matches a GaitNet (critic) config."""
    return CandidateConfig(**{'top_k': gaitnet_cfg.top_k,
                              'num_noaction': gaitnet_cfg.num_noaction, **overrides})


def candidates_batch(costmap: CostMapModel | CostMapInference, xc: np.ndarray,
                     valid: np.ndarray, resolution: float, in_swing: np.ndarray,
                     rng: np.random.Generator | None, cfg: CandidateConfig,
                     blocked: np.ndarray | None = None) -> tuple[np.ndarray, Candidates]:
    """N robots' cost maps (N, 4, 5, 5) and candidates (N, K): the decision's first half.

    costmap: the torch model, or its numpy snapshot (faster for small N, same numbers).
    blocked (N, 4), optional: stance legs that must not step now (e.g. overlap_blocked).
    """
    if isinstance(costmap, CostMapInference):
        maps = costmap(xc)
    else:
        maps = costmap_batch(costmap, xc)
    return maps, make_candidates_batch(maps, valid, resolution, in_swing, rng, cfg, blocked)


def footsteps_from_actions(candidates: Candidates, action: np.ndarray,
                           probability: np.ndarray | None = None,
                           duration_range: tuple[float, float] = SWING_DURATION_RANGE
                           ) -> list[FootstepAction]:
    """FootstepActions of N robots from batched candidates (N, K) and actions (N, 2)."""
    action = np.asarray(action)
    prob = np.ones(len(action)) if probability is None else np.asarray(probability)
    return [footstep_from_choice(candidates.select(i), int(action[i, 0]), float(action[i, 1]),
                                 float(prob[i]), duration_range) for i in range(len(action))]


def unsupported_legs(state: RobotState, min_margin: float | None) -> np.ndarray | None:
    """(4,) legs whose liftoff now fails the support filter; None when it is off."""
    if min_margin is None:
        return None
    feet = state.foot_pos_base @ quat_to_mat(state.base_quat).T  # world offsets from base
    return support_margins(np.zeros(2), feet[:, :2]) < min_margin


def overlap_blocked(u: np.ndarray, in_swing: np.ndarray,
                    min_speed: float) -> np.ndarray | None:
    """The overlap rule for N robots: (N, 4) legs that must not lift (all of a robot's
    while one of its legs is in swing and its commanded planar speed |u[:, :2]| is below
    min_speed; the yaw rate does not count), or None when min_speed is 0 (off).
    u (N, 3), in_swing (N, 4)."""
    if min_speed <= 0.0:
        return None
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    swinging = np.asarray(in_swing, dtype=bool).reshape(-1, NUM_LEGS).any(axis=1)
    # The tolerance makes float32 commands (the training env's x_c) and float64 ones (the
    # planner's u) agree at a speed equal to min_speed.
    slow = np.hypot(u[:, 0], u[:, 1]) < min_speed - 1e-6
    return np.repeat((swinging & slow)[:, None], NUM_LEGS, axis=1)


def blocked_legs(state: RobotState, u: np.ndarray, in_swing: np.ndarray,
                 min_margin: float | None, overlap_min_speed: float = 0.0) -> np.ndarray | None:
    """(4,) legs that must not step now, or None: the support filter (unsupported_legs)
    plus the overlap rule (overlap_blocked)."""
    blocked = unsupported_legs(state, min_margin)
    overlap = overlap_blocked(u, in_swing, overlap_min_speed)
    if overlap is None or not overlap.any():
        return blocked
    return overlap[0]


def _first_noaction(candidates: Candidates) -> int:
    return int(np.flatnonzero(candidates.noaction)[0])


class SingleLegPolicy:
    """Thesis baseline: lowest-cost candidate, one leg at a time, fixed swing duration."""

    name = 'single_leg'

    def __init__(self, costmap: CostMapModel, cfg: CandidateConfig = CandidateConfig(),
                 swing_duration: float = 0.2, min_support_margin: float | None = None) -> None:
        self.costmap = CostMapInference(costmap.eval())
        self.cfg = replace(cfg, noise=False)
        self.swing_duration = swing_duration
        self.min_support_margin = min_support_margin  # None: no support filter

    def reset(self, seed: int | None = None) -> None:
        """Deterministic policy: nothing to reset."""

    def decide(self, state: RobotState, heightmap: HeightMap, u: np.ndarray,
               in_swing: np.ndarray) -> Decision:
        xc = build_xc(state, u)
        if not np.all(np.isfinite(xc)):
            raise ValueError('non-finite robot state or command')
        maps = self.costmap(xc)
        cands = make_candidates(maps, heightmap, in_swing, None, self.cfg,
                                unsupported_legs(state, self.min_support_margin))
        k = cands.legs.shape[0]
        durations = np.where(cands.noaction, 0.0, self.swing_duration).astype(np.float32)
        chosen = _first_noaction(cands)
        steps = np.flatnonzero(~cands.noaction)
        if not np.any(np.asarray(in_swing, dtype=bool)) and steps.size:
            chosen = int(steps[np.argmin(cands.cost[steps])])
        action = footstep_from_choice(cands, chosen, self.swing_duration)
        return Decision(action, cands, maps, np.zeros(k, np.float32), durations, chosen, xc)


class GaitNetPolicy:
    """Cost maps -> candidates -> GaitNet actor on one thread; seeded noise and sampling.

    The models are snapshotted into numpy (CostMapInference, GaitNetActorInference) once,
    at construction. The noise and the sampling use separate streams of one seed, so
    switching sampling on or off leaves the noise sequence unchanged.
    """

    def __init__(self, costmap: CostMapModel, gaitnet: GaitNetActorCritic,
                 cfg: CandidateConfig | None = None, sample: bool = False, seed: int = 0,
                 name: str = 'gaitnet', min_support_margin: float | None = None,
                 overlap_min_speed: float = 0.0) -> None:
        self.costmap = CostMapInference(costmap.eval())
        self.actor = GaitNetActorInference(gaitnet.eval())
        self.cfg = cfg or candidate_config(gaitnet.cfg)
        self.sample = sample
        self.seed = seed
        self.name = name
        self.duration_range = (gaitnet.cfg.duration_min, gaitnet.cfg.duration_max)
        self.min_support_margin = min_support_margin  # None: no support filter
        self.overlap_min_speed = overlap_min_speed  # m/s; 0: the overlap rule is off
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        seed = self.seed if seed is None else seed
        self.noise_rng = np.random.default_rng([seed, 0])
        self.sample_rng = np.random.default_rng([seed, 1])

    def decide(self, state: RobotState, heightmap: HeightMap, u: np.ndarray,
               in_swing: np.ndarray) -> Decision:
        xg = build_xg(state, u)
        xc = xg[:XC_DIM]
        if not np.all(np.isfinite(xg)):
            raise ValueError('non-finite robot state or command')
        maps = self.costmap(xc)
        cands = make_candidates(maps, heightmap, in_swing, self.noise_rng, self.cfg,
                                blocked_legs(state, u, in_swing, self.min_support_margin,
                                             self.overlap_min_speed))
        noaction = cands.noaction[None]
        logits, durations = self.actor.outputs(xg[None], cands.features()[None], noaction)
        index, duration, prob = self.actor.choose(
            logits, durations, noaction, self.sample_rng if self.sample else None)
        chosen = int(index[0])
        action = footstep_from_choice(cands, chosen, float(duration[0]),
                                      float(prob[0]) if self.sample else 1.0,
                                      self.duration_range)
        shown = np.where(cands.noaction, 0.0, durations[0]).astype(np.float32)
        return Decision(action, cands, maps, logits[0].astype(np.float32), shown, chosen, xc)


def paired_costmap(gaitnet_path: Path | str) -> Path:
    """The cost-map checkpoint a GaitNet checkpoint was trained with.

    train_ppo.py records the cost-map file's sha256 (at least its first 12 hex digits) in
    the checkpoint; the model directories are searched for the costmap*.pt with that digest.
    A GaitNet given other candidates than it was trained on would rank garbage, so no match
    is a CheckpointError, not a silent fallback. Checkpoints without a digest get the
    default models/costmap.pt.
    """
    meta = checkpoint_meta(gaitnet_path)
    digest = str(meta.get('costmap_sha256') or '')
    if not digest:
        found = re.search(r'sha256 ([0-9a-f]{12,64})', str(meta.get('data', '')))
        digest = found.group(1) if found else ''
    if not digest:
        return default_model_path('costmap')
    found = find_model(digest, 'costmap*.pt')
    if found is not None:
        return found
    raise CheckpointError(f'{gaitnet_path}: trained with the cost-map net of sha256 {digest}, '
                          f'which is in none of {[str(d) for d in model_dirs()]}; pass '
                          'costmap_model explicitly')


def make_policy(cfg: PlannerConfig) -> Policy:
    """Load the checkpoints named by cfg (once) and build the policy; one torch thread.

    Raises CheckpointError (naming the file) when a checkpoint is missing or unusable.
    """
    torch.set_num_threads(1)
    entry = policy_entry(cfg.policy)
    kind = entry.kind
    if kind == KIND_SCRIPTED:
        return ScriptedPolicy(ScriptedConfig(pattern=cfg.scripted_pattern))
    costmap = load_costmap(cfg.costmap_model or default_model_path('costmap'))
    margin = cfg.min_support_margin if cfg.support_filter else None
    if kind == KIND_SINGLE_LEG:
        cand = CandidateConfig(top_k=cfg.top_k if cfg.top_k > 0 else 8, noise=False,
                               extra_margin=cfg.extra_margin)
        return SingleLegPolicy(costmap, cand, cfg.swing_duration, margin)
    gaitnet_path = cfg.gaitnet_model or default_model_path(cfg.policy)
    gaitnet = load_gaitnet(gaitnet_path)
    if not cfg.costmap_model:  # the cost-map net this GaitNet was trained on
        costmap = load_costmap(paired_costmap(gaitnet_path))
    if entry.ablation == ABLATION_COST and not gaitnet.cfg.ablate_cost:
        raise CheckpointError(f'{gaitnet_path}: policy {cfg.policy} needs a '
                              f'checkpoint trained with ablate_cost=True')
    if entry.ablation == ABLATION_DURATION and gaitnet.cfg.fixed_duration is None:
        raise CheckpointError(f'{gaitnet_path}: policy {cfg.policy} needs a '
                              f'checkpoint trained with a fixed_duration')
    top_k = cfg.top_k if cfg.top_k > 0 else gaitnet.cfg.top_k
    cand = candidate_config(gaitnet.cfg, top_k=top_k, noise=cfg.noise,
                            noise_std=cfg.noise_std, extra_margin=cfg.extra_margin)
    return GaitNetPolicy(costmap, gaitnet, cand, sample=cfg.sample, seed=cfg.seed,
                         name=cfg.policy, min_support_margin=margin,
                         overlap_min_speed=cfg.overlap_min_speed)


__all__ = ['Decision', 'GaitNetPolicy', 'POLICY_KINDS', 'PlannerConfig', 'Policy',
           'SingleLegPolicy', 'blocked_legs', 'candidate_config', 'candidates_batch',
           'costmap_batch', 'footstep_from_choice', 'footsteps_from_actions', 'make_obs',
           'make_policy', 'overlap_blocked']
