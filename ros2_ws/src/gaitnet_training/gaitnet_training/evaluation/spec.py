"""The evaluation's policy spec and grid: which policy (PolicySpec, from a registry name
or a checkpoint path, with its controller and planner overrides), the grid's cells and
episodes (Task) and their seeds, and the CSV columns of an episode row."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any

from gaitnet_planner.registry import KIND_SCRIPTED, POLICIES, POLICY_NAMES
from gaitnet_sim.terrain import MAX_STRIP_VOID_DENSITY, MAX_VOID_DENSITY, TerrainConfig
import numpy as np

from gaitnet_training.results_io import PROVENANCE, cell_name

THESIS_DENSITIES = tuple(round(0.05 * i, 2) for i in range(9))
THESIS_VELOCITIES = (0.05, 0.1, 0.15, 0.2)
# The extended block (--protocol extended): denser than the thesis grid, at its top speed and
# the next, chosen on the tuning seeds so that the single-leg baseline survives < 70 % of it
# (results/extended_tuning_single_leg/: 7/24 here; at 0.25-0.3 m/s x 45-50 % it survived
# 1/24, a floor that would separate nothing).
EXTENDED_DENSITIES = (0.45, 0.5)
EXTENDED_VELOCITIES = (0.2, 0.25)
# Each protocol's default grid (void densities, velocities) and the densest strip it takes.
GRIDS = {'thesis': (THESIS_DENSITIES, THESIS_VELOCITIES),
         'project': (THESIS_DENSITIES, THESIS_VELOCITIES),
         'extended': (EXTENDED_DENSITIES, EXTENDED_VELOCITIES)}
MAX_DENSITY = {'thesis': MAX_VOID_DENSITY, 'project': MAX_VOID_DENSITY,
               'extended': MAX_STRIP_VOID_DENSITY}
NAMED_POLICIES = POLICY_NAMES  # gaitnet_planner.registry
CONTACT_LOSS_REFERENCE_S = 0.02  # --contact-loss of the key-cell runs: named '+cl'
DEFAULT_SCHEDULE_CELL = '0.1,0.15'  # the cell of thesis Fig 4.18
CSV_FIELDS = ('cell', 'void_density', 'velocity', 'trial', 'seed', 'survived', 'reason',
              'time', 'distance', 'mean_speed', 'steps', 'steps_per_s', 'swings_n',
              'swing_mean', 'landing_error_median', 'rejected', 'wall_time', 'ticks',
              'swing_durations', 'swings', PROVENANCE)
FAILURE_REASONS_NOTE = ('failure = bad_orientation, root_height_below_minimum, foot_in_void '
                        '(thesis A.2) or terrain_out_of_bounds (left the strip)')


class UsageError(ValueError):
    """A bad command-line argument (exit status 2)."""


@dataclass(frozen=True)
class PolicySpec:
    """What to build in each worker."""

    kind: str  # 'scripted' or a gaitnet_planner POLICY_KINDS entry
    costmap: str  # cost-map checkpoint path ('' = default)
    gaitnet: str  # GaitNet checkpoint path ('' = default)
    name: str  # label for the outputs
    support_margin: float | None = None  # m: the planner's support filter on (None: off)
    # (kp N/m, kd N*s/m) of the controller's stance hold; None: off (folders from before the
    # hold existed have no entry, and ran without it). with_stance_hold() sets it.
    stance_hold: tuple[float, float] | None = None
    # s of the controller's contact-loss rule (ControllerConfig.contact_loss_time); None: off
    # (folders from before the rule existed have no entry, and ran without it).
    contact_loss: float | None = None
    # m/s of the planner's overlap rule (PlannerConfig.overlap_min_speed); None: off
    # (folders from before the rule existed have no entry, and ran without it).
    # with_overlap_min_speed() sets it.
    overlap_min_speed: float | None = None
    # The episode protocol (gaitnet_sim.protocol: terminations and reset randomisation);
    # folders from before protocols existed have no entry, and ran 'project' (from_dict).
    protocol: str = 'thesis'

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicySpec:
        """The spec of a results folder's config.json 'policy' entry (to_dict's inverse)."""
        d = dict(d)
        d.setdefault('protocol', 'project')
        if d.get('stance_hold') is not None:
            d['stance_hold'] = tuple(d['stance_hold'])
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {'kind': self.kind, 'costmap': self.costmap,
                             'gaitnet': self.gaitnet, 'name': self.name}
        if self.support_margin is not None:  # absent when off: older folders still resume
            d['support_margin'] = self.support_margin
        if self.stance_hold is not None:
            d['stance_hold'] = list(self.stance_hold)
        if self.contact_loss is not None:
            d['contact_loss'] = self.contact_loss
        if self.overlap_min_speed is not None:
            d['overlap_min_speed'] = self.overlap_min_speed
        d['protocol'] = self.protocol
        return d

    def sim_config(self, duration: float) -> Any:
        """The sim of an evaluation episode: the strip, `duration` s, this spec's protocol."""
        from gaitnet_sim.protocol import protocol
        from gaitnet_sim.sim import SimConfig
        return protocol(self.protocol).apply(
            SimConfig(terrain=TerrainConfig(kind='strip'), episode_duration=duration))

    def controller_overrides(self) -> dict[str, float]:
        """The ControllerConfig fields this spec sets (always the hold and the contact-loss
        rule: on or off)."""
        kp, kd = self.stance_hold if self.stance_hold is not None else (0.0, 0.0)
        return {'stance_hold_kp': float(kp), 'stance_hold_kd': float(kd),
                'contact_loss_time': float(self.contact_loss or 0.0)}

    def with_controller(self, stance_hold: str | None, contact_loss: str | None) -> PolicySpec:
        """with_stance_hold() and with_contact_loss() of the two command-line options."""
        return self.with_stance_hold(stance_hold).with_contact_loss(contact_loss)

    def with_contact_loss(self, text: str | None) -> PolicySpec:
        """This spec with the contact-loss time of --contact-loss S (None: the
        ControllerConfig default, off; 0: off); its name gets '+cl' at the reference time
        of the key-cell runs, '+clS' at another."""
        from gaitnet_control.controller import ControllerConfig

        value = ControllerConfig().contact_loss_time
        if text is not None:
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not (math.isfinite(value) and value >= 0.0):
                raise UsageError(f'--contact-loss {text!r}: needs seconds >= 0 (0 = off)')
        if value <= 0.0:
            return dataclasses.replace(self, contact_loss=None)
        suffix = '+cl' if value == CONTACT_LOSS_REFERENCE_S else f'+cl{value:g}'
        return dataclasses.replace(self, contact_loss=value, name=self.name + suffix)

    def with_stance_hold(self, text: str | None) -> PolicySpec:
        """This spec with the stance hold of --stance-hold KP,KD (None: the ControllerConfig
        default); its name gets '+hold' when the hold is on ('+holdKP,KD' off the default)."""
        from gaitnet_control.controller import ControllerConfig

        default = ControllerConfig()
        gains = default_gains = (default.stance_hold_kp, default.stance_hold_kd)
        if text is not None:
            try:
                hold = tuple(float(v) for v in text.split(','))
            except ValueError:
                hold = ()
            if len(hold) != 2 or not all(math.isfinite(v) and v >= 0 for v in hold):
                raise UsageError(f'--stance-hold {text!r}: needs KP,KD, two numbers >= 0')
            gains = (hold[0], hold[1])
        if max(gains) <= 0.0:
            return dataclasses.replace(self, stance_hold=None)
        suffix = '+hold' if gains == default_gains else f'+hold{gains[0]:g},{gains[1]:g}'
        return dataclasses.replace(self, stance_hold=gains, name=self.name + suffix)

    def planner_config(self) -> Any:
        from gaitnet_planner.policies import PlannerConfig

        extra: dict[str, Any] = {} if self.support_margin is None else {
            'support_filter': True, 'min_support_margin': self.support_margin}
        extra['overlap_min_speed'] = self.overlap_min_speed or 0.0  # None: off
        return PlannerConfig(policy=self.kind, costmap_model=self.costmap,
                             gaitnet_model=self.gaitnet, **extra)

    def with_overlap_min_speed(self, value: float | None) -> PolicySpec:
        """This spec with the planner's overlap rule of --overlap-min-speed V (None: the
        PlannerConfig default; 0: off); its name gets '+overlapV' when the rule is on.
        Only GaitNet policies lift two legs together, so the others never get it."""
        from gaitnet_planner.policies import PlannerConfig

        gaitnet = self.kind.startswith('gaitnet')
        if value is None:
            value = PlannerConfig().overlap_min_speed if gaitnet else 0.0
        elif not (math.isfinite(value) and value >= 0.0) or (value > 0.0 and not gaitnet):
            raise UsageError('--overlap-min-speed needs a GaitNet policy and a speed >= 0 m/s')
        if value == 0.0:
            return dataclasses.replace(self, overlap_min_speed=None)
        return dataclasses.replace(self, overlap_min_speed=value,
                                   name=f'{self.name}+overlap{value:g}')


