"""Drawing one execution offscreen with MuJoCo's renderer, to MP4 or GIF.

Each frame is the scene (:func:`cmpx.sim.scene.build_scene`, the hole block at
the execution's hole) with the arm at the joint positions of that instant,
linearly interpolated between the logged steps, seen by a free camera aimed
at the hole. Over it: the desired tip path p_d (green, whole) and the actual
tip path p up to that instant (red), as lines added to the frame's
``MjvScene``; and a caption (hole, epoch, e_p, time) drawn onto the image.

OpenGL: ``mujoco.Renderer`` needs a headless context, which :mod:`cmpx.render`
chooses on import (``MUJOCO_GL``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

#: Colours of the traces (RGBA): the desired path p_d and the actual tip path p.
DESIRED_RGBA = (0.1, 0.75, 0.2, 0.9)
ACTUAL_RGBA = (0.9, 0.1, 0.1, 1.0)
#: Width of the traces' lines [px].
TRACE_WIDTH = 3.0


@dataclass(frozen=True)
class Camera:
    """A free camera: look-at point [m], distance [m], azimuth and elevation [deg]."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def mjv(self) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
        return cam


def frame_times(t: np.ndarray, fps: float) -> np.ndarray:
    """The instants of the video's frames: 0, 1/fps, ... up to the execution's end.

    Parameters
    ----------
    t : numpy.ndarray, shape (K,)
        The logged steps' times [s], increasing.
    fps : float
        Frames per second.

    Returns
    -------
    numpy.ndarray, shape (floor((t[-1] - t[0]) * fps) + 1,)
        [s].
    """
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return t[0] + np.arange(n) / fps


def interpolate(t: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``values`` (K, D) at the times ``at`` (F,), linear per column; (F, D)."""
    return np.stack([np.interp(at, t, values[:, d]) for d in range(values.shape[1])], axis=1)


def _add_segments(scene: mujoco.MjvScene, points: np.ndarray, rgba: Sequence[float]) -> None:
    """Lines between consecutive ``points`` (n, 3), as many as the scene has room for.

    Lines, not capsules: a capsule is hundreds of triangles, and a few hundred of
    them triple a software renderer's time per frame."""
    rgba = np.asarray(rgba, dtype=np.float32)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom or np.allclose(a, b):
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            np.zeros(9), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, TRACE_WIDTH, a, b)
        scene.ngeom += 1


def prepare_spec(spec: mujoco.MjSpec, width: int, height: int) -> mujoco.MjSpec:
    """The scene's spec made ready for video: offscreen buffer, light, sky.

    Shadows and multisampling off: with a software OpenGL (Mesa's llvmpipe, what
    a headless machine without a GPU has) they cost ~90 % of a frame's time.

    Parameters
    ----------
    spec : mujoco.MjSpec
        :func:`cmpx.sim.scene.build_scene`'s; changed in place.
    width, height : int
        The frame [px].

    Returns
    -------
    mujoco.MjSpec
        ``spec``.
    """
    g = spec.visual.global_
    g.offwidth, g.offheight = max(g.offwidth, width), max(g.offheight, height)
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.worldbody.add_light(name="fill", pos=[1.5, -1.0, 1.5], dir=[-1.0, 0.6, -0.8],
                             diffuse=[0.4, 0.4, 0.4])
    for light in spec.worldbody.lights:
        light.castshadow = False
    # The links' capsules meet in end caps of one radius, which z-fight at the
    # joints; every other link 1 % thinner hides it (the picture only).
    for k in (2, 4, 6):
        geom = spec.geom(f"lwr_link{k}_geom")
        if geom is not None:
            geom.size = [0.99 * geom.size[0], *geom.size[1:]]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.85, 0.9, 0.97],
                     rgb2=[0.45, 0.55, 0.7], width=256, height=256)
    return spec


def render_frames(model: mujoco.MjModel, qpos_index: np.ndarray, q: np.ndarray,
                  desired: np.ndarray, actual: np.ndarray, camera: Camera, width: int,
                  height: int, captions: Sequence[str]) -> list[np.ndarray]:
    """Render the execution frame by frame.

    Parameters
    ----------
    model : mujoco.MjModel
        The scene with the hole at the execution's hole; its offscreen buffer
        at least ``width`` x ``height``.
    qpos_index : numpy.ndarray, shape (7,)
        The arm's qpos addresses.
    q : numpy.ndarray, shape (F, 7)
        The arm's joint positions at each frame [rad].
    desired : numpy.ndarray, shape (P, 3)
        The desired tip path p_d [m], drawn whole.
    actual : numpy.ndarray, shape (F, 3)
        The actual tip position at each frame [m], drawn up to the frame.
    camera : Camera
    width, height : int
        Pixels.
    captions : sequence of str, length F
        The text drawn onto each frame (lines split at newlines).

    Returns
    -------
    list of numpy.ndarray, each (height, width, 3) uint8
    """
    from PIL import Image, ImageDraw, ImageFont

    data = mujoco.MjData(model)
    font = ImageFont.load_default(size=max(12, height // 28))
    frames = []
    renderer = mujoco.Renderer(model, height=height, width=width)
    try:
        cam = camera.mjv()
        for f in range(len(q)):
            data.qpos[qpos_index] = q[f]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera=cam)
            _add_segments(renderer.scene, desired, DESIRED_RGBA)
            _add_segments(renderer.scene, actual[:f + 1], ACTUAL_RGBA)
            image = Image.fromarray(renderer.render())
            draw = ImageDraw.Draw(image)
            pad = max(4, height // 60)
            box = draw.multiline_textbbox((pad, pad), captions[f], font=font)
            draw.rectangle((box[0] - pad // 2, box[1] - pad // 2, box[2] + pad // 2,
                            box[3] + pad // 2), fill=(255, 255, 255))
            draw.multiline_text((pad, pad), captions[f], fill=(0, 0, 0), font=font)
            frames.append(np.asarray(image))
    finally:
        renderer.close()
    return frames


def write_video(path: Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write ``frames`` as ``path`` (``.mp4``: H.264 by imageio-ffmpeg; ``.gif``: pillow).

    Written beside under a temporary name and moved into place, so a half-written
    video is never left under the final name.

    Parameters
    ----------
    path : Path
        ``*.mp4`` or ``*.gif``.
    frames : sequence of numpy.ndarray, (H, W, 3) uint8
    fps : float

    Returns
    -------
    Path
        ``path``.
    """
    import imageio.v2 as iio2
    import imageio.v3 as iio

    path = Path(path)
    partial = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        if path.suffix == ".mp4":
            # yuv420p: what players and browsers decode; sizes a multiple of 16.
            with iio2.get_writer(partial, format="FFMPEG", fps=fps, codec="libx264",
                                 pixelformat="yuv420p", macro_block_size=16,
                                 ffmpeg_log_level="error") as writer:
                for frame in frames:
                    writer.append_data(frame)
        elif path.suffix == ".gif":
            iio.imwrite(partial, np.stack(frames), extension=".gif", duration=1000.0 / fps,
                        loop=0)
        else:
            raise ValueError(f"unknown video format {path.suffix!r}")
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path
