"""The Franka Emika Panda arm, built with ``mujoco.MjSpec`` from published numbers.

Kinematics
    Franka's modified (Craig) DH table [1]_: the transform from frame i-1 to frame i
    is Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(q_i) Trans_z(d_i), with

    ========  =========  =======  ===========
    joint     a_{i-1} m  d_i m    alpha_{i-1}
    ========  =========  =======  ===========
    1         0          0.333    0
    2         0          0        -pi/2
    3         0          0.316    pi/2
    4         0.0825     0        pi/2
    5         -0.0825    0.384    -pi/2
    6         0          0        pi/2
    7         0.088      0        pi/2
    flange    0          0.107    0
    ========  =========  =======  ===========

    Each MuJoCo body is link i's DH frame, so the published inertial parameters apply
    unchanged; :func:`dh_flange_pose` evaluates the table and the tests check that the
    flange site agrees with it.  Joint limits, torque limits (87 Nm on joints 1-4,
    12 Nm on 5-7) and velocity limits are Franka's [1]_.

Dynamics
    Masses, centres of mass and inertia tensors (about the centre of mass, in the link
    frame) of links 1-7 are the feasible parameters retrieved by Gaz, Cognetti, Oliva,
    Robuffo Giordano and De Luca [2]_ (their Tables VIII and IX, the p-hat column),
    16.06 kg in all.  Their c_1z is "don't care": link 1 turns about the vertical
    joint 1, so the height of its centre of mass enters neither the inertia about
    joint 1 nor (gravity being compensated) anything else; it is 0 here, as in the
    authors' own code.  The base (link 0) was not identified: it is welded to the
    world, has no mass here and only shows.

Friction
    [2]_ fits each joint's friction with a sigmoid, tau_f = phi_1 / (1 + exp(-phi_2
    (q_dot + phi_3))) - phi_1 / (1 + exp(-phi_2 phi_3)) (:func:`sigmoid_friction`,
    the parameters :data:`FRICTION_PHI`).  MuJoCo has no such passive force; the
    model uses its Coulomb friction loss at the sigmoid's level, phi_1 / 2 per joint
    (:data:`FRICTION_LOSS`, the mean of its two asymptotes), when ``robot.frictionloss``
    is null.  What that leaves out (the sigmoid's smooth rise over ~1 / phi_2 =
    0.06-0.2 rad/s and its offset phi_3) is measured in docs/adding-a-robot.md.

Actuation and gravity
    One ``motor`` per joint (gear 1, torque in Nm) at Franka's torque limits.  Franka's
    controller compensates the arm's own gravity underneath the user's torque command,
    as the LWR-4's does: ``gravcomp`` on the links; the tool's weight stays
    uncompensated.

Collision
    Simple capsules along each link's offsets, in the collision group ``COLLIDE_ARM``
    (:mod:`cmpx.sim.collision_bits`).

References
----------
.. [1] Franka Emika GmbH, *Franka Control Interface documentation*: robot and
   interface specifications (DH parameters, joint position, velocity and torque
   limits).
.. [2] C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano and A. De Luca, "Dynamic
   Identification of the Franka Emika Panda Robot With Retrieval of Feasible
   Parameters Using Penalty-Based Optimization", IEEE Robotics and Automation
   Letters 4(4), 2019, and its supplementary material (Tables I, VIII, IX).
.. [3] Franka Emika GmbH, *Panda* datasheet, technical data: rated payload 3 kg
   (``robot.rated_payload`` in configs/robot/panda.yaml).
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

#: Modified DH table, per joint: a_{i-1} [m], d_i [m], alpha_{i-1} [rad].
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])
#: Frame 7 -> flange along z_7 [m].
FLANGE_D = 0.107

#: Joint limits [rad] (lower, upper).
JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Maximum joint torques [Nm].
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Maximum joint velocities [rad/s].  Not enforced by the model.
VELOCITY_LIMITS = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])


@dataclass(frozen=True)
class _Inertial:
    """A link's inertial parameters in its DH frame: kg, m, kg m^2."""

    mass: float
    com: tuple[float, float, float]
    # About the centre of mass, link-frame axes: ixx, ixy, ixz, iyy, iyz, izz
    # (the order of the published table).
    inertia: tuple[float, float, float, float, float, float]


