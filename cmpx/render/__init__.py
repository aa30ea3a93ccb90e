"""``cmpx render``: one execution of a run drawn offscreen by MuJoCo, to MP4 or GIF.

:mod:`cmpx.render.source` finds the execution (the run's MCAP log, or a new
simulation), :mod:`cmpx.render.video` draws and writes it.

OpenGL. ``mujoco.Renderer`` needs a headless context; ``MUJOCO_GL`` decides
which (``egl`` or ``osmesa``). Where it is not set, importing this package
sets it: EGL if its library is found, else OSMesa if that is, else EGL (whose
error then says what is missing). MuJoCo reads it when it is first imported,
so this must happen before that.
"""

from __future__ import annotations

import ctypes.util
import os


def headless_backend() -> str:
    """The ``MUJOCO_GL`` to use where none is set.

    Returns
    -------
    str
        ``"egl"`` if libEGL is found, else ``"osmesa"`` if libOSMesa is, else
        ``"egl"``.
    """
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "egl"


# An empty MUJOCO_GL counts as unset: MuJoCo would find no GL context with it.
if not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = headless_backend()
