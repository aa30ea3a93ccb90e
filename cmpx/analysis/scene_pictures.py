"""The README's pictures of the scene: ``scene.png``, ``holes_top.png``.

An offscreen MuJoCo render of the peg-in-hole scene with its 13 holes, and a
matplotlib top view of the holes.

The compiled scene has ONE hole body, placed by ``body_pos``; for the render the
other 12 are visual-only copies of its geoms (contype = conaffinity = 0), each
hole marked by a small sphere at its top centre, coloured by its index, with a
top-down close-up of the holes inset. Only the pictures use the extra bodies;
the simulation model is untouched. The offscreen render needs an OpenGL
context: set ``MUJOCO_GL`` (e.g. ``egl``) before mujoco is first imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from cmpx.config import CmpxConf, default_conf  # noqa: E402
from cmpx.output.atomic import atomic_open  # noqa: E402
from cmpx.sim import HOLE_BODY, START_KEY, build_scene  # noqa: E402
from cmpx.sim.scene import block_half_widths, layout_centre, table_z  # noqa: E402

#: Image size of ``scene.png`` [px].
WIDTH, HEIGHT = 960, 720
#: Root body of the robot (the arm and the tool hang below it).
ARM_ROOT_BODY = "lwr_base"
#: Site group of the hole markers (the scene's own sites, group 0, stay hidden).
MARKER_SITE_GROUP = 4
#: Geom group the robot's geoms are moved to for rendering, so a view can switch them off.
HIDDEN_GEOM_GROUP = 5


@dataclass(frozen=True)
class CameraParams:
    """A free camera (``mjCAMERA_FREE``): look-at point [m], distance [m], angles [deg]."""

    lookat: tuple[float, float, float] = (0.40, 0.0, 0.40)
    distance: float = 1.35
    azimuth: float = 150.0
    elevation: float = -38.0


#: The overview: the arm from the front left, all 13 holes in front of it.
SCENE_CAMERA = CameraParams()
#: The inset: straight down on the holes' centre (azimuth 90: x right, y up in the image).
INSET_CAMERA = CameraParams(lookat=(0.55, 0.0, 0.22), distance=0.42, azimuth=90.0,
                            elevation=-89.9)
#: Inset size as a fraction of the picture's width and height.
INSET_FRACTION = 0.36


def hole_colours(n: int) -> np.ndarray:
    """One RGBA per hole index (n, 4), shared by both pictures."""
    return np.asarray(plt.get_cmap("viridis")(np.linspace(0.0, 0.9, n)))


def build_picture_spec(holes=None, conf: CmpxConf | None = None,
                       markers: bool = True) -> mujoco.MjSpec:
    """The scene's spec at its start keyframe, plus visual copies of the hole block.

    The compiled hole body stays at the layout's centre; every hole of ``holes``
    (n, 2) [m; default ``conf.task.holes``] at another position gets a static body with
    copies of the hole block's geoms that collide with nothing.  With ``markers`` each
    hole gets a sphere site at its top centre named by its index (shown in site group
    MARKER_SITE_GROUP). ``conf`` defaults to the default config.
    """
    conf = default_conf() if conf is None else conf
    holes = conf.task.holes if holes is None else holes
    spec = build_scene(conf.robot, conf.task)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, WIDTH)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, HEIGHT)
    # A little more light than the defaults, so the picture is not dim.
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.worldbody.add_light(name="fill", pos=[1.5, -1.0, 1.5], dir=[-1.0, 0.6, -0.8],
                             diffuse=[0.4, 0.4, 0.4], castshadow=False)
    # No shadows: the overlapping, coplanar tops of the hole blocks show shadow acne.
    for light in spec.worldbody.lights:
        light.castshadow = False
    # A light grey-blue gradient sky instead of black.
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.85, 0.9, 0.97],
                     rgb2=[0.45, 0.55, 0.7], width=256, height=256)

    # The links' capsules meet in end caps of equal radius, which z-fight at the joints;
    # every other link 1 % thinner hides it (the picture's spec only).
    for k in (2, 4, 6):
        g = spec.geom(f"lwr_link{k}_geom")
        g.size = [0.99 * g.size[0], *g.size[1:]]

    hole = spec.body(HOLE_BODY)
    table = table_z(conf.task)
    top = conf.task.hole_depth
    compiled_xy = np.asarray(layout_centre(conf.task), float)
    colours = hole_colours(len(holes))
    for k, xy in enumerate(np.asarray(holes, float)):
        if np.allclose(xy, compiled_xy):
            body = hole
        else:
            body = spec.worldbody.add_body(name=f"hole_copy{k}", pos=[xy[0], xy[1], table])
            for g in hole.geoms:
                body.add_geom(name=f"{g.name}_copy{k}", type=g.type, size=g.size, pos=g.pos,
                              quat=g.quat, meshname=g.meshname, rgba=g.rgba, density=0.0,
                              contype=0, conaffinity=0)
        if markers:
            body.add_site(name=str(k), type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[0, 0, top],
                          size=[0.007, 0, 0], rgba=colours[k], group=MARKER_SITE_GROUP)
    return spec


def robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the geoms of the arm and the tool (bodies rooted at ARM_ROOT_BODY)."""
    root = model.body(ARM_ROOT_BODY).id
    return np.flatnonzero(model.body_rootid[model.geom_bodyid] == root)


