"""Small rclpy helpers shared by the node shells (imported by node.py files only)."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
import dataclasses
import math
import sys
import threading
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
import rclpy
from rclpy.exceptions import (
    InvalidHandle,
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from gaitnet_common.params import check_ranges, spec_of

C = TypeVar('C')


def under(lock: Any, fn: Callable[..., Any]) -> Callable[..., Any]:
    """fn, called with `lock` held: how a node with a FastLane serialises its callbacks."""
    def call(*args: Any) -> Any:
        with lock:
            return fn(*args)
    return call


def _rclpy() -> Any:
    """rclpy's C binding (its WaitSet and RCLError), as rclpy's executors use it."""
    from rclpy.impl.implementation_singleton import rclpy_implementation
    return rclpy_implementation


class FastLane:
    """A node's 1 kHz subscriptions, taken raw on a thread of their own, without an executor.

    On every wake rclpy's executor rebuilds its wait set from every entity of its nodes
    (subscriptions, their and the publishers' event handlers, parameter services, timers)
    and runs each callback through its task machinery, in Python: measured here about 1 ms
    of CPU per message even for a node of one subscription, more than a control tick. The
    fast lane keeps one wait set of its subscriptions, waits on it, and takes every queued
    message (raw bytes) straight to its callback, in order per subscription. The
    subscriptions belong to a hidden node of the lane (its name starts with '_'; no
    parameter services, no rosout), so `ros2 topic info` counts them as usual. Callbacks
    run on the lane's thread (start()), or on the thread that calls poll(), concurrently
    with the node's executor either way: the node serialises them (e.g. with one lock).
    Uses rclpy's own WaitSet binding, as its executors do.
    """

    WAKE_S = 0.1  # the longest wait before the lane checks for shutdown
    # s: the interpreter's thread switch interval once a lane runs (process-wide; the
    # smaller of this and the current one). With Python's 5 ms default, a thread busy in
    # Python (the executor's callbacks, the sim's physics loop) holds the GIL for up to 5 ms
    # each time the lane wakes.
    SWITCH_INTERVAL_S = 0.0005

    def __init__(self, parent: Node, name: str = 'fast') -> None:
        self.context = parent.context
        self.log = parent.get_logger()
        self.node = rclpy.create_node(
            f'_{parent.get_name()}_{name}', namespace=parent.get_namespace(),
            context=parent.context, start_parameter_services=False, enable_rosout=False)
        self.subscriptions: list[tuple[Any, Callable[[bytes], Any]]] = []
        self._stop = False
        self._polled = False  # poll() was used: the owner takes the messages
        self._wait_set: Any = None
        self.thread = threading.Thread(target=self._run, name=f'{parent.get_name()}_{name}',
                                       daemon=True)

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[bytes], Any],
                  qos: Any) -> Any:
        """A raw subscription whose messages go to callback(bytes) on the lane's thread."""
        if self.thread.is_alive() or self._wait_set is not None:
            raise RuntimeError('FastLane.subscribe after start() or poll()')
        sub = self.node.create_subscription(msg_type, topic, lambda _data: None, qos, raw=True)
        self.subscriptions.append((sub, callback))
        return sub

    def start(self) -> None:
        """Run the lane on its thread (or take its messages with poll(), never both)."""
        if self._polled:
            raise RuntimeError('FastLane.start after poll(): the owner takes the messages')
        sys.setswitchinterval(min(sys.getswitchinterval(), self.SWITCH_INTERVAL_S))
        self.thread.start()

    def poll(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for messages and run their callbacks on the calling thread:
        for an owner that has nothing else to do while it waits (the lockstep sim), so that
        no thread switch stands between a message and the work it starts. Only without
        start(). False once the context is shut down or the lane closed."""
        if self.thread.is_alive():
            raise RuntimeError('FastLane.poll while the lane runs on its thread')
        self._polled = True
        if self._stop or not self.context.ok():
            return False
        try:
            self._wait_and_take(max(0, int(timeout_s * 1e9)))
        except (InvalidHandle, _rclpy().RCLError):
            if self._stop or not self.context.ok():
                return False
            raise
        return True

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # noqa: BLE001 - the node must not live on without its input
            # Callbacks catch their own errors (gaitnet_common.guard); this is the lane
            # itself failing. The process ends, as a node whose executor raised does.
            self.log.fatal(f'fast lane failed: {type(exc).__name__}: {exc}: shutting down')
            rclpy.try_shutdown(context=self.context)

    def _loop(self) -> None:
        timeout_ns = int(self.WAKE_S * 1e9)
        while not self._stop and self.context.ok():
            try:
                self._wait_and_take(timeout_ns)
            except (InvalidHandle, _rclpy().RCLError):
                if self._stop or not self.context.ok():
                    return  # shut down while waiting
                raise

    def _wait_and_take(self, timeout_ns: int) -> None:
        """One wait on the lane's subscriptions, then every queued message to its callback."""
        subs = self.subscriptions
        if self._wait_set is None:
            with self.context.handle:
                self._wait_set = _rclpy().WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle)
        wait_set = self._wait_set
        with ExitStack() as stack:
            for sub, _ in subs:
                stack.enter_context(sub.handle)
            stack.enter_context(self.context.handle)
            wait_set.clear_entities()
            for sub, _ in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.wait(timeout_ns)
        for sub, callback in subs:
            self._take_all(sub, callback)

    def _take_all(self, sub: Any, callback: Callable[[bytes], Any]) -> None:
        while not self._stop:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return
            callback(taken[0])

    def close(self) -> None:
        self._stop = True
        if self.thread.is_alive():
            self.thread.join(timeout=2.0)
        self.node.destroy_node()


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
    """Declare every field of a (nested) dataclass config as a typed, read-only ROS
    parameter with the field's description and range (gaitnet_common.params), and read it
    back.

    Nested dataclasses become dotted names ('terrain.void_density'). Returns a new config
    with the values the node was started with (params file or command line); an int given
    for a double parameter is taken as that double. A value of the wrong type or outside the
    field's range is a ValueError naming the parameter.
    """
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):  # type: ignore[arg-type]
        value = getattr(cfg, f.name)
        name = f'{prefix}{f.name}'
        if dataclasses.is_dataclass(value):
            values[f.name] = declare_config(node, value, prefix=f'{name}.')
            continue
        descriptor = parameter_descriptor(f, value, name)
        _coerce_override(node, name, descriptor.type)
        default = list(value) if isinstance(value, tuple) else value
        try:
            declared = node.declare_parameter(name, default, descriptor).value
        except InvalidParameterValueException:  # outside the descriptor's range
            given = node._parameter_overrides[name].value
            why = spec_of(f).problem(given, isinstance(given, int)) or 'in its range'
            raise ValueError(f'parameter {name!r} must be {why}, got {given!r}') from None
        except InvalidParameterTypeException as exc:
            raise ValueError(f'parameter {name!r}: {exc}') from None
        values[f.name] = _coerce(declared, value, name)
    out = dataclasses.replace(cfg, **values)  # type: ignore[type-var]
    check_ranges(out, prefix)
    return out


