"""One robot's controller: footstep actions + velocity command + robot state -> joint command.

`Controller` is the N = 1 view of `batch_controller.BatchController` (modes, stance and swing
control, MPC: see there), for the ROS node, the in-process loops and the tests. Call order,
every control tick:

    ctrl = Controller(ControllerConfig())
    ctrl.set_command(u)                 # whenever the velocity command changes
    ctrl.update_heightmap(hm)           # whenever a new HeightMap arrives (25 Hz)
    ok, why = ctrl.submit_action(a)     # whenever the planner decides (25 Hz)
    cmd = ctrl.step(state, state_age)   # every tick; actions submitted before it start here

`state_age` is how old `state` is on the caller's steady clock (s); the in-process loop
passes 0. `sim_age` is its age in sim time where the state comes from a sim (nan: unknown);
it then decides hold and damping (batch_controller, "Staleness"). `snapshot()` /
`restore(snap)` save and continue the controller's state. With `set_mpc_deferred(True)` the
MPC is solved by the caller: `req = take_mpc_request()` after a step, `solve_request(req)`
(any thread), `apply_mpc_result(req, result)` before a later step.
"""

from __future__ import annotations

from collections.abc import Callable
import math

from gaitnet_common.types import (
    FootstepAction,
    HeightMap,
    JointCommand,
    RobotState,
    RobotStateBatch,
)
import numpy as np

from gaitnet_control.batch_controller import BatchController, ControllerSnapshot, MpcRequest
from gaitnet_control.config import ControllerConfig, ControllerStatus, Mode
from gaitnet_control.kinematics import Kinematics
from gaitnet_control.legs import LegStateMachine
from gaitnet_control.mpc import ConvexMpc, MpcResult

__all__ = ['Controller', 'ControllerConfig', 'ControllerSnapshot', 'ControllerStatus', 'Mode',
           'MpcRequest']


class Controller:
    """One robot's controller: a BatchController of one robot (`batch`)."""

    def __init__(self, cfg: ControllerConfig | None = None) -> None:
        self.batch = BatchController(1, cfg)
        self.cfg = self.batch.cfg
        self.legs = LegStateMachine(self.cfg.leg_config(), self.batch.legs, 0)
        self.torque_limit = self.batch.torque_limit
        self.swing_gains = self.batch.swing_gains
        self._states = RobotStateBatch.empty(1)
        self._age = np.zeros(1)
        self._sim_age = np.zeros(1)

    # ------------------------------------------------------------------ state, read-only

    @property
    def kin(self) -> Kinematics:
        """The kinematics of the last step (foot_pos, leg_jac, ..., rigid_body)."""
        return self.batch.kins[0]

    @property
    def mpc(self) -> ConvexMpc:
        return self.batch.mpcs[0]

    @property
    def mode(self) -> Mode:
        return self.batch.mode_of(0)

    @property
    def mode_reason(self) -> str:
        return self.batch.mode_reason[0]

    @property
    def mpc_solves(self) -> int:
        return int(self.batch.mpc_solves[0])

    @property
    def mpc_solve_ms(self) -> float:
        return float(self.batch.mpc_solve_ms[0])

    @property
    def mpc_failures(self) -> int:
        return int(self.batch.mpc_failures[0])

    @property
    def input_rejects(self) -> int:
        return int(self.batch.input_rejects[0])

    # Views of the batch's rows (writable: tests set a hold spot directly).
    @property
    def _u(self) -> np.ndarray:
        return self.batch.u[0]

    @property
    def _forces(self) -> np.ndarray:
        return self.batch.forces[0]

    @property
    def _hold(self) -> np.ndarray:
        return self.batch.hold[0]

    @property
    def _unloaded(self) -> np.ndarray:
        return self.batch.unloaded[0]

    def status(self) -> ControllerStatus:
        return self.batch.status(0)

    # ------------------------------------------------------------------ inputs

    def reset(self) -> None:
        """Back to STANDUP with all legs in stance (call after the sim resets)."""
        self.batch.reset()

    def set_command(self, u: np.ndarray) -> bool:
        """Velocity command [vx, vy, wz] in the yaw-aligned base frame; False if rejected."""
        return self.batch.set_command(0, u)

    def set_height_function(self, fn: Callable[[float, float], float] | None) -> None:
        """Terrain height at world (x, y) for swing targets; overrides the height map."""
        self.batch.set_height_function(0, fn)

    def update_heightmap(self, hm: HeightMap) -> bool:
        """Latest per-leg terrain patches for swing target heights; False if rejected."""
        return self.batch.update_heightmap(0, hm)

    def submit_action(self, action: FootstepAction) -> tuple[bool, str]:
        """Validate a footstep action; a valid one starts at the next step()."""
        return self.batch.submit_action(0, action)

    def notify_stale(self, age: float = math.inf, sim_age: float = math.nan) -> JointCommand:
        """Tell the controller no fresh state arrived for `age` s (wall) / `sim_age` s (sim
        time, nan: unknown); returns the held command or, past the timeout, damping."""
        return self.batch.notify_stale(0, age, sim_age)

    @property
    def holding(self) -> bool:
        return bool(self.batch.holding[0])

    # ------------------------------------------------------------------ deferred MPC

    def set_mpc_deferred(self, deferred: bool) -> None:
        """Solve the MPC outside step() (BatchController.set_mpc_deferred)."""
        self.batch.set_mpc_deferred(deferred)

    def take_mpc_request(self) -> MpcRequest | None:
        """The newest MPC problem due, once (None if none)."""
        return self.batch.take_mpc_request(0)

    def solve_request(self, req: MpcRequest) -> MpcResult:
        """Solve `req` with the controller's solver (safe beside step() in another thread)."""
        return self.batch.solve_request(req)

    def apply_mpc_result(self, req: MpcRequest, result: MpcResult) -> bool:
        """A finished solve becomes the stance forces from the next step (False: dropped,
        the controller was reset, damped or stood up since the request)."""
        return self.batch.apply_mpc_result(req, result)

    def terrain_height(self, x: float, y: float) -> float:
        """Terrain height at world (x, y): height function, else height map, else default."""
        return self.batch.terrain_height(0, x, y)

    def snapshot(self) -> ControllerSnapshot:
        """Everything of the controller that evolves (BatchController.snapshot)."""
        return self.batch.snapshot(0)

    def restore(self, snap: ControllerSnapshot, fresh_solvers: bool = False) -> None:
        """Continue from `snap` (BatchController.restore)."""
        self.batch.restore(0, snap, fresh_solvers)

    # ------------------------------------------------------------------ the tick

    def step(self, state: RobotState, state_age: float = 0.0,
             sim_age: float = math.nan) -> JointCommand:
        """One control tick: the joint command to apply until the next tick."""
        self._states.set_row(0, state)
        self._age[0] = state_age
        if math.isnan(sim_age):
            return self.batch.step(self._states, self._age).row(0)
        self._sim_age[0] = sim_age
        return self.batch.step(self._states, self._age, sim_age=self._sim_age).row(0)

    def _solve_mpc(self, state: RobotState) -> None:
        """One MPC solve for `state` with the kinematics of the last step (benchmarks)."""
        self._states.set_row(0, state)
        self.batch.solve_mpc(np.array([0]), self._states)

    def _reach_target(self, leg: int) -> np.ndarray:
        return self.batch._reach_target(0, leg)
