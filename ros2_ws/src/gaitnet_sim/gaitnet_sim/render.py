"""Offscreen rendering of a recorded trajectory to MP4 or GIF (mujoco.Renderer + imageio).

Headless: set MUJOCO_GL=egl (or osmesa) in the environment before mujoco is first imported.
EGL needs the Debian packages libegl1 and libegl-mesa0 (plus libgl1); OSMesa needs libosmesa6.
The camera tracks the trunk from behind and to the left of the robot's start heading.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gaitnet_common.constants import BASE_BODY
import imageio.v2 as imageio
import mujoco
import numpy as np

from gaitnet_sim.robot import build_model
from gaitnet_sim.terrain import Terrain

COLLISION_GEOM_GROUP = 3  # the Go1 MJCF's collision geoms (visual meshes are group 2)


@dataclass
class RenderConfig:
    """Video size and tracking-camera placement."""

    width: int = 320
    """Frame width, px."""
    height: int = 240
    """Frame height, px."""
    fps: float = 15.0
    """Frames per second of the video (frames are picked from the trajectory at this rate)."""
    distance: float = 1.6
    """Camera distance from the trunk, m."""
    azimuth: float = 135.0
    """Camera azimuth, deg (MuJoCo: 0 looks along +x, 90 along +y; 135 looks forward-left
    at the robot from behind its right side)."""
    elevation: float = -25.0
    """Camera elevation, deg (negative looks down)."""
    shadows: bool = False
    """Shadow maps; off by default: with software GL (llvmpipe) they cost ~10x per frame."""
    multisamples: int = 0
    """Anti-aliasing samples of the offscreen buffer (0 = off, the cheap choice)."""

    def validate(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ValueError(f'video size {self.width}x{self.height} is below 16x16 px')
        if not self.fps > 0.0:
            raise ValueError(f'fps = {self.fps} must be > 0')


def frame_indices(n_samples: int, sample_dt: float, fps: float) -> np.ndarray:
    """Indices of the trajectory samples (every `sample_dt` s) nearest to each video frame."""
    duration = (n_samples - 1) * sample_dt
    times = np.arange(0.0, duration + 1e-9, 1.0 / fps)
    return np.minimum(np.round(times / sample_dt).astype(int), n_samples - 1)


def render_frames(model: mujoco.MjModel, qpos: Sequence[np.ndarray], sample_dt: float,
                  cfg: RenderConfig | None = None) -> list[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of `qpos` samples taken every `sample_dt` s."""
    cfg = cfg if cfg is not None else RenderConfig()
    cfg.validate()
    if len(qpos) == 0:
        raise ValueError('no qpos samples to render')
    # Visual settings only: they do not change the physics of `model`.
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, cfg.width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, cfg.height)
    model.vis.quality.offsamples = cfg.multisamples
    if not cfg.shadows:
        model.vis.quality.shadowsize = 0
    model.vis.headlight.ambient[:] = (0.4, 0.4, 0.4)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = model.body(BASE_BODY).id
    camera.distance = cfg.distance
    camera.azimuth = cfg.azimuth
    camera.elevation = cfg.elevation
    option = mujoco.MjvOption()
    if model.nmesh == 0:  # a model built without visual meshes: draw the collision geoms
        option.geomgroup[COLLISION_GEOM_GROUP] = 1
    frames = []
    renderer = mujoco.Renderer(model, cfg.height, cfg.width)
    try:
        for i in frame_indices(len(qpos), sample_dt, cfg.fps):
            data.qpos[:] = qpos[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera, scene_option=option)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


VIDEO_SUFFIXES: tuple[str, ...] = ('.mp4', '.gif')


def _video_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f'unsupported video format {suffix!r}: use .mp4 or .gif')
    return suffix


def write_video(path: Path | str, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write frames to .mp4 (H.264 via imageio-ffmpeg) or .gif, by the file suffix."""
    path = Path(path)
    if _video_suffix(path) == '.gif':
        imageio.mimsave(path, list(frames), duration=1000.0 / fps, loop=0)
    else:
        with imageio.get_writer(path, fps=fps, codec='libx264', quality=6,
                                macro_block_size=8) as writer:
            for frame in frames:
                writer.append_data(frame)
    return path


def render_trajectory(terrain: Terrain, qpos: Sequence[np.ndarray], sample_dt: float,
                      path: Path | str, cfg: RenderConfig | None = None) -> Path:
    """Render a recorded trajectory (qpos every `sample_dt` s) on `terrain` to a video file."""
    cfg = cfg if cfg is not None else RenderConfig()
    _video_suffix(Path(path))  # fail before the slow part
    model = build_model(terrain, physics_dt=sample_dt, visual_meshes=True)
    return write_video(path, render_frames(model, qpos, sample_dt, cfg), cfg.fps)
