"""The hole block: its walls and their chamfers, and where a model or a batch places it.

The peg-in-hole task's bodies (:data:`cmpx.tasks.peg_in_hole.TASK`'s
:class:`~cmpx.task_model.TaskScene`: :func:`add_hole`, :func:`table_z`,
:func:`hole_body_positions` and the :data:`HOLE_TOP_SITE` the loop measures the
depth below); the functions read the peg-in-hole's own keys of the ``task``
section.

The block is ONE static body (:data:`HOLE_BODY`, a child of the world without
joints) whose ``body_pos`` places it, so one compiled model serves every hole
position: a single model moves it with :func:`set_hole`, a
``mujoco.batch.Batch`` gives each simulation its own row of ``body_pos``
(:func:`hole_body_positions`).  The body's frame sits at the hole's centre on
the table surface, so its z is :func:`table_z` and the hole's top is at
``task.hole_top_z``.

Each of the four walls is one convex mesh, :func:`wall_section` extruded over
the block's whole width (:func:`add_hole` says why not boxes; a mesh is its
convex hull, so the block cannot be one mesh).

Frames and units: the world frame is the robot base frame (z up), lengths in m.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV, COLLIDE_TOOL
from cmpx.sim.tool import PEG_TIP_SITE

if TYPE_CHECKING:
    from cmpx.config import TaskConf

#: Names in the compiled scene.
HOLE_BODY = "hole"
HOLE_TOP_SITE = "hole_top"

#: Wall thickness of the hole block around the hole [m].
HOLE_WALL = 0.03

#: The four walls: their names, and the axis and sign of their normal in the hole's frame.
WALLS = (("px", 0, 1.0), ("nx", 0, -1.0), ("py", 1, 1.0), ("ny", 1, -1.0))


def table_z(task: TaskConf) -> float:
    """The height of the table surface: the holes' tops less the hole's depth (the
    block stands on the table).

    Parameters
    ----------
    task : TaskConf
        ``hole_top_z`` and ``hole_depth`` [m].

    Returns
    -------
    float
        [m], base frame.
    """
    return task.hole_top_z - task.hole_depth


def layout_centre(task: TaskConf) -> tuple[float, float]:
    """The middle of the holes' bounding box, where the compiled model places the hole
    block until a simulation moves it to its own hole.

    Parameters
    ----------
    task : TaskConf
        ``holes`` (H, 2) [m].

    Returns
    -------
    (float, float)
        (x, y) [m]; for the default diamond, exactly its centre hole.
    """
    holes = np.asarray(task.holes, dtype=float)
    lo, hi = holes.min(axis=0), holes.max(axis=0)
    return float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)


def block_half_widths(task: TaskConf) -> tuple[float, float]:
    """Half-widths of the hole block and of its opening [m].

    Parameters
    ----------
    task : TaskConf
        ``peg_size`` and ``clearance`` [m].

    Returns
    -------
    (float, float)
        The block's half-width (opening plus :data:`HOLE_WALL`) and the opening's
        (half the peg plus the clearance).
    """
    a = task.peg_size / 2 + task.clearance
    return a + HOLE_WALL, a


def wall_section(task: TaskConf) -> np.ndarray:
    """The cross-section of one wall of the hole block, with its chamfer.

    In the wall's own coordinates: u, the distance from the hole's axis along
    the wall's normal, and z, the height above the table. A convex polygon,
    counter-clockwise: the wall's foot at the opening, its outer foot and top,
    then the top edge of the chamfer and its foot on the opening's face.
    Without a chamfer (``task.chamfer`` 0) the wall is a rectangle.

    Parameters
    ----------
    task : TaskConf
        ``peg_size``, ``clearance``, ``chamfer`` and ``hole_depth`` [m].

    Returns
    -------
    ndarray, shape (5, 2) or (4, 2)
        (u, z) [m].
    """
    b, a = block_half_widths(task)
    c, D = task.chamfer, task.hole_depth
    if c > 0:
        return np.array([(a, 0.0), (b, 0.0), (b, D), (a + c, D), (a, D - c)])
    return np.array([(a, 0.0), (b, 0.0), (b, D), (a, D)])


def add_hole(spec: mujoco.MjSpec, task: TaskConf, xy) -> None:
    """The hole block at ``xy`` on the table: four walls and the hole's top site.

    Each wall is ONE convex mesh: :func:`wall_section` extruded over the
    block's whole width, so that the chamfer and the opening's face meet in
    an edge of the same geom.  Built of boxes (a wall box below a chamfer prism),
    that edge was a seam where the wall box's top face, inside the solid block, met
    a peg whose corner came down the chamfer: MuJoCo's box-box collision then took
    that face as the contact normal and held the peg up on a ledge the block does
    not have.  The walls overlap in the block's corners; their union is the block
    (where two chamfers meet, the higher surface is the block's).

    Parameters
    ----------
    spec : mujoco.MjSpec
        Changed in place.
    task : TaskConf
        The hole's geometry (:func:`wall_section`) and the table's height
        (:func:`table_z`).
    xy : (2,) array_like
        The hole's centre (x, y) [m].
    """
    body = spec.worldbody.add_body(name=HOLE_BODY, pos=[xy[0], xy[1], table_z(task)])
    b, _ = block_half_widths(task)
    section = wall_section(task)
    for side, axis, sgn in WALLS:
        verts = np.zeros((2, len(section), 3))
        verts[:, :, axis] = sgn * section[:, 0]
        verts[:, :, 1 - axis] = np.array([-b, b])[:, None]
        verts[:, :, 2] = section[:, 1]
        mesh = f"hole_{side}_wall"
        spec.add_mesh(name=mesh, uservert=verts.ravel().tolist())
        # density 0: the block is static, a mass would only confuse sums of body_mass.
        body.add_geom(name=mesh, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh,
                      rgba=[0.2, 0.4, 0.8, 1], density=0.0, contype=COLLIDE_ENV,
                      conaffinity=COLLIDE_ARM | COLLIDE_TOOL)
    body.add_site(name=HOLE_TOP_SITE, pos=[0, 0, task.hole_depth], size=[0.003, 0, 0],
                  rgba=[0, 1, 0, 1])


# --- placement in a compiled model ----------------------------------------------------


def hole_body_id(model: mujoco.MjModel) -> int:
    """The id of the hole block's body.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.

    Returns
    -------
    int
        Its row in ``body_pos``.
    """
    return model.body(HOLE_BODY).id


def hole_body_pos(model: mujoco.MjModel, hole_xy) -> np.ndarray:
    """The ``body_pos`` row that puts the hole's centre at ``hole_xy``.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    hole_xy : (2,) array_like
        The hole's centre (x, y) [m].

    Returns
    -------
    ndarray, shape (3,)
        [m]; z is the compiled table height, so the hole stays on the table.
    """
    z = model.body_pos[hole_body_id(model), 2]
    return np.array([hole_xy[0], hole_xy[1], z], dtype=float)


def hole_body_positions(model: mujoco.MjModel, holes) -> np.ndarray:
    """The ``body_pos`` rows for ``batch.expand("body_pos")``.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    holes : (n, 2) array_like
        Hole centres (x, y) [m], e.g. ``task.holes``.

    Returns
    -------
    ndarray, shape (n, 3)
        [m], as :func:`hole_body_pos`.
    """
    holes = np.atleast_2d(np.asarray(holes, float))
    return np.stack([hole_body_pos(model, xy) for xy in holes])


def set_hole(model: mujoco.MjModel, hole_xy) -> None:
    """Move the hole of a single model (run ``mj_forward`` afterwards).

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene; changed in place.
    hole_xy : (2,) array_like
        The hole's centre (x, y) [m].
    """
    model.body_pos[hole_body_id(model)] = hole_body_pos(model, hole_xy)


def hole_top_pos(model: mujoco.MjModel, hole_xy) -> np.ndarray:
    """The hole's top centre when the hole is at ``hole_xy``.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    hole_xy : (2,) array_like
        The hole's centre (x, y) [m].

    Returns
    -------
    ndarray, shape (3,)
        World position [m].
    """
    site = model.site(HOLE_TOP_SITE)
    return hole_body_pos(model, hole_xy) + site.pos


def insertion_depth(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """How far the peg tip is below the hole's top.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    data : mujoco.MjData
        Its state, after kinematics.

    Returns
    -------
    float
        Depth [m]; negative: above.
    """
    return float(data.site(HOLE_TOP_SITE).xpos[2] - data.site(PEG_TIP_SITE).xpos[2])
