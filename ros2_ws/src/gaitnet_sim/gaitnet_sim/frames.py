"""The robot's frame tree (what /tf and /tf_static carry), from MuJoCo's body poses. ROS-free.

Frames: the world body is `odom` (gaitnet_common.ros_io.WORLD_FRAME), the trunk is
`base_link` (BASE_FRAME), every other robot body keeps its MJCF name (FL_hip, FL_thigh,
FL_calf, FL_foot, ...), and the sites on the trunk (imu, head) are frames of their own.

- dynamic: odom -> base_link and each jointed body relative to its parent body, from the
  world poses MuJoCo computed for the current qpos (data.xpos / data.xquat);
- static: each jointless body relative to its parent (model.body_pos / body_quat: the feet
  on the calves) and each trunk site relative to the trunk (model.site_pos / site_quat).

A transform parent -> child gives the child frame's pose in the parent frame: translation
(x, y, z) in m and rotation as a unit quaternion (w, x, y, z), MuJoCo's order.
"""

from __future__ import annotations

from dataclasses import dataclass

from gaitnet_common.ros_io import BASE_FRAME, WORLD_FRAME
import mujoco
import numpy as np


@dataclass(frozen=True)
class Transform:
    parent: str
    child: str
    translation: np.ndarray  # (3,) m
    rotation: np.ndarray  # (4,) unit quaternion w, x, y, z


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (w, x, y, z)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return out


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=np.float64), np.asarray(q, dtype=np.float64))
    return out


def relative(parent_pos: np.ndarray, parent_quat: np.ndarray, child_pos: np.ndarray,
             child_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The child's pose in the parent's frame, from both world poses."""
    inv = quat_conj(parent_quat)
    return quat_rotate(inv, child_pos - parent_pos), quat_mul(inv, child_quat)


class FrameTree:
    """The frame tree of one Go1Sim's robot; follows the sim across model rebuilds (reset
    onto a new terrain recompiles the model)."""

    def __init__(self, sim: object) -> None:
        self.sim = sim
        self._model: mujoco.MjModel | None = None
        self._index()

    def _index(self) -> None:
        m = self.sim.model
        if m is self._model:
            return
        base = int(self.sim.index.base_body)
        names = {0: WORLD_FRAME, base: BASE_FRAME}
        robot = [base]  # the base and every body below it, parents first
        for b in range(base + 1, m.nbody):
            if int(m.body_parentid[b]) in robot:
                robot.append(b)
                names[b] = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        # (parent body, child body) pairs
        self.moving = [(int(m.body_parentid[b]), b) for b in robot if m.body_jntnum[b] > 0]
        self.fixed = [(int(m.body_parentid[b]), b) for b in robot if m.body_jntnum[b] == 0]
        self.sites = [s for s in range(m.nsite) if int(m.site_bodyid[s]) == base]
        self.names = names
        self.base = base
        self._model = m

    def frames(self) -> list[str]:
        """Every frame name, the tree's root (odom) first."""
        self._index()
        m = self.sim.model
        return [self.names[0], *(self.names[b] for _, b in self.moving + self.fixed),
                *(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in self.sites)]

    def dynamic(self) -> list[Transform]:
        """The moving transforms at the sim's current state (odom -> base_link first)."""
        self._index()
        d = self.sim.data
        out = []
        for parent, child in self.moving:
            if parent == 0:
                pos, quat = d.xpos[child].copy(), d.xquat[child].copy()
            else:
                pos, quat = relative(d.xpos[parent], d.xquat[parent], d.xpos[child],
                                     d.xquat[child])
            out.append(Transform(self.names[parent], self.names[child], pos, quat))
        return out

    def static(self) -> list[Transform]:
        """The fixed transforms (jointless bodies, trunk sites), from the model."""
        self._index()
        m = self.sim.model
        out = [Transform(self.names[p], self.names[c], m.body_pos[c].copy(),
                         m.body_quat[c].copy()) for p, c in self.fixed]
        out += [Transform(BASE_FRAME, mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s),
                          m.site_pos[s].copy(), m.site_quat[s].copy()) for s in self.sites]
        return out
