"""The KUKA LWR-4 arm, built with ``mujoco.MjSpec``.

Kinematics
    URDF-style frames, as in the University of Pisa's robot description [1]_: every
    link frame has the world's orientation at q = 0, the arm stands straight up, and
    the joint axes are z, -y, z, +y, z, -y, z.  The offsets along z are base -> joint
    1: 0.11 m, then 0.2005, 0.20, 0.20, 0.20, 0.19, 0.078 m; joint 7 sits in the flange
    plane, so the flange is 1.1785 m above the base at q = 0.  This is the standard DH
    table of the LWR-4 (d = 0.3105, 0, 0.40, 0, 0.39, 0, 0.078 m; all a = 0; alpha =
    +-pi/2): 0.11 + 0.2005 = d1, 0.20 + 0.20 = d3, 0.20 + 0.19 = d5, 0.078 = d7.
    :func:`dh_flange_pose` evaluates that table; the tests check that both agree.  The
    joint limits (hard +-170/120 deg, soft 10 deg inside) and the maximum joint
    velocities are those of [1]_, the maximum torques those of the datasheet [3]_.

Dynamics (one published set, with documented fixes)
    KUKA's own dynamic parameters are confidential, and the identified ones of [4]_
    are not published as a full set.  Masses, centres of mass and inertias are
    therefore the CAD values of ISIR's robot description [2]_, with these changes:

    * [2]_ places joints 1, 3 and 5 8-8.5 mm lower than the frames used here (its
      offsets are 0.102/0.2085/0.1915/0.2085/0.1915/0.1985/0.078 m; the same DH
      table), so the centres of mass of links 1, 3 and 5 are shifted by that amount
      into these frames.
    * Its inertias of links 1, 6 and 7 (and of the fixed base) are implausible (link 1
      is ten times its mirror link 3; link 7, 0.11 kg, has 0.04 kg m^2).  Link 1 takes
      link 3's tensor mirrored in y (the links are mirror images: COM y = +-0.0233 m);
      links 6 and 7 and the base take solid cylinders of their mass and size.
    * The CAD set totals 13.63 kg (base 1.21 kg included) against the datasheet's 16 kg
      [3]_ (CAD models lack cables and electronics), so all masses and inertias are
      scaled by one factor to ``total_mass`` (None keeps the CAD masses).  The arm's
      gravity is compensated (``gravcomp``), so the scale only changes the inertial
      forces, not the statics.

Actuation
    One ``motor`` per joint (gear 1, torque in Nm), ctrlrange and forcerange at the
    LWR-4's maximum torques, added with the links' ``gravcomp`` by
    :func:`cmpx.sim.robots.actuate`.  ``gravcomp`` on the links models the KRC controller, which
    always compensates the arm's own gravity underneath the user's torque command.
    Joint damping, Coulomb friction (frictionloss) and armature (reflected rotor inertia)
    are uncompensated, as on the real robot.

Collision
    Simple capsules per link, in the collision group ``COLLIDE_ARM``
    (:mod:`cmpx.sim.collision_bits`): they touch the environment (table, hole block)
    but not each other nor the tool.

References
----------
.. [1] Centro di Ricerca "E. Piaggio", University of Pisa, ``kuka-lwr``: ROS packages
   for the KUKA LWR 4+, robot description ``lwr_description`` (kuka_lwr.urdf.xacro).
.. [2] ISIR, Sorbonne Université, ``rtt_lwr``: OROCOS/ROS components for the KUKA
   LWR 4+, robot description ``lwr_description`` (lwr.urdf.xacro), CAD inertial
   parameters.
.. [3] KUKA Roboter GmbH, *KUKA LWR 4+* specification (mass 16 kg; rated payload
   7 kg, ``robot.rated_payload`` in configs/robot/lwr4.yaml; maximum joint torques
   176, 176, 100, 100, 100, 38, 38 Nm).
.. [4] A. Jubien, M. Gautier and A. Janot, "Dynamic identification of the Kuka
   LightWeight robot: comparison between actual and confidential Kuka's parameters",
   IEEE/ASME Int. Conf. on Advanced Intelligent Mechatronics (AIM), 2014.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV
from cmpx.sim.robots import ArmHandles, RobotModel, actuate, new_spec

if TYPE_CHECKING:
    from cmpx.config import RobotConf

NJOINT = 7

#: Joint axes in the parent link frame (URDF style, q = 0 straight up).
JOINT_AXES = np.array(
    [[0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1]], dtype=float
)
#: Offsets along z [m]: base -> joint 1, joint i -> joint i+1, joint 6 -> joint 7.
JOINT_OFFSETS = np.array([0.11, 0.2005, 0.20, 0.20, 0.20, 0.19, 0.078])
#: Joint 7 -> flange [m]: joint 7 lies in the flange plane.
FLANGE_OFFSET = 0.0
#: Flange height above the base at q = 0 [m].
FLANGE_HEIGHT_Q0 = float(JOINT_OFFSETS.sum() + FLANGE_OFFSET)

#: Standard DH table (d [m], alpha [rad]); all a = 0.
DH_D = np.array([0.3105, 0.0, 0.40, 0.0, 0.39, 0.0, 0.078])
DH_ALPHA = np.array([np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0])

#: Hard joint limits [rad]: +-170 deg for the roll joints, +-120 deg for the pitch joints.
JOINT_LIMITS = np.deg2rad(np.array([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0]))
#: KUKA's soft limits [rad] (the safety controller of [1]), 10 deg inside the hard ones.
JOINT_SOFT_LIMITS = np.deg2rad(np.array([160.0, 110.0, 160.0, 110.0, 160.0, 110.0, 160.0]))
#: Maximum joint torques [Nm].
TORQUE_LIMITS = np.array([176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0])
#: Maximum joint velocities [rad/s] ([1]: 110, 110, 128, 128, 204, 184,
#: 184 deg/s).  Not enforced by the model; for controllers and checks.
VELOCITY_LIMITS = np.deg2rad(np.array([110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0]))

#: Datasheet mass of the whole LWR 4+ [kg] (base included).
DATASHEET_MASS = 16.0


@dataclass(frozen=True)
class _Inertial:
    """A body's inertial properties in its link frame: kg, m, kg m^2."""

    mass: float
    com: tuple[float, float, float]
    # Full inertia about the COM: ixx, iyy, izz, ixy, ixz, iyz (MuJoCo fullinertia order).
    inertia: tuple[float, float, float, float, float, float]


