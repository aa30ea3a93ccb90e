"""Arms as model files: one another project wrote, read (``robot=mjcf``), and any arm written.

``robot=mjcf robot.file=<arm.xml | arm.urdf>`` learns on an MJCF or URDF file;
``cmpx export-robot`` writes any robot's arm as an MJCF file.

* :mod:`cmpx.sim.model_file.read` -- an MJCF or URDF file into a spec: mesh
  paths (``package://``), formats MuJoCo cannot read, URDF compilation defaults;
* :mod:`cmpx.sim.model_file.arm` -- the arm in it: its joints, flange, torque
  limits, posture, gravity compensation and collision bits, checked;
* :mod:`cmpx.sim.model_file.write` -- an arm's spec written as MJCF at full
  precision, and the round trip checked (``cmpx export-robot``).

:data:`ROBOT` is what ``configs/robot/mjcf.yaml`` names (``robot.module``): a
:class:`cmpx.sim.robots.RobotModel` that becomes the file's arm when
:func:`cmpx.sim.robots.robot_model` configures it (:func:`configure`).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from cmpx.sim.model_file.arm import FileArm, add_file_arm, arm_spec, load_arm
from cmpx.sim.model_file.read import ModelFile, ModelFileError, read_model_file
from cmpx.sim.robots import ArmHandles, RobotModel

if TYPE_CHECKING:
    import mujoco

    from cmpx.config import RobotConf

__all__ = ["ROBOT", "FileArm", "ModelFile", "ModelFileError", "add_file_arm", "arm_spec",
           "configure", "load_arm", "read_model_file"]


def configure(robot: RobotConf) -> RobotModel:
    """The robot ``robot.file`` holds, as the scene uses it.

    Parameters
    ----------
    robot : RobotConf
        ``robot=mjcf``'s section (:func:`cmpx.sim.model_file.arm.load_arm`).

    Returns
    -------
    RobotModel
        Named ``robot.name``; its torque limits, posture and per-joint friction
        loss the file's or the config's.

    Raises
    ------
    cmpx.errors.ConfigError
        A file or key the arm cannot be made from (one line naming it).
    """
    arm = load_arm(robot)
    return RobotModel(name=robot.name, add=functools.partial(add_file_arm, arm=arm),
                      torque_limits=arm.torque_limits, posture=arm.posture,
                      frictionloss=arm.frictionloss, rated_payload=arm.rated_payload)


def _unconfigured(spec: mujoco.MjSpec, robot: RobotConf) -> ArmHandles:
    return configure(robot).add(spec, robot)


#: ``robot.module: cmpx.sim.model_file``: any name, the arm from ``robot.file``.
ROBOT = RobotModel(name="mjcf", add=_unconfigured, torque_limits=np.zeros(0),
                   posture=np.zeros(0), from_conf=configure)
