"""An unforeseen obstacle on the approach path, and the forces the robot puts on it.

The physics of ``cmpx collide`` (the experiment itself is in
:mod:`cmpx.commands.collide`). Section V of the paper claims that a compliant
movement primitive (low-gain impedance control plus a learned torque
primitive) meets an unforeseen object with much smaller forces than
high-gain impedance control with similar tracking.

The obstacle is a static box standing on the table across the straight
approach path of one hole (:func:`place_obstacle`): its near face is normal
to the path's horizontal direction and sits where the peg's leading face
would be when the peg tip is at a given fraction of the approach, and its top
is a given height above the path there, so the peg meets it side-on and
cannot pass over it without lifting the tip by that much (as the reference
goes on down, the peg slides down the face until the tool holder, wider than
the peg, rests on the box's top edge). It is added to the
ordinary peg-in-hole scene with MjSpec (:func:`add_obstacle`), collision bit
COLLIDE_ENV (:mod:`cmpx.sim.collision_bits`: it touches the arm's links and the
tool, not the table or the hole block).

Its contact uses its own parameters (geom ``priority`` 1, so MuJoCo takes the
obstacle's solref, solimp and friction for every contact with it, unmixed
with the scene's stiff 2 ms peg-hole contact): by default a 20 ms time
constant, critically damped, solimp (0.9, 0.95, 1 mm), friction 0.3. The
time constant sets how fast the force builds up at the impact (10x the
scene's, so the impact peak is not the artefact of a near-rigid contact
stepped at 1 kHz); quasi-statically the box is still hard: ~1e6 N/m
(:func:`contact_stiffness`, force over penetration), under 1 mm at 560 N.
The impact peak depends on the time constant (the sustained push does not);
the LWR-4's own joint elasticity, which softens a real impact, is not modelled.

What is measured (all by MuJoCo sensors added with the obstacle, read every
step by :class:`ObstacleBatch`):

* ``obstacle_touch_force`` (the headline number): the sum of the normal forces
  of every contact of the obstacle -- with the peg, the tool holder and the
  arm's links alike; nothing else (table, hole) counts (a touch sensor on a
  site enclosing the obstacle);
* ``obstacle_force``: the net contact force (3,) [N] of every contact of the
  obstacle -- peg, tool holder and arm links alike -- normal and friction
  parts together (a ``contact`` sensor, reduce = netforce);
* ``obstacle_tool_force``: the same for the obstacle's contacts with the tool
  body only; the arm links' share is the difference;
* ``obstacle_depth``: the distance of the obstacle's deepest contact [m]
  (negative: penetration), for the stiffness estimate;
* and the scene's own ``tool_contact_force`` touch sensor: the normal force
  of every contact of the tool (the obstacle, but also the table and the hole).

Shapes: B simulations, T steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.sim.batch import SceneBatch
from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV, COLLIDE_TOOL
from cmpx.sim.hole import table_z
from cmpx.sim.scene import build_scene
from cmpx.sim.tool import CONTACT_SENSOR, TOOL_BODY

if TYPE_CHECKING:
    from cmpx.config import RobotConf, TaskConf

OBSTACLE_BODY = "obstacle"
OBSTACLE_GEOM = "obstacle"
#: Site 2 mm larger than the obstacle all round and the touch sensor over it: the
#: sum of the normal forces of every contact of the obstacle [N].
OBSTACLE_SITE = "obstacle_touch"
TOUCH_SENSOR = "obstacle_touch_force"
#: Net contact force on the obstacle from every body (3,) [N], world frame.
FORCE_SENSOR = "obstacle_force"
#: Net contact force between the obstacle and the tool body (3,) [N].
TOOL_FORCE_SENSOR = "obstacle_tool_force"
#: Signed distance of the obstacle's deepest contact (1,) [m].
DEPTH_SENSOR = "obstacle_depth"

# mjCONDATA bits of a contact sensor's data spec, and its reductions.
_DATA_FORCE = 1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)
_DATA_DIST = 1 << int(mujoco.mjtConDataField.mjCONDATA_DIST)
_REDUCE_MINDIST, _REDUCE_NETFORCE = 1, 3


@dataclass(frozen=True)
class Obstacle:
    """A static box in the world frame.

    Attributes
    ----------
    centre : tuple of 3 float
        Centre of the box [m].
    half_size : tuple of 3 float
        Half sizes along the box's own axes [m], x along the approach
        direction.
    yaw : float
        Rotation about the world z axis [rad] (the box's x axis is the
        approach direction).
    solref : tuple of 2 float
        MuJoCo solref of its contacts: (time constant [s], damping ratio).
    solimp : tuple of 5 float
        MuJoCo solimp of its contacts: (dmin, dmax, width [m], midpoint, power).
    friction : float
        Sliding friction coefficient of its contacts (dimensionless).
    """

    centre: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float = 0.0
    solref: tuple[float, float] = (0.02, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float = 0.3

    @property
    def direction(self) -> np.ndarray:
        """Unit horizontal approach direction (3,): the box's x axis."""
        return np.array([np.cos(self.yaw), np.sin(self.yaw), 0.0])

    @property
    def top(self) -> float:
        """Height of the top face [m]."""
        return self.centre[2] + self.half_size[2]

    @property
    def near_face(self) -> np.ndarray:
        """Centre of the face the robot comes at (3,) [m]."""
        return np.asarray(self.centre) - self.half_size[0] * self.direction


