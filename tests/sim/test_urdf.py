"""gaitnet_sim.urdf: the URDF's links are /tf's frames and its kinematics are MuJoCo's."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import unquote, urlparse
import xml.etree.ElementTree as ET

from gaitnet_common.constants import JOINT_NAMES
from gaitnet_sim.frames import FrameTree
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.urdf import JOINT_VELOCITY_LIMIT, main, robot_description, rpy
import mujoco
import numpy as np
import pytest


def rot_rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: Rz(y) @ Ry(p) @ Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def fk(root: ET.Element, q: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every link's (position, rotation matrix) in the root link, from the URDF alone."""
    joints = {j.find('child').get('link'): j for j in root.iter('joint')}
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def pose(link: str) -> tuple[np.ndarray, np.ndarray]:
        if link not in poses:
            j = joints.get(link)
            if j is None:
                poses[link] = (np.zeros(3), np.eye(3))
            else:
                pp, pr = pose(j.find('parent').get('link'))
                o = j.find('origin')
                t, r = floats(o.get('xyz')), rot_rpy(*floats(o.get('rpy')))
                if j.get('type') == 'revolute':
                    r = r @ rot_axis(floats(j.find('axis').get('xyz')), q[j.get('name')])
                poses[link] = (pp + pr @ t, pr @ r)
        return poses[link]

    for link in root.iter('link'):
        pose(link.get('name'))
    return poses


@pytest.fixture(scope='module')
def sim_and_urdf() -> tuple[Go1Sim, ET.Element]:
    sim = Go1Sim(SimConfig())
    return sim, ET.fromstring(robot_description(sim))


def test_links_are_the_tf_frames_and_joints_the_sims(sim_and_urdf) -> None:
    sim, root = sim_and_urdf
    links = [link.get('name') for link in root.iter('link')]
    assert len(links) == len(set(links))
    assert set(links) == set(FrameTree(sim).frames()) - {'odom'}
    children = {j.find('child').get('link') for j in root.iter('joint')}
    assert set(links) - children == {'base_link'}, 'one root: base_link'
    m = sim.model
    revolute = {j.get('name'): j for j in root.iter('joint') if j.get('type') == 'revolute'}
    assert sorted(revolute) == sorted(JOINT_NAMES)
    for name, j in revolute.items():
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        limit = j.find('limit')
        assert np.allclose([float(limit.get('lower')), float(limit.get('upper'))],
                           m.jnt_range[jid], atol=1e-9), name
        assert np.allclose(floats(j.find('axis').get('xyz')), m.jnt_axis[jid])
        assert float(limit.get('effort')) == pytest.approx(float(
            np.abs(m.actuator_ctrlrange[m.actuator_trnid[:, 0] == jid]).max()))
        assert float(limit.get('velocity')) == JOINT_VELOCITY_LIMIT
    masses = [float(e.get('value')) for e in root.iter('mass')]
    robot = [b for b in range(m.nbody) if b >= sim.index.base_body]
    assert sum(masses) == pytest.approx(float(m.body_mass[robot].sum()), rel=1e-6)


def test_forward_kinematics_equal_mujocos_at_random_joint_angles(sim_and_urdf) -> None:
    sim, root = sim_and_urdf
    m, d = sim.model, mujoco.MjData(sim.model)
    rng = np.random.default_rng(0)
    base = int(sim.index.base_body)
    for _ in range(5):
        q = {}
        for name in JOINT_NAMES:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            q[name] = float(rng.uniform(*m.jnt_range[j]))
            d.qpos[m.jnt_qposadr[j]] = q[name]
        quat = rng.normal(size=4)  # any base pose: the links are compared base-relative
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        mujoco.mj_kinematics(m, d)
        base_p, base_r = d.xpos[base], d.xmat[base].reshape(3, 3)
        poses = fk(root, q)
        checked = 0
        for name, (p, r) in poses.items():
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, 'trunk' if name == 'base_link'
                                  else name)
            if b >= 0:
                wp, wr = d.xpos[b], d.xmat[b].reshape(3, 3)
            else:
                s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
                assert s >= 0, f'{name} is neither a body nor a site'
                wp, wr = d.site_xpos[s], d.site_xmat[s].reshape(3, 3)
            assert np.abs(base_r.T @ (wp - base_p) - p).max() < 1e-9, name
            assert np.abs(base_r.T @ wr - r).max() < 1e-9, name
            checked += 1
        assert checked == len(poses) >= 19


def test_meshes_exist_and_rpy_round_trips(sim_and_urdf) -> None:
    _, root = sim_and_urdf
    meshes = [e.get('filename') for e in root.iter('mesh')]
    assert len(meshes) == 13  # trunk, 4 x (hip, thigh, calf)
    for uri in meshes:
        parsed = urlparse(uri)
        assert parsed.scheme == 'file' and Path(unquote(parsed.path)).is_file(), uri
    assert len(list(root.iter('sphere'))) == 4  # the feet
    rng = np.random.default_rng(1)
    for quat in [*rng.normal(size=(20, 4)), [1, 0, 0, 0], [0, 0, 1, 0],
                 [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],
                 [np.cos(np.pi / 4), 0, -np.sin(np.pi / 4), 0]]:
        quat = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, quat)
        assert np.abs(rot_rpy(*rpy(quat)) - mat.reshape(3, 3)).max() < 1e-9, quat


def test_cli_writes_the_file_and_refuses_an_existing_one(tmp_path, capsys) -> None:
    out = tmp_path / 'go1.urdf'
    assert main(['--out', str(out)]) == 0
    assert ET.fromstring(out.read_text()).get('name') == 'go1'
    with pytest.raises(SystemExit) as exc:
        main(['--out', str(out)])
    assert exc.value.code == 2 and 'exists' in capsys.readouterr().err
