"""Small rclpy helpers shared by the node shells (imported by node.py files only)."""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
import sys
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

C = TypeVar('C')


def run_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Jazzy's main(): init, spin until SIGINT/SIGTERM, destroy, shut down. Returns exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node asked to stop (e.g. max_duration reached)
        code = int(exc.code or 0)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        if node is not None and not rclpy.ok():
            pass  # a callback raced the shutdown (publisher's context invalid): clean exit
        else:
            print(f'[{make_node.__name__}] error: {exc}', file=sys.stderr)
            code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def declare_config(node: Node, cfg: C, prefix: str = '') -> C:
    """Declare every field of a (nested) dataclass config as a ROS parameter and read it back.

    Nested dataclasses become dotted names ('terrain.void_density'). Returns a new config
    with the values the node was started with (params file or command line).
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):  # type: ignore[arg-type]
        value = getattr(cfg, f.name)
        name = f'{prefix}{f.name}'
        if dataclasses.is_dataclass(value):
            values[f.name] = declare_config(node, value, prefix=f'{name}.')
            continue
        default = list(value) if isinstance(value, tuple) else value
        declared = node.declare_parameter(
            name, default, ParameterDescriptor(dynamic_typing=True)).value
        values[f.name] = _coerce(declared, value, name)
    return dataclasses.replace(cfg, **values)  # type: ignore[type-var]


def _coerce(value: Any, default: Any, name: str) -> Any:
    """Cast a parameter value to the type of its dataclass default (YAML 0 -> 0.0, lists)."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, float):
            return float(value)
        if isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                raise TypeError
            return int(value)
        if isinstance(default, tuple):
            return tuple(type(default[0])(v) for v in value) if default else tuple(value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError):
        raise ValueError(
            f'parameter {name!r}: {value!r} is not a valid {type(default).__name__}') from None
    return value
