"""BatchKinematics (closed form over a batch) against Kinematics.update and MuJoCo itself."""

from __future__ import annotations

from control_harness import make_sim, run_closed_loop
from gaitnet_common.constants import FOOT_NAMES, JOINT_NAMES, go1_xml_path
from gaitnet_common.geometry import mat_to_rpy, quat_to_mat
from gaitnet_common.types import RobotState, RobotStateBatch
from gaitnet_control.batch_controller import BatchController
from gaitnet_control.batch_kinematics import BatchKinematics, mat_to_rpy_batch, quat_to_mat_batch
from gaitnet_control.config import ControllerConfig, Mode
from gaitnet_control.controller import Controller
from gaitnet_control.kinematics import Kinematics
from gaitnet_planner.scripted import ScriptedConfig, ScriptedPlanner
import mujoco
import numpy as np
import pytest

OUTPUTS = ('rot', 'rpy', 'foot_pos', 'foot_vel', 'leg_jac', 'leg_gravity')
TOL = 1e-9  # absolute, SI units


def _random_states(model: mujoco.MjModel, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random base poses (any orientation, quaternion norms 0.5..2), joint angles in range,
    velocities up to a fast fall."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-5.0, -5.0, 0.0], [5.0, 5.0, 1.0], (n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat *= rng.uniform(0.5, 2.0, (n, 1))
    ranges = np.array([model.jnt_range[model.joint(j).id] for j in JOINT_NAMES])
    q = rng.uniform(ranges[:, 0], ranges[:, 1], (n, 12))
    v = rng.normal(0.0, 1.5, (n, 3))
    w = rng.normal(0.0, 3.0, (n, 3))
    qd = rng.normal(0.0, 10.0, (n, 12))
    return pos, quat, q, v, w, qd


def _tilted_states(model: mujoco.MjModel, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Random states whose orientation has large roll and pitch (up to 85 degrees of pitch,
    any roll and yaw)."""
    pos, _, q, v, w, qd = _random_states(model, n, seed)
    rng = np.random.default_rng(seed + 1)
    roll = rng.uniform(-np.pi, np.pi, n)
    pitch = rng.uniform(-1.48, 1.48, n)
    yaw = rng.uniform(-np.pi, np.pi, n)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    quat = np.stack((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy), axis=1)
    return pos, quat, q, v, w, qd


def _worst_errors(batch: BatchKinematics, kin: Kinematics,
                  states: tuple[np.ndarray, ...]) -> dict[str, float]:
    batch.update(*states)
    worst = dict.fromkeys(OUTPUTS, 0.0)
    for i in range(states[0].shape[0]):
        kin.update(*(a[i] for a in states))
        for name in OUTPUTS:
            err = float(np.abs(getattr(batch, name)[i] - getattr(kin, name)).max())
            worst[name] = max(worst[name], err)
    return worst


@pytest.fixture(scope='module')
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(go1_xml_path()))


@pytest.mark.parametrize('make_states', [_random_states, _tilted_states])
def test_random_poses_match_kinematics(model: mujoco.MjModel, make_states) -> None:
    n = 256
    states = make_states(model, n, seed=3)
    worst = _worst_errors(BatchKinematics(n, model), Kinematics(model), states)
    assert all(err < TOL for err in worst.values()), worst


def test_foot_velocity_and_gravity_match_mujoco_forward(model: mujoco.MjModel) -> None:
    """Independently of Kinematics: site velocities from mj_objectVelocity and the leg rows
    of qfrc_bias from mj_forward at zero velocity."""
    n = 200
    pos, quat, q, v, w, qd = _random_states(model, n, seed=11)
    batch = BatchKinematics(n, model)
    batch.update(pos, quat, q, v, w, qd)
    d = mujoco.MjData(model)
    qadr = [model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES]
    dadr = [model.jnt_dofadr[model.joint(j).id] for j in JOINT_NAMES]
    sites = [model.site(s).id for s in FOOT_NAMES]
    vel6 = np.zeros(6)
    for i in range(n):
        d.qpos[0:3], d.qpos[3:7], d.qpos[qadr] = pos[i], quat[i], q[i]
        d.qvel[:] = 0.0
        mujoco.mj_forward(model, d)
        assert np.abs(batch.leg_gravity[i].reshape(12) - d.qfrc_bias[dadr]).max() < TOL
        rot = d.xmat[model.body('trunk').id].reshape(3, 3)
        d.qvel[0:3], d.qvel[3:6], d.qvel[dadr] = rot @ v[i], w[i], qd[i]
        mujoco.mj_forward(model, d)
        for leg, site in enumerate(sites):
            mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_SITE, site, vel6, 0)
            assert np.abs(batch.foot_vel[i, leg] - vel6[3:]).max() < TOL
            assert np.abs(batch.foot_pos[i, leg] - d.site_xpos[site]).max() < TOL
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, d, jacp, None, site)
            assert np.abs(batch.leg_jac[i, leg] - jacp[:, dadr[3 * leg:3 * leg + 3]]).max() \
                < TOL


def test_closed_loop_walking_states_match_kinematics(model: mujoco.MjModel) -> None:
    """States of the controller walking diagonal pairs at 0.2 m/s on flat ground."""
    recorded: list[tuple[np.ndarray, ...]] = []

    def record(i: int, state) -> None:
        if i % 5 == 0:
            recorded.append((state.base_pos, state.base_quat, state.q, state.base_lin_vel,
                             state.base_ang_vel, state.qd))

    ctrl = Controller()
    planner = ScriptedPlanner(ScriptedConfig(pattern='diagonal', swing_duration=0.2))
    log = run_closed_loop(make_sim('flat'), ctrl, 2.0, u=np.array([0.2, 0.0, 0.0]),
                          planner=planner, on_tick=record)
    assert not log.terminated and 'WALK' in log.modes
    states = tuple(np.array(column) for column in zip(*recorded, strict=True))
    assert np.abs(states[5]).max() > 1.0  # legs swung during the run
    worst = _worst_errors(BatchKinematics(len(recorded), model), Kinematics(model), states)
    assert all(err < TOL for err in worst.values()), worst


def test_rows_updates_only_those_rows(model: mujoco.MjModel) -> None:
    n = 8
    first = _random_states(model, n, seed=5)
    second = _random_states(model, n, seed=6)
    batch = BatchKinematics(n, model)
    batch.update(*first)
    before = {name: getattr(batch, name).copy() for name in OUTPUTS}
    rows = np.array([6, 1, 3])
    batch.update(*second, rows=rows)
    expected = BatchKinematics(n, model)
    expected.update(*second)
    others = np.setdiff1d(np.arange(n), rows)
    for name in OUTPUTS:
        out = getattr(batch, name)
        assert np.array_equal(out[others], before[name][others]), name
        assert np.allclose(out[rows], getattr(expected, name)[rows], rtol=0.0, atol=1e-12)
    batch.update(*first, rows=np.array([], dtype=int))
    assert np.array_equal(batch.foot_pos[rows], expected.foot_pos[rows])
    mask = np.zeros(n, dtype=bool)
    mask[rows] = True
    masked = BatchKinematics(n, model)
    masked.update(*first)
    masked.update(*second, rows=mask)
    for name in OUTPUTS:
        assert np.array_equal(getattr(masked, name), getattr(batch, name)), name
    with pytest.raises(ValueError, match='row mask'):
        masked.update(*second, rows=mask[:5])
    for every in (np.arange(n), np.arange(n)[::-1]):  # all rows, in order and permuted
        batch.update(*first, rows=every)
        for name in OUTPUTS:
            assert np.allclose(getattr(batch, name), before[name], rtol=0.0, atol=1e-12), name


def test_a_general_tree_matches_mujoco() -> None:
    """Nothing Go1-specific is assumed beyond the tree: tilted joint axes and anchors off the
    body origin, rotated bodies, joint reference angles (qpos0), moved foot sites, a massive
    jointless body on a thigh and tilted gravity all agree with MuJoCo."""
    rng = np.random.default_rng(21)
    spec = mujoco.MjSpec.from_file(str(go1_xml_path()))
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            joint.axis = np.array(joint.axis) + rng.normal(0.0, 0.3, 3)
            joint.pos = rng.normal(0.0, 0.02, 3)
            joint.ref = rng.uniform(-0.3, 0.3)
    for body in spec.bodies:
        if body.name.endswith(('_hip', '_thigh', '_calf')):
            quat = np.array([1.0, 0.0, 0.0, 0.0]) + rng.normal(0.0, 0.2, 4)
            body.quat = quat / np.linalg.norm(quat)
    for name in FOOT_NAMES:
        spec.site(name).pos = np.array(spec.site(name).pos) + rng.normal(0.0, 0.02, 3)
    payload = spec.body('FL_thigh').add_body(name='payload', pos=[0.01, 0.03, -0.05],
                                             quat=[0.9, 0.1, 0.3, 0.2])
    payload.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=0.4,
                     pos=[0.02, 0.0, 0.01], contype=0, conaffinity=0)
    spec.option.gravity = [0.5, -1.0, -9.7]
    model = spec.compile()
    assert np.any(model.qpos0[7:] != 0.0)
    n = 64
    states = _random_states(model, n, seed=22)
    worst = _worst_errors(BatchKinematics(n, model), Kinematics(model), states)
    assert all(err < TOL for err in worst.values()), worst


def test_an_unsupported_tree_is_refused() -> None:
    spec = mujoco.MjSpec.from_file(str(go1_xml_path()))
    spec.joint('FR_calf_joint').type = mujoco.mjtJoint.mjJNT_SLIDE
    with pytest.raises(ValueError, match='FR_calf_joint.*not a hinge'):
        BatchKinematics(1, spec.compile())
    spec = mujoco.MjSpec.from_file(str(go1_xml_path()))
    spec.site('RL').name = 'RL_calf_site'
    spec.body('RL_thigh').add_site(name='RL', pos=[0.0, 0.0, -0.2])
    with pytest.raises(ValueError, match="foot site 'RL' must be on body 'RL_calf'"):
        BatchKinematics(1, spec.compile())


def test_inputs_are_checked(model: mujoco.MjModel) -> None:
    batch = BatchKinematics(3, model)
    states = list(_random_states(model, 3, seed=1))
    states[2] = states[2][:, :11]
    with pytest.raises(ValueError, match=r'expected shape \(3, 12\)'):
        batch.update(*states)
    with pytest.raises(ValueError, match='positive integer'):
        BatchKinematics(0, model)


def test_a_zero_quaternion_reads_as_identity_as_in_mujoco(model: mujoco.MjModel) -> None:
    states = list(_random_states(model, 2, seed=2))
    states[1][0] = 0.0
    worst = _worst_errors(BatchKinematics(2, model), Kinematics(model), tuple(states))
    assert all(err < TOL for err in worst.values()), worst


def test_rigid_body_and_damping_are_the_kinematics_ones(model: mujoco.MjModel) -> None:
    batch, kin = BatchKinematics(2, model), Kinematics(model)
    assert np.array_equal(batch.joint_damping, kin.joint_damping)
    assert batch.rigid_body.mass == kin.rigid_body.mass
    assert np.array_equal(batch.rigid_body.inertia_base, kin.rigid_body.inertia_base)


def test_disabled_gravity_gives_no_gravity_torques(model: mujoco.MjModel) -> None:
    spec = mujoco.MjSpec.from_file(str(go1_xml_path()))
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_GRAVITY
    weightless = spec.compile()
    states = _random_states(weightless, 16, seed=8)
    worst = _worst_errors(BatchKinematics(16, weightless), Kinematics(weightless), states)
    assert all(err < TOL for err in worst.values()), worst
    batch = BatchKinematics(16, weightless)
    batch.update(*states)
    assert np.abs(batch.leg_gravity).max() < TOL


def test_rotation_helpers_match_the_single_robot_ones(model: mujoco.MjModel) -> None:
    _, quat, *_ = _tilted_states(model, 50, seed=4)
    rot = quat_to_mat_batch(2.0 * quat)
    rpy = mat_to_rpy_batch(rot)
    for i in range(50):
        assert np.abs(rot[i] - quat_to_mat(quat[i])).max() < 1e-15
        assert np.abs(rpy[i] - mat_to_rpy(rot[i])).max() < 1e-15


class _BatchKinematicsController(BatchController):
    """BatchController wired to BatchKinematics as the report describes: its output arrays
    are the controller's (so every Kinematics' views still read them) and
    _update_kinematics is one call."""

    def __init__(self, n: int, cfg: ControllerConfig) -> None:
        super().__init__(n, cfg)
        self.batch_kin = BatchKinematics(n, self.kins[0].model)
        for name in OUTPUTS:
            setattr(self, name, getattr(self.batch_kin, name))
        for i, kin in enumerate(self.kins):
            kin.foot_pos, kin.foot_vel = self.foot_pos[i], self.foot_vel[i]
            kin.leg_jac, kin.leg_gravity = self.leg_jac[i], self.leg_gravity[i]

    def _update_kinematics(self, rows: np.ndarray, states: RobotStateBatch) -> None:
        self.batch_kin.update(states.base_pos, states.base_quat, states.q,
                              states.base_lin_vel, states.base_ang_vel, states.qd, rows=rows)


def test_the_controller_on_batch_kinematics_commands_as_on_kinematics() -> None:
    """Two robots (crawl; diagonal pairs with a NaN state at tick 1200, so one tick updates
    a subset of rows) driven by the stock BatchController; the one on BatchKinematics gets
    the same states and actions, and its commands agree at every tick."""
    cfg = ControllerConfig(mpc_prepare_solvers=False)
    stock, batched = BatchController(2, cfg), _BatchKinematicsController(2, cfg)
    sims = [make_sim('flat'), make_sim('flat')]
    planners = [ScriptedPlanner(ScriptedConfig(pattern=p, swing_duration=0.2))
                for p in ('crawl', 'diagonal')]
    u = np.array([0.15, 0.0, 0.0])
    robots = [sim.reset(0) for sim in sims]
    for ctrl in (stock, batched):
        for i in range(2):
            ctrl.set_command(i, u)
    states = RobotStateBatch.empty(2)
    worst = 0.0
    for tick in range(1500):
        for i in range(2):
            state = robots[i]
            if tick % 40 == 0:
                action = planners[i](state, u, stock.status(i))
                for ctrl in (stock, batched):
                    ctrl.submit_action(i, action)
            if i == 1 and tick == 1200:
                state = RobotState(**{**state.__dict__, 'qd': np.full(12, np.nan)})
            states.set_row(i, state)
        cmds, other = stock.step(states), batched.step(states)
        for a, b in zip((cmds.q, cmds.qd, cmds.kp, cmds.kd, cmds.tau),
                        (other.q, other.qd, other.kp, other.kd, other.tau), strict=True):
            worst = max(worst, float(np.abs(a - b).max()))
        for i in range(2):
            sims[i].step(cmds.row(i))
            robots[i] = sims[i].state()
    assert [stock.mode_of(i) for i in range(2)] == [Mode.WALK, Mode.STANDUP]  # NaN: restart
    assert stock.mpc_solves.min() > 0
    assert worst < 1e-6, worst
