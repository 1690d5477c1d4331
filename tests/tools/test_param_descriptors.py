"""Every node parameter is declared typed, described, ranged and read-only, from the one
param() spec of its config field; the configs' own checks use the same ranges."""

from __future__ import annotations

import dataclasses
import math

from gaitnet_common.params import ParamSpec, check_ranges, spec_of
from gaitnet_common.rosutil import declare_config, parameter_descriptor
from gaitnet_control.config import ControllerConfig
from gaitnet_control.node import ControllerNodeConfig
from gaitnet_planner.node import PlannerNodeConfig
from gaitnet_planner.policies import PlannerConfig
from gaitnet_sim.node import SimNodeConfig
from gaitnet_sim.sim import SimConfig
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.parameter import Parameter

NODES = {'controller': (ControllerNodeConfig, ControllerConfig),
         'sim': (SimNodeConfig, SimConfig),
         'planner': (PlannerNodeConfig, PlannerConfig)}
NUMERIC = (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE,
           ParameterType.PARAMETER_INTEGER_ARRAY, ParameterType.PARAMETER_DOUBLE_ARRAY)
ROS_OWN = {'use_sim_time', 'start_type_description_service'}  # rclpy's, on every node


@pytest.fixture
def make_node():
    """A bare rclpy node factory (own context) with parameter overrides."""
    made = []

    def make(name: str, overrides: dict | None = None) -> rclpy.node.Node:
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node(
            name, context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()])
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.shutdown(context=context)


def leaf_fields(cfg: object, prefix: str = ''):
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            yield from leaf_fields(value, f'{prefix}{f.name}.')
        else:
            yield f'{prefix}{f.name}', f, value


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_every_parameter_is_typed_described_ranged_and_read_only(make_node,
                                                                 node_name: str) -> None:
    node = make_node(f'descriptor_probe_{node_name}')
    expected = set()
    for cls in NODES[node_name]:
        cfg = cls()
        declare_config(node, cfg)
        expected |= {name for name, _, _ in leaf_fields(cfg)}
    declared = set(node._parameters) - ROS_OWN
    assert declared == expected
    for d in node.describe_parameters(sorted(declared)):
        assert not d.dynamic_typing and d.type != ParameterType.PARAMETER_NOT_SET, d.name
        assert len(d.description) > 10, d.name
        assert d.read_only, d.name
        if d.type in NUMERIC:
            ranges = list(d.floating_point_range) + list(d.integer_range)
            assert len(ranges) == 1, d.name
            assert ranges[0].from_value <= node.get_parameter(d.name).value \
                if d.type in NUMERIC[:2] else True, d.name
            assert d.additional_constraints.startswith('finite, '), d.name


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_the_descriptor_range_is_the_config_check(node_name: str) -> None:
    """Each numeric field's ROS descriptor (as declare_config declares it) has the spec's
    bounds: just outside a bound both the descriptor's range and the config check refuse the
    value, a closed bound both take; an open bound is inside the (closed) ROS range, refused
    by the config check and stated in the descriptor's additional_constraints."""
    checked = 0
    for cls in NODES[node_name]:
        for name, f, value in leaf_fields(cls()):
            spec = spec_of(f)
            if not spec.numeric or isinstance(value, tuple):
                continue
            integer = isinstance(value, int)
            d = parameter_descriptor(f, value, name)
            (ros,) = d.integer_range if integer else d.floating_point_range
            owner = _owner(cls(), name)
            leaf = name.rsplit('.', 1)[-1]
            for bound, is_open, sign, edge in ((spec.lo, spec.lo_open, -1, ros.from_value),
                                               (spec.hi, spec.hi_open, 1, ros.to_value)):
                if bound is None:  # unbounded on that side in ROS too
                    assert edge == ((-2**63 if sign < 0 else 2**63 - 1) if integer
                                    else sign * math.inf), name
                    continue
                assert edge == bound, name
                outside = bound + sign * (1 if integer else max(1e-9, abs(bound) * 1e-9))
                assert not ros.from_value <= outside <= ros.to_value, name
                with pytest.raises(ValueError, match=leaf):
                    check_ranges(dataclasses.replace(owner, **{leaf: outside}))
                assert ros.from_value <= bound <= ros.to_value, name
                if is_open:
                    with pytest.raises(ValueError, match=leaf):
                        check_ranges(dataclasses.replace(owner, **{leaf: bound}))
                    assert spec.range_text() in d.additional_constraints, name
                else:
                    assert spec.problem(bound, integer) == '', name
                checked += 1
    assert checked >= 10


def test_an_open_bound_ros_takes_is_refused_at_start(make_node) -> None:
    """ROS ranges are closed: watchdog_rate:=0 is inside its descriptor's [0, inf] (ROS
    declares it), but not '> 0', so declare_config still refuses it at start."""
    node = make_node('open_bound_probe', {'watchdog_rate': 0.0})
    with pytest.raises(ValueError, match='watchdog_rate must be a finite number > 0, got 0.0'):
        declare_config(node, ControllerNodeConfig())
    assert node.get_parameter('watchdog_rate').value == 0.0
    assert '> 0' in node.describe_parameter('watchdog_rate').additional_constraints


def _owner(cfg: object, dotted: str) -> object:
    for part in dotted.split('.')[:-1]:
        cfg = getattr(cfg, part)
    return cfg


def test_bad_start_values_are_value_errors_naming_the_parameter(make_node) -> None:
    for overrides, fragment in [({'mu': -1.0}, 'mu'), ({'mu': 'high'}, 'mu'),
                                ({'mpc_horizon': 0}, 'mpc_horizon'),
                                ({'tilt_limit': math.nan}, 'tilt_limit'),
                                ({'mpc_solver': 'cvxopt'}, 'mpc_solver'),
                                ({'swing_kp': [1.0, -1.0, 1.0]}, 'swing_kp')]:
        node = make_node('bad_start_probe', overrides)
        with pytest.raises(ValueError, match=fragment):
            declare_config(node, ControllerConfig(mpc_prepare_solvers=False))


def test_integer_values_of_double_parameters_are_taken(make_node) -> None:
    node = make_node('int_probe', {'mu': 1, 'swing_kp': [900, 900, 800]})
    cfg = declare_config(node, ControllerConfig(mpc_prepare_solvers=False))
    assert cfg.mu == 1.0 and isinstance(cfg.mu, float)
    assert cfg.swing_kp == (900.0, 900.0, 800.0)
    assert node.get_parameter('mu').type_ == Parameter.Type.DOUBLE


def test_param_spec_texts() -> None:
    assert ParamSpec('x', lo=0.0, lo_open=True).range_text() == '> 0'
    assert ParamSpec('x', lo=0, hi=4).range_text() == 'in [0, 4]'
    assert ParamSpec('x', lo=0.0, hi=math.pi, lo_open=True, hi_open=True).problem(
        math.pi, False) == 'a finite number in (0, 3.14159)'
    assert ParamSpec('x', lo=1).problem(True, True) != ''  # a bool is not a number
    assert ParamSpec('x', choices=('a', 'b')).constraints_text() == 'one of: a, b'
