"""config/sim.yaml matches SimConfig's defaults, and parameters round-trip into a SimConfig."""

from __future__ import annotations

from pathlib import Path

from gaitnet_sim.sim import SimConfig, config_from_params, config_to_params
import pytest
import yaml

SIM_YAML = Path(__file__).parents[2] / 'ros2_ws/src/gaitnet_sim/config/sim.yaml'


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_sim_yaml_is_the_config_defaults() -> None:
    params = flatten(yaml.safe_load(SIM_YAML.read_text())['sim']['ros__parameters'])
    assert params == config_to_params(SimConfig())
    assert config_from_params(params) == SimConfig()


def test_params_round_trip_and_override() -> None:
    cfg = config_from_params({'terrain.kind': 'curriculum', 'terrain.level': 3,
                              'episode_duration': 5, 'termination.enabled': ['time_out']})
    assert cfg.terrain.kind == 'curriculum' and cfg.terrain.level == 3
    assert cfg.episode_duration == 5.0 and isinstance(cfg.episode_duration, float)
    assert cfg.termination.enabled == ('time_out',)
    assert config_from_params(config_to_params(cfg)) == cfg


@pytest.mark.parametrize('params, match', [
    ({'terrain.colour': 'red'}, 'unknown sim parameter'),
    ({'physics.dt': 0.001}, 'unknown sim parameter'),
    ({'terrain.seed': 1.5}, 'should be like'),
    ({'terrain': 'flat'}, 'group'),
    ({'terrain.void_density': 0.9}, 'void_density'),
])
def test_bad_params_are_clear_value_errors(params: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        config_from_params(params)
