"""The peg-in-hole scene: the arm, a square peg on its flange, a hole block on a table.

The scene is built from the config's own sections (:class:`~cmpx.config.RobotConf`
and :class:`~cmpx.config.TaskConf`, under their own names).  The arm is the robot
that ``robot.module`` names (:func:`cmpx.sim.robots.robot_model`): its model
function adds it, and its posture seeds the inverse kinematics.  The joints' damping,
friction and armature, the time step, the tool's mass, the peg, the hole's
clearance, depth and chamfer, the height of the holes' tops and the start pose.
What the config does not set (the tool's length, the block's walls, the contact
parameters) are the constants of this module.

One compiled model serves every hole position.  The hole block is ONE static body
(:data:`HOLE_BODY`, a child of the world without joints) whose ``body_pos`` places it, so a
``mujoco.batch.Batch`` of one model runs many holes at once::

    conf = default_conf()
    model = compile_scene(conf.robot, conf.task)
    batch = mujoco.batch.Batch(model, nsim=len(conf.task.holes))
    batch.expand("body_pos")[:, hole_body_id(model)] = hole_body_positions(model, conf.task.holes)

and a single simulation moves its hole with :func:`set_hole`.

Frames and units: the world frame is the robot base frame (z up), lengths in m, masses in
kg, angles in rad, time in s.  The hole body's frame sits at the hole's centre on the
table surface, so its z is :func:`table_z` and the hole's top is at ``task.hole_top_z``.

Contact settings (:data:`CONTACT`), chosen by measurement with MuJoCo 4.0.1: a box peg
in a hole block of four convex meshes, one per wall with its chamfer (:func:`_add_hole`
says why not boxes; a mesh is its convex hull, so the block cannot be one mesh), 1 ms
implicitfast, elliptic cone, Newton, zero margin (a margin would eat the 0.5 mm
clearance), a stiff solref (time constant 2 ms; the default 20 ms lets the peg sink
0.2-0.3 mm into a wall) and a hard solimp.  With a 2 mm 45 deg chamfer a peg offset
laterally by up to ~2 mm still inserts; without one, 1 mm sticks on the rim.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from cmpx.config import RobotConf, TaskConf
from cmpx.sim.robots import (
    COLLIDE_ARM,
    COLLIDE_ENV,
    COLLIDE_TOOL,
    POSTURE_NUMERIC,
    ArmHandles,
    add_arm,
    new_spec,
)

#: Names in the compiled scene.
TOOL_BODY = "tool"
PEG_GEOM = "peg"
PEG_TIP_SITE = "peg_tip"
HOLE_BODY = "hole"
HOLE_TOP_SITE = "hole_top"
#: Site enclosing the tool and touch sensor over it: the sum of the normal forces of
#: the tool's contacts [N] (friction forces are not included).
TOOL_TOUCH_SITE = "tool_touch"
CONTACT_SENSOR = "tool_contact_force"
TABLE_GEOM = "table"
START_KEY = "start"
USERDATA_SLOTS = 2

#: The tool: a holder between the flange and the peg [m], and the peg below it [m].
HOLDER_LENGTH = 0.02
PEG_LENGTH = 0.10
#: Flange to peg tip [m].
TOOL_LENGTH = HOLDER_LENGTH + PEG_LENGTH
#: Wall thickness of the hole block around the hole [m].
HOLE_WALL = 0.03

#: Peg pointing down: the flange frame rotated by pi about the world y axis
#: (x -> -x, z -> -z), quaternion (w, x, y, z).  The tool's frame is held there; a robot
#: whose wrist cannot reach it within its joint limits mounts the tool turned about the
#: flange's z axis (docs/adding-a-robot.md).
PEG_DOWN_QUAT = np.array([0.0, 0.0, 1.0, 0.0])
PEG_DOWN_MAT = np.diag([-1.0, 1.0, -1.0])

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


def build_scene(robot: RobotConf | None = None, task: TaskConf | None = None, *,
                hole_xy=None, start_keyframe: bool = True) -> mujoco.MjSpec:
    """The peg-in-hole scene as a spec (edit it further or call ``.compile()``).

    Parameters
    ----------
    robot : RobotConf, optional
        The config's ``robot`` section (joints, gravity compensation, time step);
        default the composed default configuration's
        (:func:`cmpx.config.default_conf`).
    task : TaskConf, optional
        The config's ``task`` section (tool, hole block, start pose); default
        as for ``robot``.
    hole_xy : (2,) array_like, optional
        Where the hole block is compiled (x, y) [m]; default
        :func:`layout_centre`.
    start_keyframe : bool
        Add the keyframe :data:`START_KEY` with the arm at
        :func:`start_configuration` (peg tip at ``task.start``, peg down), for
        ``mj_resetDataKeyframe`` or ``batch.reset(keyframe=...)``.

    Returns
    -------
    mujoco.MjSpec

    Raises
    ------
    RuntimeError
        ``start_keyframe`` and the start pose has no IK solution.
    """
    if robot is None or task is None:
        from cmpx.config import default_conf

        default = default_conf()
        robot = robot if robot is not None else default.robot
        task = task if task is not None else default.task
    if hole_xy is None:
        hole_xy = layout_centre(task)
    c = CONTACT
    spec = new_spec(robot.timestep)
    spec.modelname = f"{robot.name}_peg_in_hole"
    # Two userdata slots (simulation index, execution cookie): how the native
    # loop's control callback tells which simulation MuJoCo is stepping.
    spec.nuserdata = USERDATA_SLOTS
    opt = spec.option
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # true Coulomb cone for the sliding peg
    opt.impratio = c.impratio
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.tolerance = c.tolerance
    opt.iterations = c.iterations

    world = spec.worldbody
    world.add_light(name="top", pos=[0.5, 0, 2.5], dir=[0, 0, -1])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                   rgba=[0.8, 0.8, 0.8, 1], contype=COLLIDE_ENV,
                   conaffinity=COLLIDE_ARM | COLLIDE_TOOL)
    # A finite table top in front of the robot (a plane at table_z would cut the base).
    world.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.35, 0.45, 0.015],
                   pos=[0.60, 0.0, table_z(task) - 0.015], rgba=[0.6, 0.45, 0.3, 1],
                   contype=COLLIDE_ENV, conaffinity=COLLIDE_ARM | COLLIDE_TOOL)

    arm_model, arm = add_arm(spec, robot)
    # The posture travels with the compiled model, for solve_ik's default.
    spec.add_numeric(name=POSTURE_NUMERIC, data=[float(v) for v in arm_model.posture])
    _add_tool(spec, arm, task)
    _add_hole(spec, task, hole_xy)

    # The same contact parameters on every colliding geom, so that mixing never softens
    # the peg-hole contact.
    for g in spec.geoms:
        if g.contype or g.conaffinity:
            g.solref = [c.solref_timeconst, c.solref_dampratio]
            g.solimp = list(c.solimp)
            g.friction = [c.friction, 0.005, 0.0001]
            g.condim = c.condim
            g.margin = c.margin

    if start_keyframe:
        # The IK needs a compiled model; compiling twice costs a few ms.
        model = spec.compile()
        start = tuple(task.start)
        r = start_configuration(model, start)
        if not r.converged:
            raise RuntimeError(f"no IK solution for the start pose {start}: "
                               f"position error {r.pos_err:.2g} m, rotation {r.rot_err:.2g} rad")
        qpos = model.qpos0.copy()
        qpos[arm_indices(model)[0]] = r.q
        spec.add_key(name=START_KEY, qpos=qpos.tolist())
    return spec


def compile_scene(robot: RobotConf | None = None, task: TaskConf | None = None,
                  **kwargs) -> mujoco.MjModel:
    """Compile :func:`build_scene` (same parameters).

    Returns
    -------
    mujoco.MjModel
    """
    return build_scene(robot, task, **kwargs).compile()


def _add_tool(spec: mujoco.MjSpec, arm: ArmHandles, task: TaskConf) -> None:
    """The holder and the square peg (``task.peg_size``) on the flange, of mass
    ``task.tool_mass`` as a solid cylinder, the tip site and the touch sensor."""
    flange = spec.body(arm.flange_body)
    # gravcomp 0: the robot's controller does not know the tool; its weight is what
    # the TPs learn.
    tool = flange.add_body(name=TOOL_BODY, pos=[0, 0, 0], gravcomp=0.0)
    mass = task.tool_mass
    tool.explicitinertial = True
    tool.mass = mass
    tool.ipos = [0, 0, TOOL_LENGTH / 2]
    # A solid cylinder of the holder's width and the tool's length.
    r = 0.03
    ixx = mass * (3 * r**2 + TOOL_LENGTH**2) / 12
    tool.fullinertia = [ixx, ixx, 0.5 * mass * r**2, 0, 0, 0]
    tool.add_geom(name="holder", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.025, 0.025, HOLDER_LENGTH / 2], pos=[0, 0, HOLDER_LENGTH / 2],
                  rgba=[0.3, 0.3, 0.35, 1], contype=COLLIDE_TOOL, conaffinity=COLLIDE_ENV)
    tool.add_geom(name=PEG_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[task.peg_size / 2, task.peg_size / 2, PEG_LENGTH / 2],
                  pos=[0, 0, HOLDER_LENGTH + PEG_LENGTH / 2], rgba=[0.7, 0.7, 0.75, 1],
                  contype=COLLIDE_TOOL, conaffinity=COLLIDE_ENV)
    # The tip site has the flange's orientation: its z axis points along the peg.
    tool.add_site(name=PEG_TIP_SITE, pos=[0, 0, TOOL_LENGTH], size=[0.003, 0, 0],
                  rgba=[1, 0, 0, 1])
    # 2 mm larger than the tool all round, so every contact point on it lies inside.
    tool.add_site(name=TOOL_TOUCH_SITE, type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.027, 0.027, TOOL_LENGTH / 2 + 0.002], pos=[0, 0, TOOL_LENGTH / 2],
                  rgba=[0, 0, 0, 0])
    spec.add_sensor(name=CONTACT_SENSOR, type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=TOOL_TOUCH_SITE)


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


#: The four walls: their names, and the axis and sign of their normal in the hole's frame.
WALLS = (("px", 0, 1.0), ("nx", 0, -1.0), ("py", 1, 1.0), ("ny", 1, -1.0))


def _add_hole(spec: mujoco.MjSpec, task: TaskConf, xy) -> None:
    """Four walls, each ONE convex mesh: :func:`wall_section` extruded over the
    block's whole width.

    One convex geom per wall, so that the chamfer and the opening's face meet in
    an edge of the same geom.  Built of boxes (a wall box below a chamfer prism),
    that edge was a seam where the wall box's top face, inside the solid block, met
    a peg whose corner came down the chamfer: MuJoCo's box-box collision then took
    that face as the contact normal and held the peg up on a ledge the block does
    not have.  The walls overlap in the block's corners; their union is the block
    (where two chamfers meet, the higher surface is the block's)."""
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


# --- hole placement -------------------------------------------------------------------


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


# --- inverse kinematics ---------------------------------------------------------------


@dataclass
class IKResult:
    """Outcome of :func:`solve_ik`.

    Attributes
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    converged : bool
        Both errors within their tolerances.
    pos_err, rot_err : float
        The position [m] and rotation [rad] errors at ``q``.
    iterations : int
        Iterations taken.
    """

    q: np.ndarray
    converged: bool
    pos_err: float
    rot_err: float
    iterations: int


def arm_indices(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The qpos and dof addresses of the arm's joints: those its motors drive.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm (a robot's model function, :mod:`cmpx.sim.robots`).

    Returns
    -------
    qpos_adr, dof_adr : ndarray of int, shape (n,)
        In motor order (joint 1 first).
    """
    ids = model.actuator_trnid[:, 0]
    return model.jnt_qposadr[ids].copy(), model.jnt_dofadr[ids].copy()


def arm_posture(model: mujoco.MjModel) -> np.ndarray:
    """The robot's null-space posture stored in a compiled scene [rad], shape (n,)."""
    return np.array(model.numeric(POSTURE_NUMERIC).data, dtype=float)


def posture_for(target_pos, posture) -> np.ndarray:
    """The robot's posture with joint 1 (a vertical axis) aimed at the target's azimuth.

    Parameters
    ----------
    target_pos : (3,) array_like
        The target [m], base frame.
    posture : (n,) array_like
        The robot's null-space posture [rad] (:func:`arm_posture`).

    Returns
    -------
    ndarray, shape (n,)
        Joint angles [rad].
    """
    q = np.array(posture, dtype=float)
    q[0] = np.arctan2(target_pos[1], target_pos[0])
    return q


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle) of a rotation matrix (log map).

    With ``R = R_target @ R_current.T`` it is the world-frame orientation error that
    the rotational Jacobian (mj_jacSite's jacr) maps joint velocities onto.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        A rotation matrix.

    Returns
    -------
    ndarray, shape (3,)
        [rad].
    """
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def solve_ik(
    model: mujoco.MjModel,
    target_pos,
    target_quat=PEG_DOWN_QUAT,
    *,
    site: str = PEG_TIP_SITE,
    q_init=None,
    q_posture=None,
    limit_margin: float = np.deg2rad(10.0),
    damping: float = 1e-3,
    posture_gain: float = 0.2,
    max_iter: int = 300,
    pos_tol: float = 1e-4,
    rot_tol: float = 1e-3,
) -> IKResult:
    """Damped-least-squares IK of ``site`` to a pose, on the MuJoCo model's kinematics.

    Each iteration takes dq = J+ e + (I - J+ J) k (q_posture - q), with the damped pseudo-
    inverse J+ = J^T (J J^T + damping^2 I)^-1 of the site's 6 x n Jacobian (mj_jacSite) and
    e the position error [m] and rotation vector [rad] (steps clipped to 5 cm / 0.3 rad),
    then clips q to the joint limits (the model's ranges) shrunk by ``limit_margin``
    [rad].  The null-space term pulls the redundant elbow towards ``q_posture``
    (default :func:`posture_for` with the robot's posture).  Converged: position error
    < ``pos_tol`` [m] and rotation error < ``rot_tol`` [rad].  Other joints (none in
    this scene) keep their qpos0.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm.
    target_pos : (3,) array_like
        The site's position in the world [m].
    target_quat : (4,) array_like
        The site's orientation (w, x, y, z); default peg down.
    site : str
        The site to place.
    q_init : (n,) array_like, optional
        Initial joint angles [rad]; default the posture.
    q_posture : (n,) array_like, optional
        The null-space posture [rad]; default :func:`posture_for` the target and the
        robot's posture (:func:`arm_posture`).
    limit_margin : float
        Kept from the joint limits [rad].
    damping : float
        Of the pseudo-inverse.
    posture_gain : float
        k of the null-space term, per iteration.
    max_iter : int
        Iterations at most.
    pos_tol, rot_tol : float
        Convergence tolerances [m], [rad].

    Returns
    -------
    IKResult
    """
    qadr, dadr = arm_indices(model)
    data = mujoco.MjData(model)
    target_pos = np.asarray(target_pos, float)
    R_target = np.empty(9)
    mujoco.mju_quat2Mat(R_target, np.asarray(target_quat, float) / np.linalg.norm(target_quat))
    R_target = R_target.reshape(3, 3)
    posture = (posture_for(target_pos, arm_posture(model)) if q_posture is None
               else np.asarray(q_posture, float))
    q = posture.copy() if q_init is None else np.asarray(q_init, float).copy()
    ranges = model.jnt_range[model.actuator_trnid[:, 0]]
    lo, hi = ranges[:, 0] + limit_margin, ranges[:, 1] - limit_margin
    q = np.clip(q, lo, hi)
    sid = model.site(site).id
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    eye = np.eye(len(qadr))
    pos_err = rot_err = np.inf
    it = 0
    for it in range(max_iter + 1):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # mj_jac needs subtree_com
        e_p = target_pos - data.site_xpos[sid]
        e_r = rotation_vector(R_target @ data.site_xmat[sid].reshape(3, 3).T)
        pos_err, rot_err = float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r))
        if (pos_err < pos_tol and rot_err < rot_tol) or it == max_iter:
            break
        # Clip the task step so the linearisation holds far from the target.
        e_p = e_p * min(1.0, 0.05 / max(pos_err, 1e-12))
        e_r = e_r * min(1.0, 0.3 / max(rot_err, 1e-12))
        mujoco.mj_jacSite(model, data, jacp, jacr, sid)
        J = np.vstack([jacp[:, dadr], jacr[:, dadr]])
        J_pinv = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), np.eye(6))
        dq = J_pinv @ np.concatenate([e_p, e_r])
        dq += (eye - J_pinv @ J) @ (posture_gain * (posture - q))
        q = np.clip(q + dq, lo, hi)
    return IKResult(q=q, converged=bool(pos_err < pos_tol and rot_err < rot_tol),
                    pos_err=pos_err, rot_err=rot_err, iterations=it)


def start_configuration(model: mujoco.MjModel, tip_pos, tip_quat=PEG_DOWN_QUAT,
                        **kwargs) -> IKResult:
    """The joint configuration with the peg tip at ``tip_pos``, peg down (:func:`solve_ik`).

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm and the tool.
    tip_pos : (3,) array_like
        The peg tip [m] (``task.start``).
    tip_quat : (4,) array_like
        The tip's orientation (w, x, y, z); default peg down.
    **kwargs
        Passed to :func:`solve_ik`.

    Returns
    -------
    IKResult
    """
    return solve_ik(model, tip_pos, tip_quat, **kwargs)