# The strip is long enough for a robot walking 25 % faster than commanded for the whole
# episode, plus 1 m (the spawn point and a margin): the default 6 m strip up to 0.2 m/s for
# 20 s, longer for the extended block's speeds, so that a survivor does not walk off its end.
STRIP_SPEED_MARGIN = 1.25
STRIP_EXTRA_M = 1.0


def strip_terrain(void_density: float, velocity: float, duration: float,
                  seed: int) -> TerrainConfig:
    """The evaluation strip of one episode."""
    cfg = TerrainConfig(kind='strip', void_density=void_density, seed=seed)
    need = STRIP_SPEED_MARGIN * velocity * duration + STRIP_EXTRA_M
    cells = math.ceil(need / cfg.cell_size - 1e-9)
    return dataclasses.replace(cfg, strip_length=max(cfg.strip_length, cells * cfg.cell_size))


@dataclass(frozen=True)
class Task:
    """One episode of the grid."""

    void_density: float
    velocity: float
    trial: int
    seed: int

    @property
    def cell(self) -> str:
        return cell_name(self.void_density, self.velocity)

    @property
    def key(self) -> tuple[str, int]:
        return self.cell, self.trial

    def terrain(self, duration: float) -> TerrainConfig:
        return strip_terrain(self.void_density, self.velocity, duration, self.seed)


