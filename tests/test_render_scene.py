"""cmpx.analysis.scene_pictures (experiments/render_scene.py): the README's scene
pictures are written and show something.

The MuJoCo render needs an OpenGL context (headless EGL here); where none can be made
the render tests skip with the reason, the matplotlib top view is tested regardless.
"""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported, as the script does

import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from cmpx.analysis import scene_pictures as rs  # noqa: E402
from cmpx.config import default_conf  # noqa: E402

# the pictures are rendered at full size (MuJoCo offscreen and matplotlib)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def gl():
    """Skip unless mujoco.Renderer can make an OpenGL context."""
    import mujoco

    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as exc:  # whatever the backend raises
        pytest.skip(f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {exc}")


def _rgb(path: Path) -> np.ndarray:
    img = mpimg.imread(path)  # floats in [0, 1]
    return img[..., :3]


def test_holes_top_png(tmp_path):
    path = rs.plot_holes_top(tmp_path / "sub" / "holes_top.png", size_in=(10.0, 5.4), dpi=120)
    assert path == tmp_path / "sub" / "holes_top.png" and path.is_file()
    img = mpimg.imread(path)
    assert img.shape[:2] == (648, 1200)
    rgb = img[..., :3]
    assert rgb.std() > 0.1, "blank picture"
    # The 13 holes are filled with saturated colours; a plot without them has none.
    saturation = rgb.max(-1) - rgb.min(-1)
    assert (saturation > 0.4).mean() > 0.005


def test_both_pictures_are_written(tmp_path, gl):
    scene, top = tmp_path / "scene.png", tmp_path / "holes_top.png"
    rs.render_scene(scene)  # as render_scene.py writes them
    assert rs.plot_holes_top(top) == top
    img = _rgb(scene)
    assert img.shape == (rs.HEIGHT, rs.WIDTH, 3) == (720, 960, 3)
    assert img.std() > 0.1, "blank render"
    assert 0.3 < img.mean() < 0.9, "render too dark or washed out"
    assert _rgb(top).std() > 0.1


def test_robot_is_in_the_render(gl):
    kw = dict(width=320, height=240, inset=False)
    with_robot = rs.render_scene(**kw)
    without = rs.render_scene(show_robot=False, **kw)
    assert with_robot.shape == (240, 320, 3) and with_robot.dtype == np.uint8
    changed = np.abs(with_robot.astype(int) - without.astype(int)).max(-1) > 25
    assert changed.mean() > 0.02, "hiding the robot changes (almost) nothing"
    # The links are orange (rgba 1, 0.45, 0): present with the robot, absent without.
    def orange(img):
        r, g, b = (img[..., i].astype(int) for i in range(3))
        return ((r > 180) & (b < 60) & (g < 0.75 * r)).mean()

    assert orange(with_robot) > 0.01
    assert orange(without) < 0.001


def test_all_13_holes_in_the_inset(gl):
    """Each hole's marker shows in the top-down inset where the hole's (x, y) projects."""
    w, h = 480, 360
    marked = rs.render_scene(width=w, height=h).astype(int)
    plain = rs.render_scene(width=w, height=h, markers=False).astype(int)
    iw, ih = int(w * rs.INSET_FRACTION), int(h * rs.INSET_FRACTION)
    m = max(4, w // 100)
    x0 = w - m - iw
    diff = np.abs(marked - plain).max(-1)[m:m + ih, x0:x0 + iw]
    # The inset looks straight down on lookat at the holes' height: pixels per metre.
    cam = rs.INSET_CAMERA
    scale = ih / (2 * cam.distance * np.tan(np.deg2rad(45.0 / 2)))  # fovy 45 deg
    for k, (x, y) in enumerate(default_conf().task.holes):
        u = int(round(iw / 2 + (x - cam.lookat[0]) * scale))
        v = int(round(ih / 2 - (y - cam.lookat[1]) * scale))
        assert diff[v - 1:v + 2, u - 1:u + 2].min() > 25, f"no marker at hole {k}"
    # Away from the holes (the inset's corners) the markers change nothing.
    assert diff[:10, :10].max() == 0 and diff[-10:, -10:].max() == 0