def parameter_descriptor(f: dataclasses.Field, default: Any, name: str) -> ParameterDescriptor:
    """The ROS descriptor of config field `f` (default value `default`): type, description,
    range and read_only (the nodes read their parameters once, at start)."""
    spec = spec_of(f)
    if spec is None:
        raise TypeError(f'config field {name!r} has no param() description and range')
    ptype = _TYPES.get(type(default[0]) if isinstance(default, tuple) and default
                       else type(default))
    if ptype is None or (isinstance(default, tuple) and not default):
        raise TypeError(f'config field {name!r}: no ROS parameter type for {default!r}')
    if isinstance(default, tuple):
        ptype = _ARRAY_TYPES[ptype]
    d = ParameterDescriptor(name=name, type=ptype, description=spec.doc, read_only=True,
                            additional_constraints=spec.constraints_text())
    if spec.numeric:
        if ptype in (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_INTEGER_ARRAY):
            d.integer_range = [IntegerRange(
                from_value=int(spec.lo) if spec.lo is not None else -2**63,
                to_value=int(spec.hi) if spec.hi is not None else 2**63 - 1)]
        else:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.lo) if spec.lo is not None else -math.inf,
                to_value=float(spec.hi) if spec.hi is not None else math.inf)]
    return d


_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {ParameterType.PARAMETER_BOOL: ParameterType.PARAMETER_BOOL_ARRAY,
                ParameterType.PARAMETER_INTEGER: ParameterType.PARAMETER_INTEGER_ARRAY,
                ParameterType.PARAMETER_DOUBLE: ParameterType.PARAMETER_DOUBLE_ARRAY,
                ParameterType.PARAMETER_STRING: ParameterType.PARAMETER_STRING_ARRAY}


def _coerce_override(node: Node, name: str, ptype: int) -> None:
    """An integer override (YAML `1`, `-p x:=1`) of a double parameter becomes that double,
    as ROS's own YAML reading would not do; other types are left to the declaration."""
    overrides = node._parameter_overrides  # rclpy keeps the start-time values here
    given = overrides.get(name)
    if given is None:
        return
    if ptype == ParameterType.PARAMETER_DOUBLE and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, value=float(given.value))
    elif (ptype == ParameterType.PARAMETER_DOUBLE_ARRAY
          and given.type_ == Parameter.Type.INTEGER_ARRAY):
        overrides[name] = Parameter(name, value=[float(v) for v in given.value])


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