# Named run seeds (evaluate.py --seed, trace_episode.py --seed). 'tuning' (run seed 0) is
# where settings are chosen: every folder in results/ from before the sets ran on it, and
# the planner's overlap rule, the controller's stance hold and its contact-loss gate were
# chosen from its losses. Run seeds 1 and 2 chose gaitnet_strip_ppo's checkpoint (its model
# card). 'heldout' is the reporting set: a run seed no choice was made on. An integer is
# accepted too, and is neither.
SEED_SETS = {'tuning': 0, 'heldout': 2026}
DEFAULT_SEED_SET = 'heldout'


def run_seed(text: str | int) -> int:
    """The run seed named by `text`: a name of SEED_SETS or a non-negative integer."""
    if isinstance(text, str) and text in SEED_SETS:
        return SEED_SETS[text]
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise UsageError(f'--seed: a name of {sorted(SEED_SETS)} or an integer >= 0, '
                         f'got {text!r}') from None
    if value < 0:
        raise UsageError(f'--seed must be >= 0, got {value}')
    return value


def seed_set_name(seed: int) -> str:
    """The name of run seed `seed` ('tuning', 'heldout'), or 'seed N' for another."""
    names = [k for k, v in SEED_SETS.items() if v == seed]
    return names[0] if names else f'seed {seed}'


