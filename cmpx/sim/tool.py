"""The tool on the flange: a holder and a square peg, its names, and the peg-down orientation.

The tool is one body on the robot's flange, of the task's tool mass as a solid
cylinder; its weight is not gravity-compensated (the robot's controller does
not know it: it is what the torque primitives learn).  The peg tip site has
the flange's orientation, its z axis along the peg, so the peg points down
when the flange frame is turned by pi about the world y axis
(:data:`PEG_DOWN_QUAT`, :data:`PEG_DOWN_MAT`).  A touch sensor over the whole
tool gives the sum of the normal forces of its contacts.

Lengths in m, masses in kg.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cmpx.sim.collision_bits import COLLIDE_ENV, COLLIDE_TOOL

#: Names in the compiled scene.
TOOL_BODY = "tool"
PEG_GEOM = "peg"
PEG_TIP_SITE = "peg_tip"
#: Site enclosing the tool and touch sensor over it: the sum of the normal forces of
#: the tool's contacts [N] (friction forces are not included).
TOOL_TOUCH_SITE = "tool_touch"
CONTACT_SENSOR = "tool_contact_force"

#: The tool: a holder between the flange and the peg [m], and the peg below it [m].
HOLDER_LENGTH = 0.02
PEG_LENGTH = 0.10
#: Flange to peg tip [m].
TOOL_LENGTH = HOLDER_LENGTH + PEG_LENGTH

#: Peg pointing down: the flange frame rotated by pi about the world y axis
#: (x -> -x, z -> -z), quaternion (w, x, y, z).  The tool's frame is held there; a robot
#: whose wrist cannot reach it within its joint limits mounts the tool turned about the
#: flange's z axis (docs/adding-a-robot.md).
PEG_DOWN_QUAT = np.array([0.0, 0.0, 1.0, 0.0])
#: The same orientation as a rotation matrix.
PEG_DOWN_MAT = np.diag([-1.0, 1.0, -1.0])


def add_tool(spec: mujoco.MjSpec, flange_body: str, *, mass: float, peg_size: float) -> None:
    """The holder and the square peg on the flange, the tip site and the touch sensor.

    Parameters
    ----------
    spec : mujoco.MjSpec
        A spec with the arm; changed in place.
    flange_body : str
        The arm's last link, where the tool attaches (``ArmHandles.flange_body``).
    mass : float
        The tool's mass [kg] (``task.tool_mass``).
    peg_size : float
        The side of the peg's square section [m] (``task.peg_size``).
    """
    flange = spec.body(flange_body)
    # gravcomp 0: the robot's controller does not know the tool; its weight is what
    # the TPs learn.
    tool = flange.add_body(name=TOOL_BODY, pos=[0, 0, 0], gravcomp=0.0)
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
                  size=[peg_size / 2, peg_size / 2, PEG_LENGTH / 2],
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