def _free_camera(c: CameraParams) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = c.lookat
    cam.distance = c.distance
    cam.azimuth = c.azimuth
    cam.elevation = c.elevation
    return cam


def _render(model: mujoco.MjModel, data: mujoco.MjData, camera: CameraParams, width: int,
            height: int, *, show_robot: bool, labels: bool,
            font_scale: mujoco.mjtFontScale) -> np.ndarray:
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0
    opt.sitegroup[MARKER_SITE_GROUP] = 1
    opt.geomgroup[HIDDEN_GEOM_GROUP] = show_robot
    if labels:
        opt.label = mujoco.mjtLabel.mjLABEL_SITE
    renderer = mujoco.Renderer(model, height=height, width=width, font_scale=font_scale)
    try:
        renderer.update_scene(data, camera=_free_camera(camera), scene_option=opt)
        return renderer.render().copy()
    finally:
        renderer.close()


def render_scene(path: Path | None = None, *, width: int = WIDTH, height: int = HEIGHT,
                 camera: CameraParams = SCENE_CAMERA, show_robot: bool = True,
                 inset: bool = True, markers: bool = True, holes=None,
                 conf: CmpxConf | None = None) -> np.ndarray:
    """Render the scene at the start pose, (height, width, 3) uint8; write it to ``path``.

    The main view is from ``camera``; with ``inset`` a top-down close-up of the holes
    (:data:`INSET_CAMERA`, robot hidden, x to the right and y up as in holes_top.png,
    each hole labelled with its index) is pasted into the top right corner.
    ``show_robot=False`` hides the arm and the tool in the main view, ``markers=False``
    the holes' marker spheres and labels (both for comparisons).
    Raises whatever ``mujoco.Renderer`` raises when no OpenGL context can be made (e.g.
    no EGL). ``conf`` defaults to the default config.
    """
    conf = default_conf() if conf is None else conf
    spec = build_picture_spec(holes, conf, markers=markers)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, width)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, height)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(START_KEY).id)
    mujoco.mj_forward(model, data)
    # Robot geoms into a group of their own, so a view can switch them off.
    model.geom_group[robot_geoms(model)] = HIDDEN_GEOM_GROUP

    image = _render(model, data, camera, width, height, show_robot=show_robot, labels=False,
                    font_scale=mujoco.mjtFontScale.mjFONTSCALE_150)
    if inset:
        iw, ih = int(width * INSET_FRACTION), int(height * INSET_FRACTION)
        # Seen from above, the top light and the headlight both hit the faces head-on:
        # a dimmer headlight keeps them from washing out.
        model.vis.headlight.ambient[:] = 0.1
        model.vis.headlight.diffuse[:] = 0.15
        small = _render(model, data, INSET_CAMERA, iw, ih, show_robot=False, labels=True,
                        font_scale=mujoco.mjtFontScale.mjFONTSCALE_150)
        m, b = max(4, width // 100), 3  # margin and border [px]
        x0 = width - m - iw
        image[m - b:m + ih + b, x0 - b:x0 + iw + b] = 40
        image[m:m + ih, x0:x0 + iw] = small
    if path is not None:
        _save_with_captions(Path(path), image, inset, conf.task.start)
    return image


def _save_with_captions(path: Path, image: np.ndarray, inset: bool, start) -> None:
    """Write ``image`` pixel for pixel, with the captions drawn on it by matplotlib
    (``start``: the peg tip's start position [m], in the caption)."""
    height, width = image.shape[:2]
    dpi = 100
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.figimage(image, 0, 0)
    box = dict(boxstyle="round,pad=0.25", facecolor="white", alpha=0.8, edgecolor="none")
    fig.text(0.012, 0.985, "KUKA LWR-4 at the start pose (peg tip at "
             f"{start[0]:.2f}, {start[1]:.2f}, {start[2]:.2f} m)\n"
             "and the 13 hole positions (one compiled hole body; 12 visual copies)",
             ha="left", va="top", fontsize=10, bbox=box)
    if inset:
        m = max(4, width // 100)
        ih = int(height * INSET_FRACTION)
        fig.text(1 - (m + 6) / width, 1 - (m + ih - 6) / height,
                 "top view, robot hidden: x right, y up", ha="right", va="bottom",
                 fontsize=8, bbox=box)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi)
    plt.close(fig)


def plot_holes_top(path: Path, holes=None, conf: CmpxConf | None = None,
                   size_in: tuple[float, float] = (10.0, 5.4), dpi: int = 120) -> Path:
    """Top view of the holes (x, y in the base frame, m) to ``path``; returns the path.
    ``conf`` defaults to the default config."""
    conf = default_conf() if conf is None else conf
    holes = np.asarray(conf.task.holes if holes is None else holes, float)
    block, opening = block_half_widths(conf.task)
    start = conf.task.start
    colours = hole_colours(len(holes))

    fig, ax = plt.subplots(figsize=size_in, dpi=dpi)
    for k, (x, y) in enumerate(holes):
        ax.add_patch(plt.Rectangle((x - block, y - block), 2 * block, 2 * block,
                                   facecolor=(0.2, 0.4, 0.8, 0.12), edgecolor=(0.2, 0.4, 0.8),
                                   lw=0.8))
        ax.add_patch(plt.Rectangle((x - opening, y - opening), 2 * opening, 2 * opening,
                                   facecolor=colours[k], edgecolor="k", lw=0.6))
        ax.annotate(str(k), (x, y), xytext=(0, 8), textcoords="offset points",
                    ha="center", va="bottom", fontsize=9, fontweight="bold")
    base_r = build_scene(conf.robot, conf.task, start_keyframe=False).geom(
        f"{ARM_ROOT_BODY}_geom").size[0]
    ax.add_patch(plt.Circle((0.0, 0.0), base_r, facecolor="0.55", edgecolor="k", lw=0.8,
                            label=f"robot base at the origin (r = {base_r * 100:.0f} cm)"))
    ax.plot(0.0, 0.0, marker="+", ms=10, color="k", ls="none")
    ax.plot(start[0], start[1], marker="x", ms=10, mew=2.5, color="tab:red",
            ls="none", label=f"start tip ({start[0]:.2f}, {start[1]:.2f}, {start[2]:.2f}) m")
    ax.add_patch(plt.Rectangle((0, 0), 0, 0, facecolor=(0.2, 0.4, 0.8, 0.12),
                               edgecolor=(0.2, 0.4, 0.8), lw=0.8,
                               label=f"hole block, {2 * block * 100:.1f} cm square (they overlap)"))
    ax.add_patch(plt.Rectangle((0, 0), 0, 0, facecolor="0.6", edgecolor="k", lw=0.6,
                               label=f"hole, {2 * opening * 1000:.0f} mm square, index above "
                                     "(colours as in scene.png)"))
    ax.set_aspect("equal")
    ax.set_xlim(-0.08, 0.75)
    ax.set_ylim(-0.19, 0.19)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_xlabel("x [m] (robot base frame)")
    ax.set_ylabel("y [m]")
    ax.set_title(f"The {len(holes)} hole positions, top view\n(5 cm grid, |i| + |j| <= 2, "
                 "centred at (0.55, 0) m)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path
