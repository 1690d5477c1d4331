"""The Go1 MuJoCo model on a terrain, and the index tables that make readout cheap.

`build_model` loads the Go1 MJCF with mujoco.MjSpec, adds the terrain as static world geoms
in their own geom group and compiles. `ModelIndex` resolves every name the simulator needs
(joints, actuators, feet, base) once per model, so the per-step code only slices arrays.

State readout sensors are added to the model, so MuJoCo computes them in C during the step:
per foot a contact sensor (foot geom vs the world body, which holds only terrain) and a frame
sensor (foot site in the trunk frame), and a velocimeter (base linear velocity, base frame).

Collision filtering (contype/conaffinity): robot geoms collide with the terrain only, not with
each other, as Isaac Lab's Go1 (self-collisions disabled) that the thesis trained with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from gaitnet_common.constants import (
    ACTUATOR_NAMES,
    BASE_BODY,
    FOOT_NAMES,
    FOOT_RADIUS,
    JOINT_NAMES,
    go1_xml_path,
)
import mujoco
import numpy as np

from gaitnet_sim.terrain import Terrain

TERRAIN_GEOM_GROUP = 1  # geom group of every terrain geom (the Go1 uses 2 visual, 3 collision)
ROBOT_CONTYPE = 1  # robot geoms: contype 1, conaffinity 0 -> no self-collision
TERRAIN_CONAFFINITY = 1  # terrain geoms: contype 0, conaffinity 1 -> collide with the robot
BASE_SITE = 'imu'  # site at the trunk origin, axes aligned with the trunk
TERRAIN_RGBA = (0.55, 0.55, 0.5, 1.0)
FLOOR_RGBA = (0.25, 0.2, 0.2, 1.0)


@lru_cache(maxsize=1)
def _go1_spec() -> mujoco.MjSpec:
    """The parsed Go1 MJCF, parsed once per process; callers work on copies."""
    return mujoco.MjSpec.from_file(str(go1_xml_path()))


MJCF_FOOT_SOLIMP: tuple[float, ...] = (0.015, 1.0, 0.031, 0.5, 2.0)  # soft: ~2 cm sink
STIFF_FOOT_SOLIMP: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo's default


def build_model(terrain: Terrain, physics_dt: float, visual_meshes: bool = False,
                foot_solimp: tuple[float, ...] = MJCF_FOOT_SOLIMP) -> mujoco.MjModel:
    """Compile the Go1 standing on `terrain`, stepping at `physics_dt` seconds.

    Without visual meshes (the default) a build takes ~1 ms instead of ~100 ms; the meshes
    are drawing-only geoms (contype 0, no mass: the MJCF gives explicit inertials), so the
    physics is identical either way. foot_solimp is the foot geoms' contact impedance.
    """
    spec = _go1_spec().copy()
    spec.option.timestep = physics_dt
    for geom in spec.geoms:
        if geom.name in FOOT_NAMES:
            geom.solimp = list(foot_solimp)
    if not visual_meshes:
        for geom in [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]:
            spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
    for geom in spec.geoms:
        if geom.contype or geom.conaffinity:
            geom.contype = ROBOT_CONTYPE
            geom.conaffinity = 0
    world = spec.worldbody
    for i, box in enumerate(terrain.boxes()):
        world.add_geom(name=f'terrain_{i}', type=mujoco.mjtGeom.mjGEOM_BOX,
                       pos=list(box.center), size=list(box.half_size),
                       group=TERRAIN_GEOM_GROUP, contype=0, conaffinity=TERRAIN_CONAFFINITY,
                       rgba=list(TERRAIN_RGBA))
    # The floor of every hole and of the space around the terrain. Its size only sets how far
    # it is drawn; as a plane it is infinite for collisions and ray casts.
    x0, x1, y0, y1 = terrain.grid_bounds
    world.add_geom(name='terrain_floor', type=mujoco.mjtGeom.mjGEOM_PLANE,
                   pos=[(x0 + x1) / 2, (y0 + y1) / 2, -terrain.void_depth],
                   size=[(x1 - x0) / 2 + 2.0, (y1 - y0) / 2 + 2.0, 0.1],
                   group=TERRAIN_GEOM_GROUP, contype=0, conaffinity=TERRAIN_CONAFFINITY,
                   rgba=list(FLOOR_RGBA))
    _add_readout_sensors(spec)
    return spec.compile()


def _add_readout_sensors(spec: mujoco.MjSpec) -> None:
    """Foot contacts, foot positions in the base frame and base velocity, as sensors."""
    found_only = [1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 0, 1]  # data, reduce, num
    for leg in FOOT_NAMES:
        spec.add_sensor(name=f'{leg}_contact', type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=leg,
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname='world', intprm=found_only)
    for leg in FOOT_NAMES:
        spec.add_sensor(name=f'{leg}_pos_base', type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=leg,
                        reftype=mujoco.mjtObj.mjOBJ_XBODY, refname=BASE_BODY)
    spec.add_sensor(name='base_lin_vel', type=mujoco.mjtSensor.mjSENS_VELOCIMETER,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=BASE_SITE)


@dataclass
class ModelIndex:
    """Addresses of everything the simulator reads or writes, resolved from names."""

    qpos_joints: np.ndarray  # (12,) qpos addresses of JOINT_NAMES
    qvel_joints: np.ndarray  # (12,) qvel addresses of JOINT_NAMES
    qpos_base: int  # qpos address of the free joint (x y z qw qx qy qz)
    qvel_base: int  # qvel address of the free joint (v world, w base)
    actuators: np.ndarray  # (12,) actuator ids driving JOINT_NAMES, in that order
    ctrl_low: np.ndarray  # (12,) actuator ctrlrange, N*m
    ctrl_high: np.ndarray
    base_body: int  # body id of the trunk
    foot_sites: np.ndarray  # (4,) site ids in leg order
    foot_geoms: np.ndarray  # (4,) geom ids in leg order (for contact-force readout)
    is_terrain: np.ndarray  # (ngeom,) True for terrain geoms
    home_qpos: np.ndarray  # (nq,) the MJCF 'home' keyframe
    contact_adr: np.ndarray  # (4,) sensordata addresses of the foot contact flags
    foot_pos_adr: slice  # sensordata slice of the (4, 3) foot positions in the base frame
    lin_vel_adr: slice  # sensordata slice of the base linear velocity in the base frame

    @staticmethod
    def of(model: mujoco.MjModel) -> ModelIndex:
        joints = [model.joint(name) for name in JOINT_NAMES]
        free = [j for j in range(model.njnt)
                if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if len(free) != 1:
            raise ValueError('expected exactly one free joint (the Go1 base)')
        actuators = np.array([model.actuator(name).id for name in ACTUATOR_NAMES])
        joint_ids = np.array([j.id for j in joints])
        if not np.array_equal(model.actuator_trnid[actuators, 0], joint_ids):
            raise ValueError('actuator order does not match joint order')
        ctrl = model.actuator_ctrlrange[actuators]
        foot_pos = [int(model.sensor(f'{leg}_pos_base').adr[0]) for leg in FOOT_NAMES]
        if foot_pos != list(range(foot_pos[0], foot_pos[0] + 3 * len(FOOT_NAMES), 3)):
            raise ValueError('foot position sensors are not contiguous')
        vel = int(model.sensor('base_lin_vel').adr[0])
        return ModelIndex(
            qpos_joints=np.array([model.jnt_qposadr[j] for j in joint_ids]),
            qvel_joints=np.array([model.jnt_dofadr[j] for j in joint_ids]),
            qpos_base=int(model.jnt_qposadr[free[0]]),
            qvel_base=int(model.jnt_dofadr[free[0]]),
            actuators=actuators,
            ctrl_low=ctrl[:, 0].copy(),
            ctrl_high=ctrl[:, 1].copy(),
            base_body=model.body(BASE_BODY).id,
            foot_sites=np.array([model.site(name).id for name in FOOT_NAMES]),
            foot_geoms=np.array([model.geom(name).id for name in FOOT_NAMES]),
            is_terrain=model.geom_group == TERRAIN_GEOM_GROUP,
            home_qpos=model.key('home').qpos.copy(),
            contact_adr=np.array([model.sensor(f'{leg}_contact').adr[0] for leg in FOOT_NAMES]),
            foot_pos_adr=slice(foot_pos[0], foot_pos[0] + 3 * len(FOOT_NAMES)),
            lin_vel_adr=slice(vel, vel + 3),
        )


def standing_base_height(model: mujoco.MjModel, index: ModelIndex,
                         joint_pos: np.ndarray) -> float:
    """Base height (m) at which the lowest foot sphere just touches z = 0 with `joint_pos`."""
    data = mujoco.MjData(model)
    data.qpos[:] = index.home_qpos
    data.qpos[index.qpos_base:index.qpos_base + 3] = 0.0
    data.qpos[index.qpos_joints] = joint_pos
    mujoco.mj_kinematics(model, data)
    return float(-data.site_xpos[index.foot_sites, 2].min() + FOOT_RADIUS)

