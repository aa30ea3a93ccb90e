"""Which arm a database was learned on: the robot's name, its joints and a
fingerprint of its kinematic and inertial model.

A torque primitive (eq 12) is the feedforward torque one arm needs to follow
one path with one tool; on another arm it is a wrong guess, often worse than
zero (a Panda's TPs on the LWR-4 started at e_p 54-56, worse than zero TPs,
and 2 of 3 holes of ``experiment=quick`` did not converge).  The
database header therefore records :func:`robot_identity` and ``cmpx loo``,
``expand`` and ``rl rl.init=database`` refuse a database of another robot
(:func:`cmpx.seeding.load_database`).

An arm from a model file (``robot=mjcf``) is fingerprinted the same way, so an
arm written by ``cmpx export-robot`` and read back has its built-in's
fingerprint (its name differs: another ``robot.name`` is still another robot
to :func:`cmpx.seeding.check_robot`).

The fingerprint (:func:`model_fingerprint`) is the SHA-256 of the arm alone
(:func:`arm_model`: the robot's model function and its motors on an empty world,
no tool, no task) as MuJoCo compiles it: the kinematic tree, each body's
position, orientation, mass, centre of mass and inertia tensor, each joint's
type, position, axis and range.  Joint damping, friction loss, armature,
gravity compensation and the time step are left out.  They are ``robot``
config keys that a user sweeps on the same arm (a robustness study seeds runs
at other frictions from one database; that is an experiment, not a mistake),
and they change how well a TP fits, not which arm it was learned on. They are
recorded in the header's ``robot.config``, not compared.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.sim.robots import add_arm, new_spec, robot_model

if TYPE_CHECKING:
    from cmpx.config import RobotConf

#: The recipe of :func:`model_fingerprint`; a database records it with its
#: fingerprint, and only fingerprints of the same recipe are compared.
FINGERPRINT_VERSION = 1

#: The grid every value is rounded to before hashing, per kind of quantity, in SI
#: units (m, rad, kg, kg m^2; rotation-matrix entries and axis components are
#: unitless).  A fixed grid and not a number of significant digits: a product of
#: inertia or a rotation-matrix entry that is zero by construction comes out of
#: the compiler as +-1e-17 or so, whose "significant digits" are noise.  The
#: grid is 6 or more orders of magnitude finer than anything a robot description
#: states (datasheets and CAD give mm, g and 1e-6 kg m^2), and 6 or more orders
#: coarser than how compiled values differ between x86-64 CPUs and builds (a few
#: ulp, ~1e-16 relative: FMA, SIMD sin/cos in numpy, MuJoCo's iterative
#: eigendecomposition of a full inertia tensor), so the same arm hashes the same
#: everywhere; a value would have to lie within 1e-16 of the middle between two
#: grid points to round differently.
QUANTA = {"length": 1e-9, "angle": 1e-9, "unitless": 1e-9, "mass": 1e-9, "inertia": 1e-12}


def arm_model(robot: RobotConf) -> mujoco.MjModel:
    """The arm alone, compiled: the robot's model function and its motors on an
    empty world (as :func:`cmpx.sim.scene.build_scene` adds it, without the
    scene, the tool or the task).

    Parameters
    ----------
    robot : RobotConf
        The config's ``robot`` section.

    Returns
    -------
    mujoco.MjModel
        ~2 ms to build.
    """
    spec = new_spec(robot.timestep)
    spec.modelname = robot.name
    add_arm(spec, robot)
    return spec.compile()


def _rotation(quats: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (n, 4) (w, x, y, z): the
    same for q and -q, which the compiler may return for the same frame."""
    out = np.empty((len(quats), 9))
    for k, q in enumerate(quats):
        mujoco.mju_quat2Mat(out[k], q)
    return out.reshape(-1, 3, 3)


