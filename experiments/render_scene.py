"""The README's pictures of the peg-in-hole scene: ``docs/scene.png``, ``docs/holes_top.png``.

Writes two PNGs into ``--out`` (default ``docs/``) and prints their paths:

``scene.png``
    An offscreen MuJoCo render (``mujoco.Renderer``, headless EGL) of the LWR-4 at its
    start pose (keyframe :data:`cmpx.sim.START_KEY`, peg tip at
    ``task.start`` of the default config) above the table with all 13 hole blocks.  The compiled
    scene has ONE hole body, placed by ``body_pos``; for the picture the other 12 are
    visual-only copies of its geoms (contype = conaffinity = 0), each hole marked by a
    small sphere at its top centre, coloured by its index.  A top-down close-up of the
    holes (robot hidden, each hole labelled with its index) is inset in the top right.
``holes_top.png``
    A matplotlib top view (x, y in the robot base frame, m) of the 13 holes: the blocks'
    outlines and openings to scale, the index of each hole, the robot base at the
    origin and the start tip position.

Only the pictures use the extra bodies; the simulation model is untouched.
The pictures are drawn by :mod:`cmpx.analysis.scene_pictures`.

Usage::

    python experiments/render_scene.py [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

from cmpx.analysis.scene_pictures import plot_holes_top, render_scene  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs"), help="output folder")
    args = ap.parse_args(argv)
    scene = args.out / "scene.png"
    render_scene(scene)
    print(scene)
    print(plot_holes_top(args.out / "holes_top.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
