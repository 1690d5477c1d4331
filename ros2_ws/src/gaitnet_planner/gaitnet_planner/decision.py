"""What a planner policy returns and the protocol every policy follows (planner node,
evaluation loops, training).

Policy protocol: reset(seed), decide(state, heightmap, u, in_swing) -> Decision.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from gaitnet_common.types import FootstepAction, HeightMap, RobotState
import numpy as np

from gaitnet_planner.candidates import Candidates


@dataclass
class Decision:
    """One planner decision and what it was made from (for FootstepCandidates/markers)."""

    action: FootstepAction
    candidates: Candidates  # (K,) rows, no-action rows included
    cost_maps: np.ndarray  # (4, 5, 5) float32 raw network output
    logits: np.ndarray  # (K,) float32 actor logits before masking (0 for single_leg)
    durations: np.ndarray  # (K,) float32 s per candidate (0 on no-action rows)
    chosen: int  # row of the chosen candidate (a no-action row when no step)
    xc: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))  # (18,) input


class Policy(Protocol):
    """What the planner node and the evaluation loops call."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; seed None reuses the configured seed."""

    def decide(self, state: RobotState, heightmap: HeightMap, u: np.ndarray,
               in_swing: np.ndarray) -> Decision:
        """One decision; u = [vx, vy, wz], in_swing (4,) bool from the controller."""