def _cylinder(mass: float, radius: float, length: float) -> tuple[float, ...]:
    """Solid cylinder about its centre, axis z: (ixx, iyy, izz, 0, 0, 0) [kg m^2]."""
    ixx = mass * (3.0 * radius**2 + length**2) / 12.0
    return (ixx, ixx, 0.5 * mass * radius**2, 0.0, 0.0, 0.0)


# ISIR's CAD set [2] (masses, COMs, inertia tensors about the COM), fixed as the
# module docstring explains.  Products of inertia below 1e-6 kg m^2 in the source are dropped.
_ISIR_BASE = _Inertial(1.2103245, (0.0, 0.0, 0.055), _cylinder(1.2103245, 0.07, 0.11))
_ISIR_LINKS = (
    # link 1: mirror of link 3 (y -> -y flips iyz); COM z 0.118146 - 0.008 (ISIR joint 1
    # at 0.102 m, here 0.11 m).
    _Inertial(2.3033994, (0.0, 0.0233273, 0.1101463), (0.0156098, 0.0153477, 0.0044071, 0, 0,
                                                       0.0031922)),
    _Inertial(2.3034354, (0.0, -0.0327465, 0.0736557), (0.0142349, 0.0141320, 0.0042479, 0, 0,
                                                        0.0022809)),
    # link 3: COM z 0.118150 - 0.0085 (ISIR joint 3 at 0.1915 m above joint 2, here 0.20 m).
    _Inertial(2.3034214, (0.0, -0.0233298, 0.1096505), (0.0156098, 0.0153477, 0.0044071, 0, 0,
                                                        -0.0031922)),
    _Inertial(2.3034359, (0.0, 0.0327442, 0.0736588), (0.0142337, 0.0141316, 0.0042482, 0, 0,
                                                       -0.0022806)),
    # link 5: COM z 0.086205 - 0.0085 (ISIR joint 5 at 0.1915 m above joint 4, here 0.20 m).
    _Inertial(1.6005983, (0.0, 0.0207752, 0.0777054), (0.0088081, 0.0081352, 0.0035971, 0, 0,
                                                       0.0026144)),
    # link 6 (wrist): solid cylinder r = 0.06 m, 0.12 m long, instead of ISIR's 0.03 kg m^2.
    _Inertial(1.4930244, (0.0, -0.0045175, -0.0029532), _cylinder(1.4930244, 0.06, 0.12)),
    # link 7 (flange disc): solid cylinder r = 0.04 m, 0.0316 m long, below the flange.
    _Inertial(0.1086882, (0.0, 0.0, -0.0158147), _cylinder(0.1086882, 0.04, 0.0316)),
)
#: Total mass of the CAD set, base included [kg].
CAD_TOTAL_MASS = _ISIR_BASE.mass + sum(link.mass for link in _ISIR_LINKS)

