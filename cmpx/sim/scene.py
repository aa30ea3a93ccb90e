"""A task's scene, composed with MjSpec: the arm, the tool, a table, and the task's bodies.

The scene is built from explicit arguments: the config's own sections, passed
in (:class:`~cmpx.config.RobotConf` and the task's section, a
:class:`~cmpx.config.TaskConf`), and the task (:class:`cmpx.task_model.TaskModel`,
by default the one ``task.name`` names); it reads nothing else and composes no
config.  The arm is the robot that ``robot.module`` names
(:func:`cmpx.sim.robots.robot_model`): its model function adds it, and its
posture seeds the inverse kinematics.  The joints' damping, friction and
armature, the time step, the tool's mass and peg and the start pose come from
the sections; the task says where the table's top is, which bodies it adds
(:class:`cmpx.task_model.TaskScene`; the peg-in-hole's hole block, whose
clearance, depth and chamfer its section gives) and the tip's orientation at
the start.  What the sections do not set (the tool's length, the block's
walls, the contact parameters) are constants of the modules that build each
part:

* :mod:`cmpx.sim.tool` -- the holder and the peg on the flange, the peg-down
  orientation;
* :mod:`cmpx.sim.hole` -- the peg-in-hole's hole block, and where a model or a
  batch puts it;
* :mod:`cmpx.sim.ik` -- the inverse kinematics of the start keyframe;
* :mod:`cmpx.sim.collision_bits` -- which geoms touch which.

One compiled model serves every instance of the task: what differs from one
to the next is one static body whose ``body_pos`` places it (the hole
block), so a ``mujoco.batch.Batch`` of one model runs many holes at once::

    model = compile_scene(conf.robot, conf.task)     # conf: a composed CmpxConf
    batch = mujoco.batch.Batch(model, nsim=len(conf.task.holes))
    for body, rows in find_task(conf.task).scene.placement(model, conf.task.holes).items():
        batch.expand("body_pos")[:, body] = rows

and a single simulation moves its hole with :func:`~cmpx.sim.hole.set_hole`.

Frames and units: the world frame is the robot base frame (z up), lengths in m, masses in
kg, angles in rad, time in s.

Contact settings (:data:`CONTACT`), chosen by measurement with MuJoCo 4.0.1: a box peg
in a hole block of four convex meshes, one per wall with its chamfer
(:func:`~cmpx.sim.hole.add_hole` says why not boxes), 1 ms implicitfast, elliptic
cone, Newton, zero margin (a margin would eat the 0.5 mm clearance), a stiff solref
(time constant 2 ms; the default 20 ms lets the peg sink 0.2-0.3 mm into a wall) and a
hard solimp.  With a 2 mm 45 deg chamfer a peg offset laterally by up to ~2 mm still
inserts; without one, 1 mm sticks on the rim.

The names of the parts' modules are importable from here too (the scene was
once one module).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV, COLLIDE_TOOL
from cmpx.sim.hole import (
    HOLE_BODY,
    HOLE_TOP_SITE,
    HOLE_WALL,
    WALLS,
    add_hole,
    block_half_widths,
    hole_body_id,
    hole_body_pos,
    hole_body_positions,
    hole_top_pos,
    insertion_depth,
    layout_centre,
    set_hole,
    table_z,
    wall_section,
)
from cmpx.sim.ik import (
    IKResult,
    IKSettings,
    arm_indices,
    arm_posture,
    posture_for,
    rotation_vector,
    solve_ik,
    start_configuration,
)
from cmpx.sim.robots import POSTURE_NUMERIC, add_arm, new_spec
from cmpx.sim.tool import (
    CONTACT_SENSOR,
    HOLDER_LENGTH,
    PEG_DOWN_MAT,
    PEG_DOWN_QUAT,
    PEG_GEOM,
    PEG_LENGTH,
    PEG_TIP_SITE,
    TOOL_BODY,
    TOOL_LENGTH,
    TOOL_TOUCH_SITE,
    add_tool,
)
from cmpx.task_model import TaskModel, find_task

if TYPE_CHECKING:
    from cmpx.config import RobotConf, TaskConf

__all__ = [
    # this module's own
    "CONTACT",
    "START_KEY",
    "TABLE_GEOM",
    "USERDATA_SLOTS",
    "ContactParams",
    "build_scene",
    "compile_scene",
    # the parts' modules' (cmpx.sim.tool, .hole, .ik, .collision_bits)
    "COLLIDE_ARM",
    "COLLIDE_ENV",
    "COLLIDE_TOOL",
    "CONTACT_SENSOR",
    "HOLDER_LENGTH",
    "HOLE_BODY",
    "HOLE_TOP_SITE",
    "HOLE_WALL",
    "PEG_DOWN_MAT",
    "PEG_DOWN_QUAT",
    "PEG_GEOM",
    "PEG_LENGTH",
    "PEG_TIP_SITE",
    "TOOL_BODY",
    "TOOL_LENGTH",
    "TOOL_TOUCH_SITE",
    "WALLS",
    "IKResult",
    "IKSettings",
    "add_hole",
    "add_tool",
    "arm_indices",
    "arm_posture",
    "block_half_widths",
    "hole_body_id",
    "hole_body_pos",
    "hole_body_positions",
    "hole_top_pos",
    "insertion_depth",
    "layout_centre",
    "posture_for",
    "rotation_vector",
    "set_hole",
    "solve_ik",
    "start_configuration",
    "table_z",
    "wall_section",
]

#: Names in the compiled scene (the tool's and the hole's are in their modules).
TABLE_GEOM = "table"
START_KEY = "start"
#: Two userdata slots (simulation index, execution cookie): how the native
#: loop's control callback tells which simulation MuJoCo is stepping.
USERDATA_SLOTS = 2


@dataclass(frozen=True)
class ContactParams:
    """Simulation options and the contact parameters of every colliding geom.

    Attributes
    ----------
    impratio : float
        Frictional-to-normal impedance ratio (elliptic cone).
    solref_timeconst : float
        Contact time constant [s] (>= 2 time steps).
    solref_dampratio : float
        Contact damping ratio.
    solimp : tuple of 5 float
        (dmin, dmax, width [m], midpoint, power).
    friction : float
        Sliding friction coefficient.
    condim : int
        Contact dimensionality (3: sliding friction; 4 adds torsion).
    margin : float
        Contact margin [m] (0: a margin would eat the clearance).
    tolerance : float
        Newton solver tolerance.
    iterations : int
        Solver iterations.
    """

    impratio: float = 5.0
    solref_timeconst: float = 0.002
    solref_dampratio: float = 1.0
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0005, 0.5, 2.0)
    friction: float = 0.3
    condim: int = 3
    margin: float = 0.0
    tolerance: float = 1e-10
    iterations: int = 100


#: The contact parameters of the scene.
CONTACT = ContactParams()


def build_scene(robot: RobotConf, task: TaskConf, *, at=None, hole_xy=None,
                start_keyframe: bool = True, task_model: TaskModel | None = None
                ) -> mujoco.MjSpec:
    """The task's scene as a spec (edit it further or call ``.compile()``).

    Parameters
    ----------
    robot : RobotConf
        The config's ``robot`` section (the arm's module, joints, gravity
        compensation, time step).
    task : TaskConf
        The config's ``task`` section (the tool, the start pose, and what the
        task's own bodies read).
    at : (D,) array_like, optional
        The instance position the task's bodies are compiled at [m] (the
        peg-in-hole's hole block: its (x, y)); default the task's own choice
        (the peg-in-hole's :func:`~cmpx.sim.hole.layout_centre`).
    hole_xy : (2,) array_like, optional
        The same as ``at`` (its older name).
    start_keyframe : bool
        Add the keyframe :data:`START_KEY` with the arm at
        :func:`~cmpx.sim.ik.start_configuration` (tip at ``task.start``, at
        the task's orientation target), for ``mj_resetDataKeyframe`` or
        ``batch.reset(keyframe=...)``.
    task_model : TaskModel, optional
        The task, which adds its bodies and says where the table is and which
        orientation the tip holds; default the one ``task.name`` names
        (:func:`cmpx.task_model.find_task`).

    Returns
    -------
    mujoco.MjSpec

    Raises
    ------
    RuntimeError
        ``start_keyframe`` and the start pose has no IK solution.
    """
    task_model = find_task(task) if task_model is None else task_model
    parts = task_model.scene
    spec = new_spec(robot.timestep)
    spec.modelname = f"{robot.name}_{task_model.name}"
    spec.nuserdata = USERDATA_SLOTS
    _set_options(spec.option, CONTACT)
    _add_surroundings(spec, parts.table_z(task))
    arm_model, arm = add_arm(spec, robot)
    # The posture travels with the compiled model, for solve_ik's default.
    spec.add_numeric(name=POSTURE_NUMERIC, data=[float(v) for v in arm_model.posture])
    add_tool(spec, arm.flange_body, mass=task.tool_mass, peg_size=task.peg_size)
    parts.add(spec, task, hole_xy if at is None else at)
    _set_contact(spec, CONTACT)
    if start_keyframe:
        _add_start_key(spec, task.start, task_model.quaternion(task))
    return spec


def compile_scene(robot: RobotConf, task: TaskConf, **kwargs) -> mujoco.MjModel:
    """Compile :func:`build_scene` (same parameters).

    Returns
    -------
    mujoco.MjModel
    """
    return build_scene(robot, task, **kwargs).compile()


def _set_options(opt, c: ContactParams) -> None:
    """The solver options of :data:`CONTACT` on ``spec.option``."""
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # true Coulomb cone for the sliding peg
    opt.impratio = c.impratio
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.tolerance = c.tolerance
    opt.iterations = c.iterations


def _add_surroundings(spec: mujoco.MjSpec, table_top: float | None) -> None:
    """The light, the floor and, unless ``table_top`` is None, the table whose top is
    at that height [m]."""
    world = spec.worldbody
    world.add_light(name="top", pos=[0.5, 0, 2.5], dir=[0, 0, -1])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                   rgba=[0.8, 0.8, 0.8, 1], contype=COLLIDE_ENV,
                   conaffinity=COLLIDE_ARM | COLLIDE_TOOL)
    if table_top is None:
        return
    # A finite table top in front of the robot (a plane at table_z would cut the base).
    world.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.35, 0.45, 0.015],
                   pos=[0.60, 0.0, table_top - 0.015], rgba=[0.6, 0.45, 0.3, 1],
                   contype=COLLIDE_ENV, conaffinity=COLLIDE_ARM | COLLIDE_TOOL)


def _set_contact(spec: mujoco.MjSpec, c: ContactParams) -> None:
    """The same contact parameters on every colliding geom, so that mixing never
    softens the peg-hole contact."""
    for g in spec.geoms:
        if g.contype or g.conaffinity:
            g.solref = [c.solref_timeconst, c.solref_dampratio]
            g.solimp = list(c.solimp)
            g.friction = [c.friction, 0.005, 0.0001]
            g.condim = c.condim
            g.margin = c.margin


def _add_start_key(spec: mujoco.MjSpec, start, quat: np.ndarray) -> None:
    """The keyframe :data:`START_KEY`: the arm with the tip at ``start`` (x, y, z)
    [m] and at orientation ``quat`` (w, x, y, z); RuntimeError when the IK finds
    no solution."""
    # The IK needs a compiled model; compiling twice costs a few ms.
    model = spec.compile()
    start = tuple(start)
    r = start_configuration(model, start, quat)
    if not r.converged:
        raise RuntimeError(f"no IK solution for the start pose {start}: "
                           f"position error {r.pos_err:.2g} m, rotation {r.rot_err:.2g} rad")
    qpos = model.qpos0.copy()
    qpos[arm_indices(model)[0]] = r.q
    spec.add_key(name=START_KEY, qpos=qpos.tolist())