#: Links 1-7 as published in [2] (Tables VIII and IX, p-hat); c_1z "don't care" -> 0.
LINKS = (
    _Inertial(4.970684, (3.875e-03, 2.081e-03, 0.0),
              (7.0337e-01, -1.3900e-04, 6.7720e-03, 7.0661e-01, 1.9169e-02, 9.1170e-03)),
    _Inertial(0.646926, (-3.141e-03, -2.872e-02, 3.495e-03),
              (7.9620e-03, -3.9250e-03, 1.0254e-02, 2.8110e-02, 7.0400e-04, 2.5995e-02)),
    _Inertial(3.228604, (2.7518e-02, 3.9252e-02, -6.6502e-02),
              (3.7242e-02, -4.7610e-03, -1.1396e-02, 3.6155e-02, -1.2805e-02, 1.0830e-02)),
    _Inertial(3.587895, (-5.317e-02, 1.04419e-01, 2.7454e-02),
              (2.5853e-02, 7.7960e-03, -1.3320e-03, 1.9552e-02, 8.6410e-03, 2.8323e-02)),
    _Inertial(1.225946, (-1.1953e-02, 4.1065e-02, -3.8437e-02),
              (3.5549e-02, -2.1170e-03, -4.0370e-03, 2.9474e-02, 2.2900e-04, 8.6270e-03)),
    _Inertial(1.666555, (6.0149e-02, -1.4117e-02, -1.0517e-02),
              (1.9640e-03, 1.0900e-04, -1.1580e-03, 4.3540e-03, 3.4100e-04, 5.4330e-03)),
    _Inertial(7.35522e-01, (1.0517e-02, -4.252e-03, 6.1597e-02),
              (1.2516e-02, -4.2800e-04, -1.1960e-03, 1.0027e-02, -7.4100e-04, 4.8150e-03)),
)
#: Total mass of links 1-7 [kg].
TOTAL_MASS = sum(link.mass for link in LINKS)

#: The friction sigmoid of [2] (Table I), rows phi_1 [Nm], phi_2 [s/rad], phi_3 [rad/s].
FRICTION_PHI = np.array([
    [5.4615e-01, 0.87224, 6.4068e-01, 1.2794e+00, 8.3904e-01, 3.0301e-01, 5.6489e-01],
    [5.1181e+00, 9.0657e+00, 1.0136e+01, 5.5903e+00, 8.3469e+00, 1.7133e+01, 1.0336e+01],
    [3.9533e-02, 2.5882e-02, -4.6070e-02, 3.6194e-02, 2.6226e-02, -2.1047e-02, 3.5526e-03],
])
#: The Coulomb friction loss that stands for the sigmoid [Nm]: phi_1 / 2, the mean
#: magnitude of its two asymptotes.
FRICTION_LOSS = FRICTION_PHI[0] / 2

#: Null-space posture [rad]: Franka's "ready" pose (0, -pi/4, 0, -3 pi/4, 0, pi/2, pi/4)
#: with the shoulder raised and the wrist bent further, so the peg points down over the
#: table, and joint 7 at -pi/4.
POSTURE = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, -0.785])
#: The tool is mounted on the flange turned by this angle about the flange's z axis
#: [rad] (as Franka's hand is, by -pi/4): with it the scene's peg-down orientation
#: (cmpx.sim.tool.PEG_DOWN_QUAT) lies at joint 7 ~ -pi/4, mid-range; on the bare
#: flange it would need joint 7 at +-pi, beyond its limits.
TOOL_MOUNT_ANGLE = -3 * np.pi / 4

#: Collision capsule radius per link [m] (the Panda's links are ~0.11-0.13 m across).
_RADIUS = (0.06, 0.06, 0.06, 0.06, 0.055, 0.05, 0.045)

#: Prefix of every name the arm adds to a spec.
PREFIX = "panda_"


def _dh_frame(i: int) -> tuple[list[float], list[float]]:
    """Body i's position and quaternion in body i-1: Rot_x(alpha) Trans_x(a) Trans_z(d)
    (Rot_z(q) is the joint)."""
    a, d, alpha = DH_A[i], DH_D[i], DH_ALPHA[i]
    pos = [a, -np.sin(alpha) * d, np.cos(alpha) * d]
    quat = [np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0]
    return pos, quat


