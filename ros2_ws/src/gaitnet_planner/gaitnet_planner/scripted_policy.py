"""The scripted footstep planner (gaitnet_planner.scripted) behind the Policy protocol.

No learning: fixed leg sequences ('crawl' one leg at a time, 'diagonal' pairs) with
velocity-driven footholds moved off voids seen in the height map (gaitnet_planner.scripted).
It lets the whole graph walk without any checkpoint (bring-up, the ROS/in-process parity
test) and is a reference row next to the learned policies.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.constants import COSTMAP_GRID, NO_ACTION, NUM_LEGS
from gaitnet_common.types import HeightMap, RobotState
import numpy as np

from gaitnet_planner.candidates import Candidates
from gaitnet_planner.decision import Decision
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner, heightmap_void_query


@dataclass
class _Status:
    """What ScriptedPlanner reads of the controller status."""

    in_swing: np.ndarray
    mode: str = 'WALK'  # the controller itself rejects actions before WALK


def _single_candidate(leg: int, dx: float, dy: float, rows: int, cols: int) -> Candidates:
    step = leg != NO_ACTION
    legs = np.array([leg, NO_ACTION] if step else [NO_ACTION], dtype=np.int64)
    n = legs.size
    return Candidates(legs=legs, dx=np.array([dx, 0.0][:n], dtype=np.float32),
                      dy=np.array([dy, 0.0][:n], dtype=np.float32),
                      cost=np.zeros(n, dtype=np.float32), noaction=legs == NO_ACTION,
                      rows=np.full(n, -1, dtype=np.int64), cols=np.full(n, -1, dtype=np.int64),
                      upsampled=np.zeros((NUM_LEGS, rows, cols), dtype=np.float32),
                      mask=np.zeros((NUM_LEGS, rows, cols), dtype=bool))


class ScriptedPolicy:
    """Policy protocol over gaitnet_planner.scripted.ScriptedPlanner."""

    def __init__(self, cfg: ScriptedConfig | None = None, name: str = 'scripted') -> None:
        self.cfg = cfg or ScriptedConfig()
        self.name = name
        self.planner = ScriptedPlanner(self.cfg)

    def reset(self, seed: int | None = None) -> None:
        self.planner.reset()

    def decide(self, state: RobotState, heightmap: HeightMap, u: np.ndarray,
               in_swing: np.ndarray) -> Decision:
        self.planner.is_void = heightmap_void_query(heightmap)
        action = self.planner(state, np.asarray(u, dtype=float),
                              _Status(np.asarray(in_swing, dtype=bool)))
        rows, cols = heightmap.valid.shape[1:]
        cand = _single_candidate(action.leg, action.dx, action.dy, rows, cols)
        durations = np.where(cand.noaction, 0.0, action.duration).astype(np.float32)
        return Decision(action=action, candidates=cand,
                        cost_maps=np.zeros((NUM_LEGS, COSTMAP_GRID, COSTMAP_GRID),
                                           dtype=np.float32),
                        logits=np.zeros(cand.legs.size, dtype=np.float32), durations=durations,
                        chosen=0)
