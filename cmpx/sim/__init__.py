"""MuJoCo models of the experiment, all built with ``mujoco.MjSpec``.

* :mod:`cmpx.sim.robots` -- what a robot provides, and how the scene finds it
  (``robot.module``).
* :mod:`cmpx.sim.lwr4` -- the KUKA LWR-4 arm (``robot=lwr4``).
* :mod:`cmpx.sim.panda` -- the Franka Emika Panda arm (``robot=panda``).
* :mod:`cmpx.sim.scene` -- the peg-in-hole scene around the arm.
* :mod:`cmpx.sim.batch` -- many scenes stepped in lockstep (imported on its own).
"""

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
from cmpx.sim.scene import (
    CONTACT_SENSOR,
    HOLE_BODY,
    HOLE_TOP_SITE,
    PEG_DOWN_MAT,
    PEG_DOWN_QUAT,
    PEG_GEOM,
    PEG_TIP_SITE,
    START_KEY,
    TABLE_GEOM,
    TOOL_BODY,
    ContactParams,
    IKResult,
    arm_indices,
    arm_posture,
    build_scene,
    compile_scene,
    hole_body_id,
    hole_body_pos,
    hole_body_positions,
    hole_top_pos,
    insertion_depth,
    rotation_vector,
    set_hole,
    solve_ik,
    start_configuration,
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