def add_panda(spec: mujoco.MjSpec, robot: RobotConf, *, parent: mujoco.MjsBody | None = None,
              pos=(0.0, 0.0, 0.0), prefix: str = PREFIX) -> ArmHandles:
    """Add the Panda to ``spec``, its base on ``parent`` at ``pos``.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The spec (compiler in radians, :func:`cmpx.sim.robots.new_spec`).
    robot : RobotConf
        ``joint_damping`` [Nm s/rad], ``frictionloss`` [Nm] (null: :data:`FRICTION_LOSS`
        per joint) and ``armature`` [kg m^2]; the motors and the links' ``gravcomp``
        are added by :func:`cmpx.sim.robots.actuate`.
    parent : mujoco.MjsBody, optional
        The body the base is welded to; default the world.
    pos : (3,) array_like
        The base's position in ``parent`` [m].
    prefix : str
        Prefix of every name the arm adds.

    Returns
    -------
    ArmHandles
    """
    n = prefix
    friction = ROBOT.joint_frictionloss(robot)
    h = ArmHandles(base=f"{n}base", prefix=n)
    if parent is None:
        parent = spec.worldbody
    base = parent.add_body(name=h.base, pos=list(pos))
    # Link 0 was not identified; welded to the world, it only shows.
    base.add_geom(name=f"{n}base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[0.08, 0.07, 0], pos=[0, 0, 0.07], rgba=[0.9, 0.9, 0.9, 1], density=0.0,
                  contype=COLLIDE_ARM, conaffinity=COLLIDE_ENV)
    body = base
    for i in range(NJOINT):
        k = i + 1
        p, q = _dh_frame(i)
        body = body.add_body(name=f"{n}link{k}", pos=p, quat=q)
        link = LINKS[i]
        body.explicitinertial = True
        body.mass = link.mass
        body.ipos = list(link.com)
        ixx, ixy, ixz, iyy, iyz, izz = link.inertia
        body.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]
        joint = body.add_joint(
            name=f"{n}joint{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
            range=[JOINT_LOWER[i], JOINT_UPPER[i]], damping=robot.joint_damping,
            frictionloss=float(friction[i]), armature=robot.armature,
        )
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        # A capsule from this frame's origin to the next one's (link 1: down to the base).
        if k == 1:
            end = [0.0, 0.0, -DH_D[0] + 0.14]
        elif k < NJOINT:
            end = _dh_frame(k)[0]
        else:
            end = [0.0, 0.0, FLANGE_D - 0.01]
        if np.linalg.norm(end) > 1e-9:
            body.add_geom(name=f"{n}link{k}_geom", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[0, 0, 0, *end], size=[_RADIUS[i], 0, 0], density=0.0,
                          rgba=[0.95, 0.95, 0.95, 1] if i % 2 == 0 else [0.3, 0.3, 0.3, 1],
                          contype=COLLIDE_ARM, conaffinity=COLLIDE_ENV)
        else:
            # Joints 5 and 6 share an origin: a sphere at the wrist.
            body.add_geom(name=f"{n}link{k}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[_RADIUS[i], 0, 0], density=0.0, rgba=[0.3, 0.3, 0.3, 1],
                          contype=COLLIDE_ARM, conaffinity=COLLIDE_ENV)
        h.links.append(f"{n}link{k}")
        h.joints.append(f"{n}joint{k}")
    h.flange_site = f"{n}flange"
    body.add_site(name=h.flange_site, pos=[0, 0, FLANGE_D], size=[0.01, 0, 0],
                  rgba=[0, 0, 1, 1])
    # The tool mount: the flange frame turned by TOOL_MOUNT_ANGLE about its z axis.
    half = TOOL_MOUNT_ANGLE / 2
    mount = body.add_body(name=f"{n}tool_mount", pos=[0, 0, FLANGE_D],
                          quat=[np.cos(half), 0, 0, np.sin(half)])
    h.flange_body = mount.name
    return h


def build_panda_spec(robot: RobotConf) -> mujoco.MjSpec:
    """A spec with only the arm on the world (no tool, no scene), base at the origin.

    Parameters
    ----------
    robot : RobotConf
        The Panda's ``robot`` section (its ``timestep`` too).

    Returns
    -------
    mujoco.MjSpec
    """
    spec = new_spec(robot.timestep)
    spec.modelname = "panda"
    actuate(spec, robot, ROBOT, add_panda(spec, robot))
    return spec


def dh_flange_pose(q) -> np.ndarray:
    """Flange pose from the modified DH table.

    Parameters
    ----------
    q : (7,) array_like
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (4, 4)
        The homogeneous transform of the flange in the base frame [m].
    """
    def craig(a, d, alpha, theta):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        return np.array([[ct, -st, 0.0, a],
                         [st * ca, ct * ca, -sa, -sa * d],
                         [st * sa, ct * sa, ca, ca * d],
                         [0.0, 0.0, 0.0, 1.0]])

    T = np.eye(4)
    for a, d, alpha, theta in zip(DH_A, DH_D, DH_ALPHA, np.asarray(q, float), strict=True):
        T = T @ craig(a, d, alpha, theta)
    return T @ craig(0.0, FLANGE_D, 0.0, 0.0)


def sigmoid_friction(q_dot) -> np.ndarray:
    """The joint friction torque of [2]: phi_1 / (1 + exp(-phi_2 (q_dot + phi_3)))
    - phi_1 / (1 + exp(-phi_2 phi_3)).

    Parameters
    ----------
    q_dot : (..., 7) array_like
        Joint velocities [rad/s].

    Returns
    -------
    ndarray, shape (..., 7)
        The torque the friction takes from the motors [Nm] (opposing the motion; 0 at
        rest).
    """
    from scipy.special import expit  # the logistic 1 / (1 + e^-x), without overflow

    phi1, phi2, phi3 = FRICTION_PHI
    q_dot = np.asarray(q_dot, dtype=float)
    return phi1 * expit(phi2 * (q_dot + phi3)) - phi1 * expit(phi2 * phi3)


ROBOT = RobotModel(name="panda", add=add_panda, torque_limits=TORQUE_LIMITS, posture=POSTURE,
                   frictionloss=FRICTION_LOSS)