# Collision capsules per link in the link frame: (from z, to z, radius) [m].  The real
# LWR-4 links are ~0.12-0.14 m across.
_LINK_CAPSULES = (
    (0.0, 0.2005, 0.06),
    (0.0, 0.20, 0.06),
    (0.0, 0.20, 0.06),
    (0.0, 0.20, 0.06),
    (0.0, 0.19, 0.055),
    (0.0, 0.02, 0.055),
)


#: Prefix of every name the arm adds to a spec.
PREFIX = "lwr_"


#: The handles :func:`add_lwr4` returns (the names of what it added).
LWR4Handles = ArmHandles

#: Elbow-up null-space posture [rad]: joints 1, 3, 5, 7 at 0 (joint 1 is aimed at the
#: target by :func:`cmpx.sim.ik.posture_for`), shoulder forward, elbow and wrist bent
#: so the peg points down in the comfortable workspace; every joint at least 28 deg from
#: its hard limit.
ELBOW_UP_POSTURE = np.array([0.0, -0.5, 0.0, 1.6, 0.0, -1.05, 0.0])


def mass_scale(total_mass: float | None) -> float:
    """Factor applied to the CAD masses and inertias.

    Parameters
    ----------
    total_mass : float or None
        The arm's total mass [kg], base included; None keeps the CAD set.

    Returns
    -------
    float
        ``total_mass / CAD_TOTAL_MASS``, or 1 when ``total_mass`` is None.
    """
    return 1.0 if total_mass is None else total_mass / CAD_TOTAL_MASS


