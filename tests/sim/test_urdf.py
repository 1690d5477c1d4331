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


def quat_mat(quat) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def stl_vertices(path: Path) -> np.ndarray:
    """The vertices of a binary STL file (80-byte header, count, 50 bytes a triangle)."""
    raw = path.read_bytes()
    n = int(np.frombuffer(raw, dtype='<u4', count=1, offset=80)[0])
    tri = np.dtype([('normal', '<f4', 3), ('v', '<f4', (3, 3)), ('attr', '<u2')])
    return np.frombuffer(raw, dtype=tri, count=n, offset=84)['v'].reshape(-1, 3)


def test_inertials_are_the_compiled_models(sim_and_urdf) -> None:
    sim, root = sim_and_urdf
    m = sim.model
    for link in root.iter('link'):
        inertial = link.find('inertial')
        name = 'trunk' if link.get('name') == 'base_link' else link.get('name')
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        if inertial is None:
            assert b < 0 or m.body_mass[b] == 0.0, name
            continue
        o, i = inertial.find('origin'), inertial.find('inertia')
        assert np.abs(floats(o.get('xyz')) - m.body_ipos[b]).max() < 1e-9, name
        tensor = np.array([[float(i.get(k)) for k in row] for row in
                           (('ixx', 'ixy', 'ixz'), ('ixy', 'iyy', 'iyz'), ('ixz', 'iyz', 'izz'))])
        r = rot_rpy(*floats(o.get('rpy')))
        want = quat_mat(m.body_iquat[b]) @ np.diag(m.body_inertia[b]) @ quat_mat(
            m.body_iquat[b]).T
        assert np.abs(r @ tensor @ r.T - want).max() < 1e-9 * max(1.0, want.max()), name
        assert float(inertial.find('mass').get('value')) == pytest.approx(m.body_mass[b])


def test_meshes_sit_where_mujoco_draws_them(sim_and_urdf) -> None:
    """Each STL file at its URDF visual origin covers the same box, in its link's frame, as
    MuJoCo's compiled (re-centred) mesh at its compiled geom pose."""
    from gaitnet_sim.robot import build_model
    from gaitnet_sim.terrain import Terrain, TerrainConfig

    _, root = sim_and_urdf
    m = build_model(Terrain(TerrainConfig(kind='flat')), 0.001, visual_meshes=True)
    placed = 0
    for link in root.iter('link'):
        name = 'trunk' if link.get('name') == 'base_link' else link.get('name')
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b
                 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
        visuals = [v for v in link.iter('visual') if v.find('geometry/mesh') is not None]
        assert len(geoms) == len(visuals), name
        for g, v in zip(geoms, visuals):
            uri = urlparse(v.find('geometry/mesh').get('filename'))
            assert uri.scheme == 'file'
            path = Path(unquote(uri.path))
            k = int(m.geom_dataid[g])
            mesh_file = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, k)
            assert path.stem == mesh_file, (name, path)  # the MJCF names meshes by file
            vert = m.mesh_vert[m.mesh_vertadr[k]:m.mesh_vertadr[k] + m.mesh_vertnum[k]]
            want = vert @ quat_mat(m.geom_quat[g]).T + m.geom_pos[g]
            o = v.find('origin')
            got = stl_vertices(path) * floats(v.find('geometry/mesh').get('scale'))
            got = got @ rot_rpy(*floats(o.get('rpy'))).T + floats(o.get('xyz'))
            assert np.abs(got.min(0) - want.min(0)).max() < 1e-6, (name, path)
            assert np.abs(got.max(0) - want.max(0)).max() < 1e-6, (name, path)
            placed += 1
    assert placed == 13  # trunk, 4 x (hip, thigh, calf)
    assert len(list(root.iter('sphere'))) == 4  # the feet


def test_rpy_round_trips() -> None:
    rng = np.random.default_rng(1)
    for quat in [*rng.normal(size=(20, 4)), [1, 0, 0, 0], [0, 0, 1, 0],
                 [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],
                 [np.cos(np.pi / 4), 0, -np.sin(np.pi / 4), 0]]:
        quat = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
        assert np.abs(rot_rpy(*rpy(quat)) - quat_mat(quat)).max() < 1e-9, quat


def test_cli_writes_the_file_and_refuses_an_existing_one(tmp_path, capsys) -> None:
    out = tmp_path / 'go1.urdf'
    assert main(['--out', str(out)]) == 0
    assert ET.fromstring(out.read_text()).get('name') == 'go1'
    with pytest.raises(SystemExit) as exc:
        main(['--out', str(out)])
    assert exc.value.code == 2 and 'exists' in capsys.readouterr().err
