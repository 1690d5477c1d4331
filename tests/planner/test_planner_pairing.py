"""A GaitNet checkpoint loads the cost-map net it was trained with (by sha256)."""

from __future__ import annotations

import hashlib

from gaitnet_planner.checkpoints import (
    CheckpointError,
    default_model_path,
    load_gaitnet,
    save_checkpoint,
)
from gaitnet_planner.networks import GaitNetActorCritic, GaitNetConfig
from gaitnet_planner.policies import paired_costmap
from gaitnet_planner.registry import ABLATION_COST, ABLATION_DURATION, POLICIES
import pytest


def _gaitnet(tmp_path, digest: str):
    path = tmp_path / 'gaitnet.pt'
    save_checkpoint(path, GaitNetActorCritic(GaitNetConfig()), data='test', metrics={},
                    meta={'costmap_sha256': digest})
    return path


def test_pairs_by_digest_and_refuses_an_unknown_one(tmp_path) -> None:
    older = default_model_path('costmap').parent / 'costmap_tree240.pt'
    digest = hashlib.sha256(older.read_bytes()).hexdigest()[:12]
    assert paired_costmap(_gaitnet(tmp_path, digest)) == older
    with pytest.raises(CheckpointError, match='0123456789ab'):
        paired_costmap(_gaitnet(tmp_path, '0123456789ab'))
    assert paired_costmap(_gaitnet(tmp_path, '')) == default_model_path('costmap')


def test_shipped_gaitnets_pair_with_the_net_they_were_trained_on() -> None:
    older = default_model_path('costmap').parent / 'costmap_tree240.pt'
    for name in ('gaitnet', 'gaitnet_ppo', 'gaitnet_cost_ablated', 'gaitnet_duration_ablated'):
        assert paired_costmap(default_model_path(name)) == older, name
    second_stage = older.parent / 'gaitnet_ppo_s2.pt'  # not a named policy: load it by path
    assert paired_costmap(second_stage) == older
    # The acyclic GaitNet imitated its teacher through the current cost-map net.
    assert paired_costmap(default_model_path('gaitnet_acyclic')) == default_model_path('costmap')
    assert paired_costmap(default_model_path('gaitnet_dagger')) == default_model_path('costmap')
    for name in ('gaitnet_omni', 'gaitnet_omni_ppo', 'gaitnet_cost_ablated_ppo',
                 'gaitnet_duration_ablated_ppo'):
        assert paired_costmap(default_model_path(name)) == default_model_path('costmap'), name
    # gaitnet_omni's recipe again, through the net of the 5,072-sample A.3 dataset.
    a3 = default_model_path('costmap').parent / 'costmap_a3.pt'
    assert paired_costmap(default_model_path('gaitnet_omni_a3')) == a3


def test_shipped_ablations_are_ablated_checkpoints() -> None:
    # A policy the registry marks ablated ships a checkpoint trained that way.
    ablated = [e for e in POLICIES.values() if e.ablation]
    assert {'gaitnet_cost_ablated', 'gaitnet_duration_ablated',
            'gaitnet_cost_ablated_ppo', 'gaitnet_duration_ablated_ppo'} <= {
                e.name for e in ablated}
    for entry in ablated:
        cfg = load_gaitnet(default_model_path(entry.name)).cfg
        if entry.ablation == ABLATION_COST:
            assert cfg.ablate_cost and cfg.fixed_duration is None, entry.name
        else:
            assert entry.ablation == ABLATION_DURATION, entry.name
            assert cfg.fixed_duration is not None and not cfg.ablate_cost, entry.name