def add_lwr4(spec: mujoco.MjSpec, robot: RobotConf, *, parent: mujoco.MjsBody | None = None,
             pos=(0.0, 0.0, 0.0), total_mass: float | None = DATASHEET_MASS,
             prefix: str = PREFIX) -> LWR4Handles:
    """Add the LWR-4 to ``spec``, its base on ``parent`` at ``pos``.

    The spec's compiler must use radians (``spec.compiler.degree = False``), which
    :func:`new_spec` sets.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The spec to add the arm to (its motors and gravity compensation:
        :func:`cmpx.sim.robots.actuate`).
    robot : RobotConf
        The ``robot`` section of the config: ``joint_damping`` [Nm s/rad],
        ``frictionloss`` [Nm] and ``armature`` [kg m^2] of every joint.
    parent : mujoco.MjsBody, optional
        The body the base is welded to; default the world.
    pos : (3,) array_like
        The base's position in ``parent`` [m].
    total_mass : float or None
        Scale the CAD masses and inertias to this total [kg], base included
        (default the datasheet's 16 kg); None keeps the CAD set (13.63 kg).
    prefix : str
        Prefix of every name the arm adds.

    Returns
    -------
    ArmHandles
        The names of the bodies, joints and the flange site.
    """
    n = prefix
    scale = mass_scale(total_mass)
    friction = ROBOT.joint_frictionloss(robot)
    h = LWR4Handles(base=f"{n}base", prefix=n)
    if not isinstance(spec, mujoco.MjSpec):
        raise TypeError("add_lwr4 takes the spec")
    if parent is None:
        parent = spec.worldbody

    base = parent.add_body(name=h.base, pos=list(pos))
    _set_inertial(base, _ISIR_BASE, scale)
    # The base is welded to the world: it only shows; it shares the arm's group so the
    # links never collide with it (adjacent or not).
    base.add_geom(name=f"{n}base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[0.07, 0.055, 0], pos=[0, 0, 0.055], rgba=[0.4, 0.4, 0.4, 1],
                  contype=COLLIDE_ARM, conaffinity=COLLIDE_ENV)

    body = base
    for i in range(NJOINT):
        k = i + 1
        body = body.add_body(name=f"{n}link{k}", pos=[0, 0, JOINT_OFFSETS[i]])
        _set_inertial(body, _ISIR_LINKS[i], scale)
        joint = body.add_joint(
            name=f"{n}joint{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=JOINT_AXES[i].tolist(),
            range=[-JOINT_LIMITS[i], JOINT_LIMITS[i]], damping=robot.joint_damping,
            frictionloss=float(friction[i]), armature=robot.armature,
        )
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        if i < len(_LINK_CAPSULES):
            z0, z1, r = _LINK_CAPSULES[i]
            body.add_geom(name=f"{n}link{k}_geom", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[0, 0, z0, 0, 0, z1], size=[r, 0, 0],
                          rgba=[1.0, 0.45, 0.0, 1] if i % 2 == 0 else [0.9, 0.9, 0.9, 1],
                          contype=COLLIDE_ARM, conaffinity=COLLIDE_ENV)
        else:
            # The flange disc only shows: the tool's geoms cover the space below it.
            body.add_geom(name=f"{n}link{k}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[0.04, 0.0158, 0], pos=[0, 0, -0.0158],
                          rgba=[0.3, 0.3, 0.3, 1], contype=0, conaffinity=0)
        h.links.append(f"{n}link{k}")
        h.joints.append(f"{n}joint{k}")

    h.flange_body = f"{n}link7"
    h.flange_site = f"{n}flange"
    body.add_site(name=h.flange_site, pos=[0, 0, FLANGE_OFFSET], size=[0.01, 0, 0],
                  rgba=[0, 0, 1, 1])
    return h


def build_lwr4_spec(robot: RobotConf, *,
                    total_mass: float | None = DATASHEET_MASS) -> mujoco.MjSpec:
    """A spec with only the arm on the world (no tool, no scene), base at the origin.

    Parameters
    ----------
    robot : RobotConf
        The ``robot`` section of the config (its ``timestep`` too).
    total_mass : float or None
        As for :func:`add_lwr4`.

    Returns
    -------
    mujoco.MjSpec
    """
    spec = new_spec(robot.timestep)
    spec.modelname = "lwr4"
    actuate(spec, robot, ROBOT, add_lwr4(spec, robot, total_mass=total_mass))
    return spec


def dh_flange_pose(q) -> np.ndarray:
    """Flange pose from the standard DH table.

    The DH joint angles are this model's joint angles with no sign change, and the DH
    flange frame is the model's flange site frame (measured: the two agree to 1e-15 at
    random q).

    Parameters
    ----------
    q : (7,) array_like
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (4, 4)
        The homogeneous transform of the flange in the base frame [m].
    """
    T = np.eye(4)
    for theta, d, alpha in zip(np.asarray(q, float), DH_D, DH_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        A = np.array([[ct, -st * ca, st * sa, 0.0],
                      [st, ct * ca, -ct * sa, 0.0],
                      [0.0, sa, ca, d],
                      [0.0, 0.0, 0.0, 1.0]])
        T = T @ A
    return T


def _set_inertial(body: mujoco.MjsBody, inertial: _Inertial, scale: float) -> None:
    body.explicitinertial = True
    body.mass = inertial.mass * scale
    body.ipos = list(inertial.com)
    body.fullinertia = [v * scale for v in inertial.inertia]


ROBOT = RobotModel(name="lwr4", add=add_lwr4, torque_limits=TORQUE_LIMITS,
                   posture=ELBOW_UP_POSTURE)
