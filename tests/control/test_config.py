"""The shipped controller.yaml equals the ControllerConfig defaults, field by field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gaitnet_control.controller import ControllerConfig
import pytest
import yaml

YAML = Path(__file__).parents[2] / 'ros2_ws/src/gaitnet_control/config/controller.yaml'


def test_yaml_matches_the_dataclass_defaults() -> None:
    params = yaml.safe_load(YAML.read_text())['controller']['ros__parameters']
    cfg = ControllerConfig()
    names = {f.name for f in dataclasses.fields(cfg)}
    assert set(params) == names
    for name in names:
        default = getattr(cfg, name)
        value = params[name]
        if isinstance(default, tuple):
            assert tuple(value) == pytest.approx(default), name
        else:
            assert value == pytest.approx(default) if isinstance(default, float) else \
                value == default, name