def episode_seed(seed: int, void_density: float, velocity: float, trial: int) -> int:
    """Terrain/policy seed of one episode, from the run seed and the episode's grid point."""
    ss = np.random.SeedSequence([int(seed), int(round(void_density * 1000)),
                                 int(round(velocity * 1000)), int(trial)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


# ---------------------------------------------------------------------------- arguments

def parse_floats(text: str, name: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(',') if v.strip())
    except ValueError as exc:
        raise UsageError(f'--{name}: not a comma-separated list of numbers: {text!r}') from exc
    if not values:
        raise UsageError(f'--{name}: empty list')
    if any(not math.isfinite(v) for v in values):
        raise UsageError(f'--{name}: values must be finite')
    if len(set(values)) != len(values):
        raise UsageError(f'--{name}: repeated values in {text!r}')
    return values


def resolve_policy(policy: str, costmap: str, gaitnet: str) -> PolicySpec:
    """Check the policy name and that its checkpoints load; UsageError otherwise."""
    from gaitnet_planner.checkpoints import (
        CheckpointError,
        default_model_path,
        load_costmap,
        load_gaitnet,
        read_checkpoint,
    )
    if policy in POLICIES and POLICIES[policy].kind == KIND_SCRIPTED:
        return PolicySpec(policy, '', '', policy)
    if policy.endswith('.pt') or os.sep in policy:
        path = Path(policy)
        if not path.is_file():
            raise UsageError(f'--policy: checkpoint {path} does not exist')
        try:
            torch_kind = _checkpoint_kind(path)
            if torch_kind == 'costmap':
                read_checkpoint(path, 'costmap')
                load_costmap(path)
                return PolicySpec('single_leg', str(path), '', f'single_leg[{path.stem}]')
            load_gaitnet(path)
            costmap_path = costmap or str(default_model_path('costmap'))
            load_costmap(costmap_path)
        except CheckpointError as exc:
            raise UsageError(f'--policy: {exc}') from exc
        return PolicySpec('gaitnet', costmap, str(path), f'gaitnet[{path.stem}]')
    if policy not in NAMED_POLICIES:
        raise UsageError(f'--policy: unknown policy {policy!r}; use one of '
                         f'{", ".join(NAMED_POLICIES)} or a checkpoint path')
    try:
        load_costmap(costmap or default_model_path('costmap'))
        if policy != 'single_leg':
            load_gaitnet(gaitnet or default_model_path(policy))
    except CheckpointError as exc:
        raise UsageError(f'--policy {policy}: {exc}') from exc
    return PolicySpec(policy, costmap, gaitnet, policy)


def _checkpoint_kind(path: Path) -> str:
    import torch
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise UsageError(f'--policy: {path}: unreadable checkpoint ({exc})') from exc
    kind = payload.get('kind') if isinstance(payload, dict) else None
    if kind not in ('costmap', 'gaitnet'):
        raise UsageError(f'--policy: {path}: not a gaitnet-checkpoint file')
    return str(kind)


def build_policy(spec: PolicySpec) -> Any:
    """The policy object of a spec (in the worker process)."""
    if spec.kind == KIND_SCRIPTED:
        from gaitnet_planner.scripted_policy import ScriptedPolicy
        return ScriptedPolicy()
    from gaitnet_planner.policies import make_policy
    return make_policy(spec.planner_config())


def checkpoint_digests(spec: PolicySpec) -> dict[str, str]:
    """sha256 (first 12 hex digits) of the checkpoint files a spec runs, by role.

    Part of the run config: a resumed run must not add episodes of a retrained checkpoint
    that was shipped under the same name.
    """
    from gaitnet_planner.checkpoints import default_model_path, file_digest
    from gaitnet_planner.policies import paired_costmap

    if spec.kind == KIND_SCRIPTED:
        return {}
    files = {}
    if spec.kind != 'single_leg':
        files['gaitnet'] = Path(spec.gaitnet or default_model_path(spec.kind))
        files['costmap'] = Path(spec.costmap) if spec.costmap else paired_costmap(
            files['gaitnet'])
    else:
        files['costmap'] = Path(spec.costmap or default_model_path('costmap'))
    return {k: file_digest(p)[:12] for k, p in files.items()}
