"""gaitnet_sim.frames: the frame tree composes back to MuJoCo's world poses of every body."""

from __future__ import annotations

from gaitnet_common.constants import LEG_NAMES
from gaitnet_sim.frames import FrameTree, quat_mul, quat_rotate
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import mujoco
import numpy as np


def world_poses(transforms) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Compose parent -> child transforms from the root 'odom' down (tf's lookup)."""
    poses = {'odom': (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))}
    pending = list(transforms)
    while pending:
        ready = [t for t in pending if t.parent in poses]
        assert ready, f'frames without a path to odom: {[t.child for t in pending]}'
        for t in ready:
            p, q = poses[t.parent]
            assert t.child not in poses, f'{t.child} has two parents'
            poses[t.child] = (p + quat_rotate(q, t.translation), quat_mul(q, t.rotation))
            pending.remove(t)
    return poses


def same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    return min(np.abs(a - b).max(), np.abs(a + b).max())


def moved_sim() -> Go1Sim:
    sim = Go1Sim(SimConfig())
    for _ in range(300):  # fall under joint damping: every joint and the base move
        sim.step()
    return sim


def test_tree_reproduces_every_body_pose_and_the_foot_sensors() -> None:
    sim = moved_sim()
    tree = FrameTree(sim)
    dynamic, static = tree.dynamic(), tree.static()
    assert (dynamic[0].parent, dynamic[0].child) == ('odom', 'base_link')
    poses = world_poses(dynamic + static)
    assert set(poses) == set(tree.frames())
    m, d = sim.model, sim.data
    for leg in LEG_NAMES:
        for link in ('hip', 'thigh', 'calf', 'foot'):
            name = f'{leg}_{link}'
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            pos, quat = poses[name]
            assert np.abs(pos - d.xpos[b]).max() < 1e-12, name
            assert same_rotation(quat, d.xquat[b]) < 1e-12, name
    state = sim.state()
    assert np.abs(poses['base_link'][0] - state.base_pos).max() < 1e-12
    assert same_rotation(poses['base_link'][1], state.base_quat) < 1e-9
    # base_link -> foot equals the foot position sensors (sites at the foot origins)
    base_p, base_q = poses['base_link']
    for i, leg in enumerate(LEG_NAMES):
        in_base = quat_rotate(base_q * np.array([1, -1, -1, -1]),
                              poses[f'{leg}_foot'][0] - base_p)
        assert np.abs(in_base - state.foot_pos_base[i]).max() < 1e-9, leg
    assert {t.child for t in static} >= {'imu', 'head', 'FL_foot', 'RR_foot'}
    assert all(t.child not in {s.child for s in static} for t in dynamic)


def test_tree_follows_a_model_rebuild_on_reset() -> None:
    sim = moved_sim()
    tree = FrameTree(sim)
    before = tree.frames()
    sim.reset(terrain=TerrainConfig(kind='strip', void_density=0.2, seed=3))
    sim.step()
    assert sim.builds == 2 and tree.frames() == before
    poses = world_poses(tree.dynamic() + tree.static())
    b = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, 'RL_calf')
    assert np.abs(poses['RL_calf'][0] - sim.data.xpos[b]).max() < 1e-12


def test_encoded_tf_equals_the_serialised_message() -> None:
    """encode_tf (the sim's /tf bytes) reads back as tf_message's message and has the length
    of rclpy's serialisation (only the padding bytes may differ: rclpy leaves them unset),
    for the sim's own transforms and random frame names of every length mod 8."""
    from gaitnet_sim.frames import Transform
    from gaitnet_sim.tf_io import encode_tf, tf_message
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    sim = moved_sim()
    rng = np.random.default_rng(3)
    cases = [(FrameTree(sim).dynamic(), sim.time), ([], 0.0)]
    for n in range(1, 9):
        trs = [Transform('p' * int(rng.integers(0, 9)), 'c' * k, rng.normal(size=3),
                         rng.normal(size=4)) for k in range(n)]
        cases.append((trs, float(rng.uniform(0, 1e4))))
    for trs, t in cases:
        data, msg = encode_tf(trs, t), tf_message(trs, t)
        assert len(data) == len(serialize_message(msg)), (len(trs), t)
        assert deserialize_message(data, TFMessage) == msg, (len(trs), t)
