"""Checkpoint round trips, model cards and every load error."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from gaitnet_planner import checkpoints
from gaitnet_planner.checkpoints import (
    CheckpointError,
    card_path,
    checkpoint_meta,
    default_model_path,
    load_costmap,
    load_gaitnet,
    save_checkpoint,
)
from gaitnet_planner.networks import CostMapModel, GaitNetActorCritic, GaitNetConfig, GaitNetObs
import numpy as np
import pytest
import torch


def obs(k: int, b: int = 3) -> GaitNetObs:
    g = torch.Generator().manual_seed(0)
    noaction = torch.zeros(b, k, dtype=torch.bool)
    noaction[:, -1] = True
    return GaitNetObs(torch.randn(b, 25, generator=g), torch.randn(b, k, 7, generator=g),
                      noaction)


def test_costmap_round_trip_with_normalization_and_card(tmp_path: Path) -> None:
    model = CostMapModel()
    model.set_normalization(torch.linspace(-1, 1, 18), torch.linspace(0.5, 2, 18))
    path = save_checkpoint(tmp_path / 'costmap.pt', model, data='flat ground, 10 samples',
                           metrics={'val_mse': np.float32(0.01)}, commit='abc123')
    loaded = load_costmap(path)
    x = torch.randn(5, 18)
    with torch.no_grad():
        torch.testing.assert_close(loaded(x), model(x), rtol=0, atol=0)
    assert not loaded.training
    card = card_path(path).read_text()
    for text in ('flat ground, 10 samples', 'abc123', 'val_mse', '"grid_size": 5'):
        assert text in card
    meta = checkpoint_meta(path)
    assert meta['metrics']['val_mse'] == pytest.approx(0.01)
    assert meta['normalization']['input_std'][-1] == pytest.approx(2.0)
    assert '- input_mean: -1, ' in card


def test_gaitnet_round_trip_keeps_config(tmp_path: Path) -> None:
    cfg = GaitNetConfig(top_k=16, ablate_cost=True, fixed_duration=0.247)
    model = GaitNetActorCritic(cfg)
    model.set_normalization(torch.full((25,), 0.3), torch.full((25,), 2.0))
    path = save_checkpoint(tmp_path / 'g.pt', model, meta={'iterations': 3})
    loaded = load_gaitnet(path)
    assert loaded.cfg == cfg
    o = obs(cfg.num_candidates)
    with torch.no_grad():
        torch.testing.assert_close(loaded.value(o), model.value(o), rtol=0, atol=0)
        torch.testing.assert_close(loaded.actor_outputs(o)[0], model.actor_outputs(o)[0])
    assert checkpoint_meta(path)['iterations'] == 3


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / 'nope.pt'
    with pytest.raises(CheckpointError, match='nope.pt: no such checkpoint file'):
        load_costmap(path)


def test_corrupt_file(tmp_path: Path) -> None:
    path = tmp_path / 'bad.pt'
    path.write_bytes(b'\x00not a torch file' * 10)
    with pytest.raises(CheckpointError, match='bad.pt: corrupt or unreadable'):
        load_gaitnet(path)


def test_truncated_file(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'c.pt', CostMapModel(), commit='x')
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match='corrupt or unreadable'):
        load_costmap(path)


def test_not_a_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / 'other.pt'
    torch.save({'weights': torch.zeros(2)}, path)
    with pytest.raises(CheckpointError, match='other.pt: not a gaitnet-checkpoint file'):
        load_costmap(path)


def test_wrong_kind(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'c.pt', CostMapModel(), commit='x')
    with pytest.raises(CheckpointError, match="kind 'costmap', expected 'gaitnet'"):
        load_gaitnet(path)


def test_mismatched_shapes_name_expected_and_found(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'g.pt', GaitNetActorCritic(), commit='x')
    payload = torch.load(path, weights_only=True)
    payload['config'] = replace(GaitNetConfig(), top_k=16).to_dict()
    torch.save(payload, path)
    with pytest.raises(CheckpointError) as err:
        load_gaitnet(path)
    msg = str(err.value)
    assert 'g.pt' in msg
    assert 'value_mlp.0.weight: expected shape (64, 65), found (64, 33)' in msg


def test_missing_and_unexpected_keys(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'c.pt', CostMapModel(), commit='x')
    payload = torch.load(path, weights_only=True)
    payload['state_dict']['extra.weight'] = payload['state_dict'].pop('legs.2.out.bias')
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"missing keys \['legs.2.out.bias'\].*"
                                              r"unexpected keys \['extra.weight'\]"):
        load_costmap(path)


def test_bad_config(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'c.pt', CostMapModel(), commit='x')
    payload = torch.load(path, weights_only=True)
    payload['config']['colour'] = 'red'
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match='bad cost-map config'):
        load_costmap(path)


def test_default_paths() -> None:
    for name in ('costmap', 'gaitnet', 'gaitnet_acyclic', 'gaitnet_dagger',
                 'gaitnet_dagger_ppo', 'gaitnet_strip_ppo', 'gaitnet_omni', 'gaitnet_omni_a3',
                 'gaitnet_omni_ppo', 'gaitnet_ppo', 'gaitnet_cost_ablated',
                 'gaitnet_duration_ablated', 'gaitnet_cost_ablated_ppo',
                 'gaitnet_duration_ablated_ppo'):
        path = default_model_path(name)
        assert path.name == f'{name}.pt'
        assert path.parent.name == 'models'
    with pytest.raises(ValueError, match='unknown model'):
        default_model_path('resnet')


def test_default_path_prefers_the_first_directory_holding_the_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    share, source = tmp_path / 'share' / 'models', tmp_path / 'src' / 'models'
    monkeypatch.setattr(checkpoints, 'model_dirs', lambda: [share, source])
    assert default_model_path('gaitnet') == source / 'gaitnet.pt'  # none exists: the source
    save_checkpoint(source / 'gaitnet.pt', GaitNetActorCritic(), commit='x')
    assert default_model_path('gaitnet') == source / 'gaitnet.pt'
    save_checkpoint(share / 'gaitnet.pt', GaitNetActorCritic(), commit='x')
    assert default_model_path('gaitnet') == share / 'gaitnet.pt'


def test_model_dirs_end_with_the_source_tree() -> None:
    dirs = checkpoints.model_dirs()
    assert dirs[-1] == Path(checkpoints.__file__).resolve().parent.parent / 'models'
