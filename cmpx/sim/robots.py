"""What a robot provides to the scene, and how the scene finds it.

A robot is one Python module and one config file.  The config file
(``configs/robot/<name>.yaml``) names the module (``robot.module``); the module
defines ``ROBOT``, a :class:`RobotModel` with

* its model function, which adds the arm to a ``mujoco.MjSpec`` from the config's
  ``robot`` section and returns :class:`ArmHandles` (links, joints, and the flange
  site and body the tool attaches to);
* its motors' torque limits [Nm] (:func:`actuate` adds one motor per joint at them);
* its posture: the null-space posture of the inverse kinematics, which also picks
  the start configuration (joint 1 is turned towards the target);
* its per-joint friction loss when the config leaves ``robot.frictionloss`` null.

The arm's own gravity is compensated when ``robot.gravcomp`` is true: :func:`actuate`
sets ``gravcomp`` on its links (as the robot's controller compensates them), never on
the tool.  :func:`add_arm` does all of it for the scene; :func:`robot_model` imports
the module the config names.  The robots that ship are the option files of the
``robot`` config group (:data:`cmpx.registry.ROBOTS`, :func:`registered`).  One
of them, ``robot=mjcf`` (:mod:`cmpx.sim.model_file`), is an arm read from a
model file another project wrote: its ``ROBOT`` makes the robot from the
config (:attr:`RobotModel.from_conf`).

Collision groups (:data:`COLLIDE_ENV`, :data:`COLLIDE_ARM`, :data:`COLLIDE_TOOL`)
and :func:`new_spec` are shared by every robot and the scene.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.registry import ROBOTS

if TYPE_CHECKING:
    from cmpx.config import RobotConf

# Collision bit groups (contype is the geom's own bit, conaffinity the bits it collides with).
COLLIDE_ENV = 1  # table, hole block, floor
COLLIDE_ARM = 2  # the arm's links
COLLIDE_TOOL = 4  # the tool and peg on the flange

#: Name of the numeric element that stores the robot's posture in a compiled scene.
POSTURE_NUMERIC = "arm_posture"


@dataclass
class ArmHandles:
    """Names of what a model function added (look them up in the compiled model).

    Attributes
    ----------
    base : str
        The base body (welded to its parent).
    prefix : str
        The prefix of the arm's names (the motors are named ``<prefix>motor<k>``).
    links, joints : list of str, length n
        Link 1..n bodies and joints 1..n, in chain order.  The links are the bodies
        whose gravity the robot's controller compensates.
    actuators : list of str, length n
        Motor 1..n, filled in by :func:`actuate`.
    flange_site : str
        The flange frame.
    flange_body : str
        The last link, where tools attach.
    """

    base: str
    prefix: str = ""
    links: list[str] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    actuators: list[str] = field(default_factory=list)
    flange_site: str = ""
    flange_body: str = ""


@dataclass(frozen=True)
class RobotModel:
    """A robot as the scene uses it.

    Attributes
    ----------
    name : str
        As in its config file.
    add : callable
        ``add(spec, robot_conf) -> ArmHandles``: adds the arm to the spec, base at the
        world origin, z up.
    torque_limits : ndarray, shape (n,)
        The motors' maximum torques [Nm].
    posture : ndarray, shape (n,)
        Null-space posture of the IK [rad]; joint 1 (a vertical axis) is aimed at the
        target (:func:`cmpx.sim.scene.posture_for`).
    frictionloss : ndarray, shape (n,), optional
        Per-joint friction loss [Nm] used when ``robot.frictionloss`` is null.
    from_conf : callable, optional
        ``from_conf(robot_conf) -> RobotModel``: a robot that is made from its
        config (``robot=mjcf``: the arm of ``robot.file``,
        :mod:`cmpx.sim.model_file`); :func:`robot_model` returns what it makes.
        Its ``name`` is then the config's, any name.
    rated_payload : float, optional
        The maker's rated payload [kg] when the model states it (a model file's
        ``<numeric name="rated_payload">``): a null ``robot.rated_payload`` takes it.
    """

    name: str
    add: Callable[..., ArmHandles]
    torque_limits: np.ndarray
    posture: np.ndarray
    frictionloss: np.ndarray | None = None
    from_conf: Callable[..., RobotModel] | None = None
    rated_payload: float | None = None

    @property
    def n_joints(self) -> int:
        """n, the arm's number of joints."""
        return len(self.torque_limits)

    def joint_frictionloss(self, robot: RobotConf) -> np.ndarray:
        """Each joint's friction loss [Nm], shape (n,): ``robot.frictionloss`` on every
        joint, or the robot's own values when it is null.

        Raises
        ------
        ValueError
            ``robot.frictionloss`` is null and the robot has no values of its own.
        """
        if robot.frictionloss is not None:
            return np.full(self.n_joints, float(robot.frictionloss))
        if self.frictionloss is None:
            raise ValueError(f"robot.frictionloss: {self.name} has no per-joint friction of "
                             "its own; give a value in Nm")
        return np.asarray(self.frictionloss, dtype=float)


