"""Config fields that describe themselves: one description and one range per field.

The node configs and the core configs declare their fields with `param()`; the same
metadata feeds the configs' own range checks (`check_ranges`) and the ROS parameter
descriptors the nodes declare (gaitnet_common.rosutil.declare_config). A descriptor's range
is the spec's closed range (ROS ranges have no open bounds): an open bound is stated in its
additional_constraints and enforced by `check_ranges`, which declare_config runs. ROS-free.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import math
from typing import Any

import numpy as np

META_KEY = 'gaitnet_param'


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """What a config field accepts. lo/hi: bounds (None = unbounded); lo_open/hi_open: the
    bound itself is excluded; choices: the allowed values (strings); constraint: a rule on
    other fields too, in words (checked by the config's own code)."""

    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    constraint: str = ''

    @property
    def numeric(self) -> bool:
        return self.lo is not None or self.hi is not None

    def range_text(self) -> str:
        """'> 0', '>= 0', 'in [0, 1]', 'in (0, 3.14159]' ... ('' when unbounded)."""
        if self.lo is not None and self.hi is None:
            return f'{">" if self.lo_open else ">="} {self.lo:g}'
        if self.hi is not None and self.lo is None:
            return f'{"<" if self.hi_open else "<="} {self.hi:g}'
        if self.lo is None:
            return ''
        return (f'in {"(" if self.lo_open else "["}{self.lo:g}, {self.hi:g}'
                f'{")" if self.hi_open else "]"}')

    def constraints_text(self) -> str:
        """The rules `ros2 param describe` shows under 'Additional constraints'."""
        parts = []
        if self.numeric:
            parts.append(f'finite, {self.range_text()}')
        if self.choices:
            parts.append(f'one of: {", ".join(self.choices)}')
        if self.constraint:
            parts.append(self.constraint)
        return '; '.join(parts)

    def problem(self, value: Any, integer: bool) -> str:
        """'' if one scalar `value` meets this spec, else what it must be."""
        if self.choices:
            return '' if value in self.choices else f'one of {", ".join(self.choices)}'
        if not self.numeric:
            return ''
        if isinstance(value, bool) or not isinstance(
                value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
            return f'a finite number {self.range_text()}'
        if integer and int(value) != value:
            return f'an integer {self.range_text()}'
        lo_ok = self.lo is None or (value > self.lo if self.lo_open else value >= self.lo)
        hi_ok = self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)
        if not (lo_ok and hi_ok):
            kind = 'an integer' if integer else 'a finite number'
            return f'{kind} {self.range_text()}'
        return ''


def param(default: Any = dataclasses.MISSING, doc: str = '', *, lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
          choices: Sequence[str] = (), constraint: str = '',
          default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its description and range (see ParamSpec)."""
    if not doc:
        raise ValueError('param() needs a description')
    spec = ParamSpec(doc, lo, hi, lo_open, hi_open, tuple(choices), constraint)
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={META_KEY: spec})
    return dataclasses.field(default=default, metadata={META_KEY: spec})


def spec_of(f: dataclasses.Field) -> ParamSpec | None:
    return f.metadata.get(META_KEY)


def check_ranges(cfg: object, prefix: str = '') -> None:
    """Raise ValueError naming the first field of `cfg` (not of nested configs) whose value
    is outside its param() range or choices; tuples are checked element by element."""
    for f in dataclasses.fields(cfg):  # type: ignore[arg-type]
        spec = spec_of(f)
        if spec is None:
            continue
        value = getattr(cfg, f.name)
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, tuple) or isinstance(value, (tuple, list)):
            items = tuple(value) if isinstance(value, (tuple, list)) else (value,)
            integer = bool(default) and isinstance(default[0], int) and not isinstance(
                default[0], bool)
            for item in items:
                why = spec.problem(item, integer)
                if why:
                    raise ValueError(f'{prefix}{f.name} must be {why} (each entry), got '
                                     f'{list(items)}')
            continue
        integer = isinstance(default, int) and not isinstance(default, bool)
        why = spec.problem(value, integer)
        if why:
            raise ValueError(f'{prefix}{f.name} must be {why}, got {value!r}')
