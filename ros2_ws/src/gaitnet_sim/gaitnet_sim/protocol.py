"""Named episode protocols: the termination thresholds and the reset randomisation that an
episode runs with. The evaluation records the protocol in each results folder's config, and
the training environment uses the same one.

- `thesis`: the thesis' public code (opsullivan85/gaitnet, read 2026-12-18:
  gaitnet/gaitnet/env_cfg/terminations.py and events.py, with the evaluation's overrides in
  gaitnet/eval/eval_gaitnet.py). bad_orientation beyond 20 degrees of trunk tilt,
  root_height_below_minimum below 0.15 m, foot_in_void for a foot centre below z = -0.05 m.
  At reset the base x and y are uniform within +-0.1 m of the spawn pose, the yaw is 0 (the
  evaluation's override of training's +-pi), and each joint starts at its default position
  times a factor uniform in [0.45, 0.55] (Isaac Lab's reset_joints_by_scale), at rest.
- `extended`: the thesis protocol's terminations and reset on harder cells than the thesis
  grid (faster commands, denser voids: gaitnet_training.evaluation.spec.GRIDS). It has its
  own name so that its rows are never counted with thesis rows; it is an extension of this
  project, not the thesis' protocol.
- `project`: this project's thresholds before the thesis protocol (tilt 1.0 rad, base
  0.12 m, a foot centre 0.043 m below the surface) and no reset randomisation. Every
  evaluation folder made before the protocol existed ran it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any

from gaitnet_common.constants import FOOT_RADIUS

from gaitnet_sim.sim import SimConfig
from gaitnet_sim.terminations import TerminationConfig

THESIS_MAX_TILT = math.radians(20.0)  # rad
THESIS_MIN_BASE_HEIGHT = 0.15  # m
THESIS_FOOT_VOID_Z = -0.05  # m, world z of a foot centre in a void
THESIS_INIT_XY_RANGE = 0.1  # m
THESIS_INIT_JOINT_SCALE = (0.45, 0.55)


@dataclass(frozen=True)
class Protocol:
    """What an episode's sim is configured with, beyond the terrain and the duration."""

    name: str
    termination: TerminationConfig
    init_xy_range: float = 0.0  # m
    init_joint_scale: tuple[float, float] = (1.0, 1.0)

    def apply(self, cfg: SimConfig) -> SimConfig:
        """cfg with this protocol's terminations and reset randomisation."""
        return replace(cfg, termination=replace(self.termination),
                       init_xy_range=self.init_xy_range,
                       init_joint_scale=tuple(self.init_joint_scale))

    def sim_params(self) -> list[str]:
        """The sim node's parameters (`name:=value`) for this protocol."""
        t = self.termination
        lo, hi = self.init_joint_scale
        return [f'termination.max_tilt:={t.max_tilt!r}',
                f'termination.min_base_height:={t.min_base_height!r}',
                f'termination.foot_void_margin:={t.foot_void_margin!r}',
                f'init_xy_range:={float(self.init_xy_range)!r}',
                f'init_joint_scale:=[{float(lo)!r}, {float(hi)!r}]']

    def to_dict(self) -> dict[str, Any]:
        t = self.termination
        return {'name': self.name, 'max_tilt': t.max_tilt,
                'min_base_height': t.min_base_height, 'foot_void_z': t.foot_void_z,
                'init_xy_range': self.init_xy_range,
                'init_joint_scale': list(self.init_joint_scale)}


THESIS = Protocol(
    'thesis',
    TerminationConfig(max_tilt=THESIS_MAX_TILT, min_base_height=THESIS_MIN_BASE_HEIGHT,
                      foot_void_margin=-THESIS_FOOT_VOID_Z - FOOT_RADIUS),
    init_xy_range=THESIS_INIT_XY_RANGE, init_joint_scale=THESIS_INIT_JOINT_SCALE)
EXTENDED = replace(THESIS, name='extended')
# Pinned: what the folders from before protocols ran, whatever TerminationConfig's defaults
# become.
PROJECT = Protocol('project', TerminationConfig(max_tilt=1.0, min_base_height=0.12,
                                                foot_void_margin=0.02))
PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (THESIS, EXTENDED, PROJECT)}


def protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise ValueError(f'unknown protocol {name!r}; known: {", ".join(PROTOCOLS)}')
    return PROTOCOLS[name]


__all__ = ['EXTENDED', 'PROJECT', 'PROTOCOLS', 'THESIS', 'Protocol', 'protocol']
