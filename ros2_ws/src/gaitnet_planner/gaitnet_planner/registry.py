"""The planner policies by name: what each one is and which shipped checkpoint it loads.

The one list of policy names. The planner (PlannerConfig.policy), the bring-up, the demo,
the launch file and training/evaluate.py read it; DEFAULT_POLICY is the policy they run when
none is named. Checkpoints and their model cards live in the package's models/ directory
(gaitnet_planner.checkpoints.model_dirs); the GaitNet policies also load the cost-map net
they were trained with (policies.paired_costmap). Plain Python: no torch, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

KIND_SCRIPTED = 'scripted'  # no network: gaitnet_planner.scripted
KIND_SINGLE_LEG = 'single_leg'  # cost-map net only: policies.SingleLegPolicy
KIND_GAITNET = 'gaitnet'  # cost-map net + GaitNet actor: policies.GaitNetPolicy
COSTMAP_CHECKPOINT = 'costmap.pt'  # the default cost-map net (models/)
ABLATION_COST = 'cost'  # the thesis' Cost-Ablated GaitNet: candidate costs zeroed
ABLATION_DURATION = 'duration'  # the thesis' Duration-Ablated GaitNet: one swing duration


@dataclass(frozen=True)
class PolicyEntry:
    """One named policy."""

    name: str
    kind: str  # KIND_SCRIPTED | KIND_SINGLE_LEG | KIND_GAITNET
    checkpoint: str  # file in models/ ('' = none: scripted)
    card: str  # one line: what it is (the model card is the checkpoint's .md)
    ablation: str = ''  # ABLATION_COST | ABLATION_DURATION: the checkpoint must be one

    @property
    def card_file(self) -> str:
        """The model card beside the checkpoint ('' without one)."""
        return self.checkpoint[:-len('.pt')] + '.md' if self.checkpoint else ''


def _gaitnet(name: str, card: str, ablation: str = '') -> PolicyEntry:
    return PolicyEntry(name, KIND_GAITNET, f'{name}.pt', card, ablation)


POLICIES: dict[str, PolicyEntry] = {e.name: e for e in (
    PolicyEntry('scripted', KIND_SCRIPTED, '',
                'fixed crawl/diagonal/free leg sequence, footholds off voids (no learning)'),
    PolicyEntry('single_leg', KIND_SINGLE_LEG, COSTMAP_CHECKPOINT,
                'thesis baseline: the lowest-cost candidate, one leg at a time'),
    _gaitnet('gaitnet', 'GaitNet cloned from the scripted crawl'),
    _gaitnet('gaitnet_acyclic', 'GaitNet cloned from the scripted free (acyclic) teacher'),
    _gaitnet('gaitnet_dagger', 'GaitNet cloned from the free teacher with DAgger episodes'),
    _gaitnet('gaitnet_dagger_ppo', 'gaitnet_dagger fine-tuned with PPO on the curriculum'),
    _gaitnet('gaitnet_strip_ppo', 'gaitnet_dagger fine-tuned with PPO on the void strip'),
    _gaitnet('gaitnet_omni', 'GaitNet cloned from the free teacher with DAgger on A.3 '
                             'commands: turns and side-steps'),
    _gaitnet('gaitnet_omni_a3', "gaitnet_omni's recipe through costmap_a3, the cost-map net "
                                'of the 5,072-sample A.3 dataset'),
    _gaitnet('gaitnet_omni_ppo', 'gaitnet_omni fine-tuned with PPO on A.3 commands on the '
                                 'curriculum tiles'),
    _gaitnet('gaitnet_ppo', 'gaitnet fine-tuned with PPO on the curriculum'),
    _gaitnet('gaitnet_cost_ablated', 'ablation: GaitNet cloned without the candidate costs',
             ABLATION_COST),
    _gaitnet('gaitnet_duration_ablated', 'ablation: GaitNet cloned with a fixed swing duration',
             ABLATION_DURATION),
    _gaitnet('gaitnet_cost_ablated_ppo', "ablation: gaitnet_omni_ppo's recipe and budget "
                                         'without the candidate costs', ABLATION_COST),
    _gaitnet('gaitnet_duration_ablated_ppo', "ablation: gaitnet_omni_ppo's recipe and budget "
                                             'with one fixed swing duration', ABLATION_DURATION),
)}
POLICY_NAMES: tuple[str, ...] = tuple(POLICIES)
DEFAULT_POLICY = 'gaitnet_omni_a3'


def policy_entry(name: str) -> PolicyEntry:
    """The entry of a policy name; ValueError naming the known ones otherwise."""
    if name not in POLICIES:
        raise ValueError(f'unknown policy {name!r}; use one of {", ".join(POLICY_NAMES)}')
    return POLICIES[name]


def policy_help() -> str:
    """One line per policy, for --help texts."""
    return '; '.join(f'{e.name}: {e.card}' for e in POLICIES.values())


__all__ = ['ABLATION_COST', 'ABLATION_DURATION', 'COSTMAP_CHECKPOINT', 'DEFAULT_POLICY',
           'KIND_GAITNET', 'KIND_SCRIPTED', 'KIND_SINGLE_LEG', 'POLICIES', 'POLICY_NAMES',
           'PolicyEntry', 'policy_entry', 'policy_help']