def robot_model(robot: RobotConf) -> RobotModel:
    """The :class:`RobotModel` of the module that ``robot.module`` names.

    Parameters
    ----------
    robot : RobotConf
        The config's ``robot`` section.

    Returns
    -------
    RobotModel
        ``ROBOT``, or what its ``from_conf`` makes of ``robot`` (an arm from a
        model file).

    Raises
    ------
    cmpx.errors.ConfigError
        The module cannot be imported or has no ``ROBOT`` of type
        :class:`RobotModel` (:meth:`cmpx.registry.ConfigGroup.declared`); a model
        file that cannot be used.
    """
    declared = ROBOTS.declared("robot.module", robot.module)
    return declared if declared.from_conf is None else declared.from_conf(robot)


def actuate(spec: mujoco.MjSpec, robot: RobotConf, model: RobotModel,
            arm: ArmHandles) -> ArmHandles:
    """Motors and gravity compensation for an arm a model function added.

    One torque motor per joint (:func:`add_motor`) at ``model.torque_limits``, named
    ``<prefix>motor<k>``, and ``gravcomp`` on ``arm.links`` when ``robot.gravcomp``.

    Parameters
    ----------
    spec : mujoco.MjSpec
    robot : RobotConf
        The config's ``robot`` section (``gravcomp``).
    model : RobotModel
        The robot.
    arm : ArmHandles
        What its model function added; ``actuators`` is filled in.

    Returns
    -------
    ArmHandles
        ``arm``.

    Raises
    ------
    ValueError
        The arm has not one joint per torque limit.
    """
    if len(arm.joints) != model.n_joints:
        raise ValueError(f"{model.name}: {len(arm.joints)} joints, "
                         f"{model.n_joints} torque limits")
    gravcomp = 1.0 if robot.gravcomp else 0.0
    for name in arm.links:
        spec.body(name).gravcomp = gravcomp
    arm.actuators = []
    for k, (joint, limit) in enumerate(zip(arm.joints, model.torque_limits, strict=True)):
        name = f"{arm.prefix}motor{k + 1}"
        add_motor(spec, name, joint, float(limit))
        arm.actuators.append(name)
    return arm


def add_arm(spec: mujoco.MjSpec, robot: RobotConf) -> tuple[RobotModel, ArmHandles]:
    """The robot ``robot.module`` names, added to ``spec`` with its motors and its
    gravity compensation (:func:`actuate`).

    Returns
    -------
    RobotModel, ArmHandles
    """
    model = robot_model(robot)
    return model, actuate(spec, robot, model, model.add(spec, robot))


#: The ``robot`` option that reads an arm from ``robot.file`` rather than being one.
FILE_ROBOT = "mjcf"


def registered() -> list[str]:
    """The arms that ship: the option files of the ``robot`` config group
    (:data:`cmpx.registry.ROBOTS`) but :data:`FILE_ROBOT`, which is not an arm
    until ``robot.file`` names one.

    Returns
    -------
    list of str
        Sorted names (``robot=<name>``).
    """
    return [name for name in ROBOTS.names() if name != FILE_ROBOT]


def new_spec(timestep: float) -> mujoco.MjSpec:
    """An empty spec in radians with the implicitfast integrator.

    Parameters
    ----------
    timestep : float
        The simulation step [s] (``robot.timestep``).

    Returns
    -------
    mujoco.MjSpec
    """
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = timestep
    # implicitfast integrates the joint damping implicitly: stable with light distal links.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return spec


def add_motor(spec: mujoco.MjSpec, name: str, joint: str, limit: float) -> None:
    """A torque motor on a joint: gear 1, ``ctrlrange`` and ``forcerange`` at +-limit.

    Parameters
    ----------
    spec : mujoco.MjSpec
    name, joint : str
        The motor's name and its joint's.
    limit : float
        The maximum torque [Nm].
    """
    act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_motor()
    act.gear = [1, 0, 0, 0, 0, 0]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-limit, limit]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-limit, limit]