def _features(model: mujoco.MjModel) -> dict[str, tuple[str, np.ndarray]]:
    """What the fingerprint covers: name -> (kind of quantity or "int", values).

    Every body but the world: parent, position and orientation in its parent
    (rotation matrix), mass, centre of mass and the inertia tensor about it in
    the body frame, (3, 3) kg m^2 (rebuilt from the compiler's principal moments
    and axes, which are not unique when two moments are equal).  Every joint:
    body, type, position and axis in its body, limited, range.
    """
    bodies = slice(1, model.nbody)
    principal = _rotation(model.body_iquat[bodies])
    inertia = principal @ (model.body_inertia[bodies][:, :, None] * principal.transpose(0, 2, 1))
    return {
        "body_parent": ("int", model.body_parentid[bodies]),
        "body_pos": ("length", model.body_pos[bodies]),
        "body_rot": ("unitless", _rotation(model.body_quat[bodies])),
        "body_mass": ("mass", model.body_mass[bodies]),
        "body_com": ("length", model.body_ipos[bodies]),
        "body_inertia": ("inertia", inertia),
        "joint_body": ("int", model.jnt_bodyid),
        "joint_type": ("int", model.jnt_type),
        "joint_pos": ("length", model.jnt_pos),
        "joint_axis": ("unitless", model.jnt_axis),
        "joint_limited": ("int", model.jnt_limited),
        # radians for hinges, metres for slides: the same grid
        "joint_range": ("angle", model.jnt_range),
    }


def _quantise(kind: str, values: np.ndarray) -> list:
    """``values`` on the grid of :data:`QUANTA` as nested lists of Python ints."""
    a = np.asarray(values)
    if kind == "int":
        return a.astype(np.int64).tolist()
    # + 0 turns a rounded -0.0 into 0 before the int conversion (no effect on ints)
    return (np.rint(a / QUANTA[kind]) + 0).astype(np.int64).tolist()


def model_fingerprint(model: mujoco.MjModel) -> str:
    """The SHA-256 of a compiled model's kinematics and inertias (:func:`_features`).

    Parameters
    ----------
    model : mujoco.MjModel
        Normally :func:`arm_model`.

    Returns
    -------
    str
        64 hex digits.  The hashed text is canonical JSON of the recipe version,
        :data:`QUANTA` and every feature on its grid, so changing either changes
        the fingerprint.
    """
    payload = {
        "version": FINGERPRINT_VERSION,
        "quanta": QUANTA,
        "features": {name: _quantise(kind, v) for name, (kind, v) in _features(model).items()},
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def robot_fingerprint(robot: RobotConf) -> str:
    """:func:`model_fingerprint` of :func:`arm_model` (64 hex digits)."""
    return model_fingerprint(arm_model(robot))


def robot_identity(robot: RobotConf) -> dict:
    """The ``robot`` record of a database header.

    Parameters
    ----------
    robot : RobotConf
        The run's ``robot`` section.

    Returns
    -------
    dict
        ``name`` (``robot.name``), ``n_joints``, ``fingerprint``
        (:func:`robot_fingerprint`), ``fingerprint_version``
        (:data:`FINGERPRINT_VERSION`): compared on load; ``config``: the rest of
        the ``robot`` section (module, joint damping [Nm s/rad], friction loss
        [Nm] or null for the robot's own, armature [kg m^2], gravcomp, time step
        [s], rated payload [kg]; an arm from a model file's ``file``, ``flange``,
        ``joints``, ``torque_limits`` and ``posture`` where they are set),
        recorded only. The model file's keys left null are not recorded, so
        that a built-in arm's record is what it was before they existed.
    """
    config = dataclasses.asdict(robot)
    config.pop("name", None)
    for key in getattr(robot, "FILE_KEYS", ()):
        if config.get(key) is None:
            config.pop(key, None)
    return {
        "name": robot.name,
        "n_joints": robot_model(robot).n_joints,
        "fingerprint": robot_fingerprint(robot),
        "fingerprint_version": FINGERPRINT_VERSION,
        "config": config,
    }
