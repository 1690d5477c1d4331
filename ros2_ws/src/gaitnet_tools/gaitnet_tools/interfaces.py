"""ROS interface introspection for the command-line tools: interface type names to their
Python classes and definition text (`ros2 interface show`), messages to and from YAML, and
CliError, the user error every tool reports without a traceback."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import yaml


class CliError(Exception):
    """A user error: printed without a traceback, exit code `code`."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


# ---------------------------------------------------------------------------- interfaces
def split_type(type_name: str) -> tuple[str, str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> (pkg, 'msg', Type)."""
    parts = type_name.strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] not in ('msg', 'srv', 'action'):
        raise CliError(f"The passed interface type '{type_name}' is invalid", 2)
    return parts[0], parts[1], parts[2]


def get_interface(type_name: str) -> Any:
    """Import the Python class of an interface type name, or raise CliError."""
    pkg, kind, name = split_type(type_name)
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise CliError(f"The passed message type '{type_name}' is invalid", 2) from None


def interface_file(type_name: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    pkg, kind, name = split_type(type_name)
    try:
        share = Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        raise CliError(f"Unknown package '{pkg}'", 1) from None
    path = share / kind / f'{name}.{kind}'
    if not path.is_file():
        raise CliError(f"Could not find the interface '{share / kind / name}.idl'", 1)
    return path


BUILTIN = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
           'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}


def _field_type(line: str) -> str | None:
    """The non-builtin type of a field line ('geometry_msgs/Pose pose' -> type), else None."""
    code = line.split('#', 1)[0].strip()
    tokens = code.split()
    if len(tokens) < 2 or '=' in code:
        return None
    base = tokens[0].split('[')[0].split('<')[0]
    return None if base in BUILTIN else base


def show_interface(type_name: str, pkg_context: str | None = None, indent: str = '') -> list[str]:
    """The definition text, nested types expanded with a tab indent (as `ros2 interface show`)."""
    lines = []
    text = interface_file(type_name).read_text()
    for raw in text.splitlines():
        lines.append(indent + raw)
        nested = _field_type(raw)
        if nested is None:
            continue
        if '/' not in nested:
            nested = f'{pkg_context or split_type(type_name)[0]}/msg/{nested}'
        nested_pkg = split_type(nested)[0]
        for sub in show_interface(nested, nested_pkg, indent + '\t'):
            if sub.strip() and not sub.strip().startswith('#'):
                lines.append(sub)
    return lines


# -------------------------------------------------------------------------- yaml <-> msgs
def msg_to_obj(msg: Any) -> Any:
    if hasattr(msg, 'get_fields_and_field_types'):
        return {name: msg_to_obj(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == 'ndarray':
        return [msg_to_obj(v) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if hasattr(msg, 'tolist'):  # numpy scalars and array.array
        return msg.tolist()
    return msg


def msg_to_yaml(msg: Any) -> str:
    return yaml.safe_dump(msg_to_obj(msg), default_flow_style=False, sort_keys=False,
                          width=1 << 30).rstrip('\n')


def set_fields(msg: Any, values: Any, path: str = '') -> None:
    """Fill a message from a YAML mapping, with the errors ros2cli gives for bad keys/types."""
    if values is None:
        return
    if not isinstance(values, dict):
        raise CliError(f"Failed to populate field '{path or '<root>'}': expected a mapping, "
                       f'got {values!r}', 1)
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise CliError(f"Failed to populate field: '{type(msg).__name__}' object has no "
                           f"attribute '{key}'", 1)
        current = getattr(msg, key)
        where = f'{path}.{key}' if path else key
        if hasattr(current, 'get_fields_and_field_types'):
            set_fields(current, value, where)
            continue
        try:
            setattr(msg, key, value)
        except (TypeError, ValueError, AssertionError) as exc:
            raise CliError(f"Failed to populate field '{where}': {exc}", 1) from None
