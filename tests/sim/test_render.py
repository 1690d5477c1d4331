"""Offscreen rendering of a short trajectory to MP4 and GIF (MUJOCO_GL=egl from conftest)."""

from __future__ import annotations

from pathlib import Path

from gaitnet_sim.render import RenderConfig, frame_indices, render_frames, render_trajectory
from gaitnet_sim.sim import Go1Sim, SimConfig
from gaitnet_sim.terrain import TerrainConfig
import imageio.v2 as imageio
import numpy as np
import pytest


def falling_trajectory(sim: Go1Sim, seconds: float, every: int) -> list[np.ndarray]:
    out = []
    for t in range(int(seconds / sim.cfg.physics_dt)):
        sim.step()  # damping only: the robot sinks, so frames differ
        if t % every == 0:
            out.append(sim.data.qpos.copy())
    return out


def test_frame_indices_pick_the_video_rate() -> None:
    idx = frame_indices(n_samples=101, sample_dt=0.01, fps=10.0)  # 1 s of samples
    assert idx.tolist() == list(range(0, 101, 10))


@pytest.mark.parametrize('suffix', ['.mp4', '.gif'])
def test_render_short_trajectory(tmp_path: Path, suffix: str) -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='strip', void_density=0.3, seed=2)))
    qpos = falling_trajectory(sim, 0.6, every=10)
    cfg = RenderConfig(width=160, height=120, fps=10.0)
    path = render_trajectory(sim.terrain, qpos, 0.01, tmp_path / f'run{suffix}', cfg)
    frames = [np.asarray(f) for f in imageio.mimread(path)]
    assert len(frames) == 6
    assert frames[0].shape[:2] == (120, 160)
    assert frames[0].mean() > 20  # lit, not black


def test_frames_follow_the_robot() -> None:
    sim = Go1Sim(SimConfig(terrain=TerrainConfig(kind='flat')))
    qpos = falling_trajectory(sim, 0.4, every=200)
    frames = render_frames(sim.model, qpos, 0.2, RenderConfig(width=64, height=48, fps=5.0))
    assert len(frames) == 2 and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[1])
    with pytest.raises(ValueError, match='unsupported'):
        render_trajectory(sim.terrain, qpos, 0.2, 'run.avi')