def approach_path(task: TaskConf, hole_xy) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of the demonstrated approach to a hole.

    The approach is a straight line (the minimum-jerk blend is the same for
    x, y and z) from ``task.start`` to ``task.approach_height`` above the
    hole's top.

    Parameters
    ----------
    task : TaskConf
        The task (start pose, hole top height, approach height).
    hole_xy : array_like, shape (2,)
        The hole's position (x, y) [m].

    Returns
    -------
    start, end : ndarray, shape (3,)
        Positions of the peg tip [m], world frame.
    """
    start = np.asarray(task.start, dtype=float)
    end = np.array([hole_xy[0], hole_xy[1], task.hole_top_z + task.approach_height])
    return start, end


def place_obstacle(task: TaskConf, hole_xy, at: float, thickness: float, width: float,
                   above_path: float, solref=(0.02, 1.0),
                   solimp=(0.9, 0.95, 0.001, 0.5, 2.0), friction: float = 0.3) -> Obstacle:
    """A box standing on the table across the approach path of the hole at ``hole_xy``.

    Parameters
    ----------
    task : TaskConf
        The task (start pose, hole geometry, peg size).
    hole_xy : array_like, shape (2,)
        The hole's position (x, y) [m].
    at : float
        Where along the approach (0: start, 1: above the hole) the peg's
        leading face meets the near face: the near face is ``peg_size / 2``
        beyond the path point there, horizontally.
    thickness : float
        Size along the approach direction [m].
    width : float
        Size across the approach direction [m].
    above_path : float
        The top face's height above the path at that point [m].
    solref, solimp, friction :
        Contact parameters, see :class:`Obstacle`.

    Returns
    -------
    Obstacle

    Raises
    ------
    ValueError
        If the approach is vertical (no side to block) or the box's top
        would not be above the table.
    """
    start, end = approach_path(task, hole_xy)
    point = start + at * (end - start)
    horizontal = (end - start)[:2]
    if np.linalg.norm(horizontal) < 1e-6:
        raise ValueError(f"the approach to hole {tuple(hole_xy)} is vertical: no side to block")
    yaw = float(np.arctan2(horizontal[1], horizontal[0]))
    u = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    table = table_z(task)
    top = point[2] + above_path
    if top <= table:
        raise ValueError(f"obstacle top {top:.3f} m is not above the table ({table:.3f} m)")
    near = point + (task.peg_size / 2) * u
    centre = near + (thickness / 2) * u
    centre[2] = (top + table) / 2
    return Obstacle(centre=tuple(float(c) for c in centre),
                    half_size=(thickness / 2, width / 2, (top - table) / 2), yaw=yaw,
                    solref=tuple(solref), solimp=tuple(solimp), friction=float(friction))


def add_obstacle(spec: mujoco.MjSpec, obstacle: Obstacle) -> None:
    """Add the obstacle body, its geom, a site and its four sensors to a scene spec.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The scene, e.g. from :func:`cmpx.sim.scene.build_scene`; modified in place.
    obstacle : Obstacle
        The box to add.
    """
    half_yaw = obstacle.yaw / 2
    body = spec.worldbody.add_body(name=OBSTACLE_BODY, pos=list(obstacle.centre),
                                   quat=[np.cos(half_yaw), 0.0, 0.0, np.sin(half_yaw)])
    geom = body.add_geom(name=OBSTACLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=list(obstacle.half_size), rgba=[0.85, 0.35, 0.2, 1.0],
                         density=0.0, contype=COLLIDE_ENV,
                         conaffinity=COLLIDE_ARM | COLLIDE_TOOL)
    geom.priority = 1  # its contact parameters win over the scene's
    geom.solref = list(obstacle.solref)
    geom.solimp = list(obstacle.solimp)
    geom.friction = [obstacle.friction, 0.005, 0.0001]
    geom.condim = 3
    geom.margin = 0.0
    margin = 0.002
    body.add_site(name=OBSTACLE_SITE, type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[h + margin for h in obstacle.half_size], rgba=[0, 0, 0, 0])
    spec.add_sensor(name=TOUCH_SENSOR, type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=OBSTACLE_SITE)
    contact = mujoco.mjtSensor.mjSENS_CONTACT
    on_obstacle = dict(type=contact, objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=OBSTACLE_GEOM)
    spec.add_sensor(name=FORCE_SENSOR, intprm=[_DATA_FORCE, _REDUCE_NETFORCE, 1], **on_obstacle)
    spec.add_sensor(name=TOOL_FORCE_SENSOR, intprm=[_DATA_FORCE, _REDUCE_NETFORCE, 1],
                    reftype=mujoco.mjtObj.mjOBJ_BODY, refname=TOOL_BODY, **on_obstacle)
    spec.add_sensor(name=DEPTH_SENSOR, intprm=[_DATA_DIST, _REDUCE_MINDIST, 1], **on_obstacle)


def compile_with_obstacle(robot: RobotConf, task: TaskConf,
                          obstacle: Obstacle) -> mujoco.MjModel:
    """The peg-in-hole scene of the config with the obstacle added, compiled.

    Parameters
    ----------
    robot, task : RobotConf, TaskConf
        The config's sections the scene is built from (:func:`cmpx.sim.scene.build_scene`).
    obstacle : Obstacle
        The box to add.

    Returns
    -------
    mujoco.MjModel
    """
    spec = build_scene(robot, task)
    add_obstacle(spec, obstacle)
    return spec.compile()


@dataclass
class ObstacleForces:
    """Per-step forces of an execution; index j is the force of the physics step from state j.

    Attributes
    ----------
    normal : ndarray, shape (B, T)
        Sum of the normal forces of the obstacle's contacts, every body [N].
    total : ndarray, shape (B, T)
        Magnitude of the net contact force on the obstacle (every body,
        friction included; contacts on different faces partly cancel) [N].
    tool : ndarray, shape (B, T)
        The tool's share of it: magnitude of the net force vector [N].
    arm : ndarray, shape (B, T)
        The arm links' share of it: magnitude of the net force vector [N].
    tool_touch : ndarray, shape (B, T)
        The tool's own touch sensor: normal force of all its contacts, the
        table's and the hole's included [N].
    depth : ndarray, shape (B, T)
        Penetration of the obstacle's deepest contact [m] (0: none).
    """

    normal: np.ndarray
    total: np.ndarray
    tool: np.ndarray
    arm: np.ndarray
    tool_touch: np.ndarray
    depth: np.ndarray


class ObstacleBatch(SceneBatch):
    """A :class:`SceneBatch` of a scene with an obstacle, recording its sensors after every step.

    The recording is made in :meth:`step`, which therefore is not the plain
    :meth:`SceneBatch.step`: :meth:`SceneBatch.steps_plainly` is False and
    the native loop, which would step inside MuJoCo and bypass it, is not
    used for this batch. Read the recording with :meth:`forces`.

    Parameters
    ----------
    model : mujoco.MjModel
        A scene with an obstacle (:func:`compile_with_obstacle`).
    holes, nthread, frictionloss :
        As for :class:`SceneBatch`.
    """

    def __init__(self, model: mujoco.MjModel, holes, nthread: int = 0,
                 frictionloss: np.ndarray | None = None):
        super().__init__(model, holes, nthread=nthread, frictionloss=frictionloss)
        self._obs_sensordata = self.batch.bind("sensordata")
        adr = {name: int(model.sensor_adr[model.sensor(name).id])
               for name in (TOUCH_SENSOR, FORCE_SENSOR, TOOL_FORCE_SENSOR, DEPTH_SENSOR,
                            CONTACT_SENSOR)}
        self._obs_all = slice(adr[FORCE_SENSOR], adr[FORCE_SENSOR] + 3)
        self._obs_tool = slice(adr[TOOL_FORCE_SENSOR], adr[TOOL_FORCE_SENSOR] + 3)
        self._obs_normal, self._obs_depth = adr[TOUCH_SENSOR], adr[DEPTH_SENSOR]
        self._obs_tool_touch = adr[CONTACT_SENSOR]
        self._obs_rows: list[np.ndarray] = []

    def reset(self) -> None:
        """:meth:`SceneBatch.reset`, and forget what the sensors recorded."""
        super().reset()
        self._obs_rows = []

    def step(self, tau: np.ndarray) -> None:
        """:meth:`SceneBatch.step` with torques ``tau`` (B, n) [Nm], then record the sensors."""
        super().step(tau)
        self._obs_rows.append(np.array(self._obs_sensordata, copy=True))

    def forces(self) -> ObstacleForces:
        """What the sensors recorded since the last reset.

        Returns
        -------
        ObstacleForces
            Arrays of shape (B, T), T the steps since the last reset.
        """
        data = np.stack(self._obs_rows, axis=1) if self._obs_rows else np.zeros(
            (self.nsim, 0, self.model.nsensordata))
        total, tool = data[..., self._obs_all], data[..., self._obs_tool]
        # With no contact the sensors read 0; a found contact's dist is <= 0 when it penetrates.
        return ObstacleForces(normal=data[..., self._obs_normal].copy(),
                              total=np.linalg.norm(total, axis=-1),
                              tool=np.linalg.norm(tool, axis=-1),
                              arm=np.linalg.norm(total - tool, axis=-1),
                              tool_touch=data[..., self._obs_tool_touch].copy(),
                              depth=np.maximum(-data[..., self._obs_depth], 0.0))


@dataclass(frozen=True)
class CollisionMetrics:
    """The forces of one collision.

    Attributes
    ----------
    onset : float
        Time of the first contact [s] (nan: none).
    duration : float
        First to last contact [s].
    peak : float
        Maximum force [N].
    impact_peak : float
        Maximum force in the first ``impact_window`` seconds after the onset [N].
    mean : float
        Mean force from the first to the last contact [N].
    impulse : float
        Integral of the force over the execution [N s].
    """

    onset: float
    duration: float
    peak: float
    impact_peak: float
    mean: float
    impulse: float


def collision_metrics(force: np.ndarray, dt: float, impact_window: float = 0.05
                      ) -> CollisionMetrics:
    """Metrics of one force signal.

    Parameters
    ----------
    force : ndarray, shape (T,)
        Force [N], e.g. a row of :attr:`ObstacleForces.normal`.
    dt : float
        Sampling interval [s]; the impulse is integrated by the rectangle rule.
    impact_window : float
        Length of the window after the onset for ``impact_peak`` [s].

    Returns
    -------
    CollisionMetrics
        All zeros (onset nan) if the force is never positive.

    Raises
    ------
    ValueError
        If the force is not finite.
    """
    force = np.asarray(force, dtype=float)
    if not np.all(np.isfinite(force)):
        raise ValueError("force is not finite")
    on = np.flatnonzero(force > 0.0)
    if len(on) == 0:
        return CollisionMetrics(float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0)
    first, last = int(on[0]), int(on[-1])
    window = force[first:first + max(1, int(round(impact_window / dt)))]
    return CollisionMetrics(onset=first * dt, duration=(last - first + 1) * dt,
                            peak=float(force.max()), impact_peak=float(window.max()),
                            mean=float(force[first:last + 1].mean()),
                            impulse=float(force.sum() * dt))


def contact_stiffness(force: np.ndarray, depth: np.ndarray, min_force: float = 20.0) -> float:
    """The obstacle's effective quasi-static stiffness, force over penetration.

    Parameters
    ----------
    force : ndarray, any shape
        Contact force [N] (e.g. :attr:`ObstacleForces.normal`).
    depth : ndarray, the shape of ``force``
        Penetration [m] (:attr:`ObstacleForces.depth`).
    min_force : float
        Only steps that push with at least this force [N] and penetrate
        count.

    Returns
    -------
    float
        Median of force / penetration over those steps [N/m]; nan when no
        step qualifies.
    """
    force, depth = np.ravel(force), np.ravel(depth)
    use = (force >= min_force) & (depth > 1e-7)
    return float(np.median(force[use] / depth[use])) if use.any() else float("nan")
