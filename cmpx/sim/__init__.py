"""MuJoCo models of the experiment, all built with ``mujoco.MjSpec``.

* :mod:`cmpx.sim.robots` -- what a robot provides, and how the scene finds it
  (``robot.module``).
* :mod:`cmpx.sim.lwr4` -- the KUKA LWR-4 arm (``robot=lwr4``).
* :mod:`cmpx.sim.panda` -- the Franka Emika Panda arm (``robot=panda``).
* :mod:`cmpx.sim.scene` -- the peg-in-hole scene around the arm, composed from
  :mod:`cmpx.sim.tool` (the tool and the peg), :mod:`cmpx.sim.hole` (the hole
  block and its placement) and :mod:`cmpx.sim.ik` (the start keyframe's inverse
  kinematics); :mod:`cmpx.sim.collision_bits` says which geoms touch which.
* :mod:`cmpx.sim.batch` -- many scenes stepped in lockstep (imported on its own).

Every model is built from the config's sections passed in; nothing here
composes a config.
"""

from cmpx.sim.hole import (
    HOLE_BODY,
    HOLE_TOP_SITE,
    hole_body_id,
    hole_body_pos,
    hole_body_positions,
    hole_top_pos,
    insertion_depth,
    set_hole,
)
from cmpx.sim.ik import (
    IKResult,
    IKSettings,
    arm_indices,
    arm_posture,
    rotation_vector,
    solve_ik,
    start_configuration,
)
from cmpx.sim.lwr4 import (
    FLANGE_HEIGHT_Q0,
    JOINT_LIMITS,
    JOINT_SOFT_LIMITS,
    TORQUE_LIMITS,
    VELOCITY_LIMITS,
    LWR4Handles,
    add_lwr4,
    build_lwr4_spec,
    dh_flange_pose,
)
from cmpx.sim.robots import ArmHandles, RobotModel, registered, robot_model
from cmpx.sim.scene import START_KEY, TABLE_GEOM, ContactParams, build_scene, compile_scene
from cmpx.sim.tool import (
    CONTACT_SENSOR,
    PEG_DOWN_MAT,
    PEG_DOWN_QUAT,
    PEG_GEOM,
    PEG_TIP_SITE,
    TOOL_BODY,
)

__all__ = [
    "ArmHandles",
    "RobotModel",
    "arm_posture",
    "registered",
    "robot_model",
    "CONTACT_SENSOR",
    "FLANGE_HEIGHT_Q0",
    "HOLE_BODY",
    "HOLE_TOP_SITE",
    "JOINT_LIMITS",
    "JOINT_SOFT_LIMITS",
    "PEG_DOWN_MAT",
    "PEG_DOWN_QUAT",
    "PEG_GEOM",
    "PEG_TIP_SITE",
    "START_KEY",
    "TABLE_GEOM",
    "TOOL_BODY",
    "TORQUE_LIMITS",
    "VELOCITY_LIMITS",
    "ContactParams",
    "IKResult",
    "IKSettings",
    "LWR4Handles",
    "add_lwr4",
    "arm_indices",
    "build_lwr4_spec",
    "build_scene",
    "compile_scene",
    "dh_flange_pose",
    "hole_body_id",
    "hole_body_pos",
    "hole_body_positions",
    "hole_top_pos",
    "insertion_depth",
    "rotation_vector",
    "set_hole",
    "solve_ik",
    "start_configuration",
]
