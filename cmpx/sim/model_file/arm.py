"""An arm from a model file, made ready for the scene: its joints, its flange, its
motors' torque limits, its posture, and the spec the scene attaches.

The choices (each a ``robot`` key when the file's default is not wanted):

* **The flange** (``robot.flange``): the body or site the tool attaches to. Default:
  the first joint-less child body of the last arm link, else that link. The last
  arm link is the end of the longest chain of hinge joints from the base, not
  counting joints that an equality couples to another (a mimic gripper's). A
  site is given a joint-less, massless body at its frame for the tool.
* **The joints** (``robot.joints``): the hinges on the way from the base to the
  flange, in that order; at least :data:`MIN_HINGES`. Every other joint of the
  arm (a gripper's fingers, a free joint of the base) is removed, so its bodies
  stay where the file puts them at zero and move with their link, after the
  equalities (a URDF ``<mimic>``) are deleted.
* **The motors**: the file's actuators are all replaced by one torque motor per
  arm joint (:func:`cmpx.sim.robots.actuate`), limited by the file's motor's
  ``ctrlrange`` times its gear, else the actuator's ``forcerange``, else the
  joint's actuator force range (a URDF ``<limit effort>``), or
  ``robot.torque_limits``.
* **The posture** (``robot.posture``): the keyframe :data:`POSTURE_KEY` (else the
  file's first one), else the middle of each joint's range (0 for a continuous
  joint), clipped into the limits.
* **Damping, friction loss, armature**: the file's per joint, or
  ``robot.joint_damping``, ``robot.frictionloss``, ``robot.armature`` on every
  joint.
* **Collisions**: a geom the file lets collide is put in the arm's group
  (:data:`cmpx.sim.collision_bits.COLLIDE_ARM`, touching the environment only:
  no self-contacts at the start pose); a visual geom stays visual.
* **Gravity compensation**: on every moving body with mass (:attr:`FileArm.links`),
  as on the built-in arms.

A link (its joint's body and the fixed bodies it carries) lighter than
:data:`MIN_LINK_MASS` is bad input: a placeholder inertial, not a link.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from cmpx.errors import ConfigError
from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV
from cmpx.sim.model_file.read import ModelFile, ModelFileError, read_model_file
from cmpx.sim.robots import ArmHandles

if TYPE_CHECKING:
    from cmpx.config import RobotConf

#: The fewest hinges from the base to the flange: the task is a 6-D pose.
MIN_HINGES = 6
#: The lightest link [kg] (1 g): lighter is a placeholder inertial.
MIN_LINK_MASS = 1e-3
#: The keyframe that gives the default posture, when the file has one of that name.
POSTURE_KEY = "home"
#: The custom numeric that states the rated payload [kg] (``cmpx export-robot`` writes it).
PAYLOAD_NUMERIC = "rated_payload"
#: The prefix of every name the arm brings into the scene (no clash with the scene's).
PREFIX = "arm_"
#: The spec's lists that refer to joints or bodies and are not the arm's: deleted.
_DROPPED = ("equalities", "actuators", "tendons", "sensors", "excludes", "pairs", "keys",
            "numerics", "texts", "tuples")


@dataclass(frozen=True)
class FileArm:
    """The arm a model file holds, as ``robot=mjcf`` uses it (names as in the file).

    Attributes
    ----------
    path : Path
        The file.
    base : str
        The world's child body that holds the arm; the rest of the world is dropped.
    joints : tuple of str, length n
        The arm's hinges, base to flange.
    links : tuple of str
        Every body with mass that moves with the joints (gravity-compensated).
    flange_body : str
        The body the tool attaches to (added at :attr:`mount` when the flange is a site).
    flange_site : str
        The flange site, or ``""`` when the flange is a body.
    mount : tuple or None
        ``(parent body, pos (3,), quat (4,))`` of the body added at a site flange.
    removed : tuple of str
        The file's other joints, removed.
    torque_limits, posture, damping, frictionloss, armature : ndarray, shape (n,)
        Nm, rad, Nm s/rad, Nm, kg m^2.
    rated_payload : float or None
        [kg], the file's ``<numeric name="rated_payload">`` (:data:`PAYLOAD_NUMERIC`).
    """

    path: Path
    base: str
    joints: tuple[str, ...]
    links: tuple[str, ...]
    flange_body: str
    flange_site: str
    mount: tuple | None
    removed: tuple[str, ...]
    torque_limits: np.ndarray
    posture: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray
    armature: np.ndarray
    rated_payload: float | None = None


def load_arm(robot: RobotConf) -> FileArm:
    """The arm of ``robot.file``, checked (cached while the file is unchanged).

    Parameters
    ----------
    robot : RobotConf
        ``file``, ``flange``, ``joints``, ``torque_limits``, ``posture``,
        ``joint_damping``, ``frictionloss``, ``armature``.

    Returns
    -------
    FileArm

    Raises
    ------
    ConfigError
        One line naming the key: ``robot.file`` (the file cannot be read, no chain
        of hinges, a link under 1 g, what MuJoCo's compiler rejects),
        ``robot.flange``, ``robot.joints``, ``robot.torque_limits``, ``robot.posture``.
    """
    path = Path(str(robot.file)).expanduser().absolute()
    try:
        stat = path.stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = None
    opt = lambda v: None if v is None else tuple(v)  # noqa: E731  (lists are unhashable)
    return _load(str(path), stamp, robot.flange, opt(robot.joints), opt(robot.torque_limits),
                 opt(robot.posture), robot.joint_damping, robot.frictionloss, robot.armature)


@functools.lru_cache(maxsize=8)
def _load(path, stamp, flange, joints, torque_limits, posture, damping, friction,
          armature) -> FileArm:
    try:
        mf = read_model_file(path)
    except ModelFileError as exc:
        raise ConfigError("robot.file", str(exc)) from None
    spec = mf.spec
    coupled = _coupled_joints(spec)
    flange_body, flange_site, mount = _flange(mf, flange, coupled)
    chain = _path_to(spec.body(flange_body if mount is None else mount[0]))
    arm_joints = _arm_joints(mf, chain, joints, coupled, flange)
    base = chain[0]
    removed = tuple(j.name for j in base.find_all(mujoco.mjtObj.mjOBJ_JOINT)
                    if j.name not in arm_joints)
    n = len(arm_joints)
    file_joints = [spec.joint(j) for j in arm_joints]

    def per_joint(value, attribute):
        if value is not None:
            return np.full(n, float(value))
        # damping is MuJoCo's polynomial (linear term first): the linear term is the key's
        return np.array([float(np.atleast_1d(getattr(j, attribute))[0]) for j in file_joints])

    arm = FileArm(
        path=mf.path, base=base.name, joints=arm_joints, links=(), flange_body=flange_body,
        flange_site=flange_site, mount=mount, removed=removed,
        torque_limits=_torque_limits(mf, arm_joints, torque_limits),
        posture=_posture(mf, arm_joints, posture),
        damping=per_joint(damping, "damping"), frictionloss=per_joint(friction, "frictionloss"),
        armature=per_joint(armature, "armature"),
        rated_payload=next((float(v.data[0]) for v in spec.numerics
                            if v.name == PAYLOAD_NUMERIC and len(v.data)), None))
    model = _check_links(arm)
    # gravity compensation on every moving body with mass (on a massless one it means nothing)
    moves = np.zeros(model.nbody, dtype=bool)
    for b in range(1, model.nbody):  # parents come first
        moves[b] = model.body_dofnum[b] > 0 or moves[model.body_parentid[b]]
    links = tuple(model.body(b).name for b in range(model.nbody)
                  if moves[b] and model.body_mass[b] > 0)
    return dataclasses.replace(arm, links=links)


def _coupled_joints(spec: mujoco.MjSpec) -> set[str]:
    """Joints an equality ties to another (a URDF ``<mimic>``): a gripper's, not the arm's."""
    out = set()
    for eq in spec.equalities:
        if eq.type == mujoco.mjtEq.mjEQ_JOINT:
            out |= {eq.name1, eq.name2} - {""}
    return out


def _hinges(body: mujoco.MjsBody, coupled: set[str]) -> list[str]:
    return [j.name for j in body.joints
            if j.type == mujoco.mjtJoint.mjJNT_HINGE and j.name not in coupled]


def _path_to(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    """The bodies from the world's child down to ``body``."""
    path = []
    while body is not None and body.name != "world":
        path.append(body)
        body = body.parent
    return path[::-1]


def _flange(mf: ModelFile, named: str | None, coupled: set[str]):
    """(flange body, flange site, mount) for ``robot.flange`` or the default."""
    spec = mf.spec
    if named is not None:
        if spec.body(named) is not None:
            return named, "", None
        site = spec.site(named)
        if site is None:
            raise ConfigError("robot.flange", f"{mf.path} has no body or site '{named}'")
        return f"{named}_tool", named, (site.parent.name, np.array(site.pos, dtype=float),
                                        np.array(site.quat, dtype=float))
    best, depth = None, 0
    for body in spec.bodies:
        if not _hinges(body, coupled):
            continue
        count = sum(len(_hinges(b, coupled)) for b in _path_to(body))
        if count > depth:
            best, depth = body, count
    if best is None:
        raise ConfigError("robot.file", f"{mf.path}: has no hinge joint")
    for child in best.bodies:
        if not child.joints:
            return child.name, "", None
    return best.name, "", None


def _arm_joints(mf: ModelFile, chain, given, coupled: set[str], flange) -> tuple[str, ...]:
    """The hinges base -> flange, or ``robot.joints`` checked against them."""
    hinges = [name for body in chain for name in _hinges(body, coupled)]
    where = f"{mf.path}: from the base '{chain[0].name}' to the flange '{chain[-1].name}'"
    if given is None:
        if len(hinges) < MIN_HINGES:
            raise ConfigError("robot.file", f"{where} there is no chain of >= {MIN_HINGES} "
                              f"hinge joints, only {len(hinges)} ({', '.join(hinges)})")
        if any(not name for name in hinges):
            raise ConfigError("robot.file", f"{where}: an arm joint has no name")
        return tuple(hinges)
    on_path = [j.name for body in chain for j in body.joints]
    for name in given:
        joint = mf.spec.joint(name)
        if joint is None or name not in on_path:
            raise ConfigError("robot.joints", f"'{name}' is not a joint {where} "
                              f"(those are: {', '.join(on_path)})")
        if joint.type != mujoco.mjtJoint.mjJNT_HINGE:
            raise ConfigError("robot.joints", f"'{name}' of {mf.path} is not a hinge")
    if list(given) != [n for n in on_path if n in given] or len(set(given)) != len(given):
        raise ConfigError("robot.joints", f"must be in chain order, each once: {list(given)}")
    if len(given) < MIN_HINGES:
        raise ConfigError("robot.joints", f"{len(given)} joints: at least {MIN_HINGES} hinges "
                          "are needed to hold the tool's pose")
    return tuple(given)


def _torque_limits(mf: ModelFile, joints, given) -> np.ndarray:
    """Each joint's motor limit [Nm]: given, or the file's (module docstring)."""
    n = len(joints)
    if given is not None:
        limits = np.asarray(given, dtype=float)
        if limits.shape != (n,) or not np.all(limits > 0):
            raise ConfigError("robot.torque_limits", f"must be {n} positive values (Nm), one "
                              f"per joint of {', '.join(joints)}, got {list(given)}")
        return limits
    found = {}
    for act in mf.spec.actuators:
        if act.trntype != mujoco.mjtTrn.mjTRN_JOINT or act.target not in joints:
            continue
        motor = act.gaintype == mujoco.mjtGain.mjGAIN_FIXED and \
            act.biastype == mujoco.mjtBias.mjBIAS_NONE
        if motor and _limited(act.ctrllimited, act.ctrlrange):
            found[act.target] = abs(act.gear[0]) * np.abs(act.ctrlrange).max()
        elif _limited(act.forcelimited, act.forcerange):
            found[act.target] = np.abs(act.forcerange).max()
    for name in joints:
        joint = mf.spec.joint(name)
        if name not in found and _limited(joint.actfrclimited, joint.actfrcrange):
            found[name] = np.abs(joint.actfrcrange).max()
        if name not in found and mf.efforts.get(name, 0.0) > 0:
            found[name] = mf.efforts[name]
    missing = [name for name in joints if not found.get(name)]
    if missing:
        raise ConfigError("robot.torque_limits", f"{mf.path} gives no torque limit for "
                          f"{', '.join(missing)} (no motor ctrlrange, forcerange or effort): "
                          f"give robot.torque_limits, {n} values in Nm")
    return np.array([float(found[name]) for name in joints])


def _limited(flag, limits) -> bool:
    """Whether a range applies: limited true, or auto (autolimits) with a range given."""
    return flag != mujoco.mjtLimited.mjLIMITED_FALSE and limits[1] > limits[0]


def _posture(mf: ModelFile, joints, given) -> np.ndarray:
    """The null-space posture [rad]: given, a keyframe's, or mid-range."""
    spec, n = mf.spec, len(joints)
    if given is not None:
        if len(given) != n:
            raise ConfigError("robot.posture", f"must be {n} angles (rad), one per joint of "
                              f"{', '.join(joints)}, got {list(given)}")
        return np.asarray(given, dtype=float)
    ranges = [spec.joint(j).range if _limited(spec.joint(j).limited, spec.joint(j).range)
              else None for j in joints]
    keys = sorted(spec.keys, key=lambda k: k.name != POSTURE_KEY)
    address, size = {}, {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}
    nq = 0
    for body in spec.bodies:  # tree order, as the compiler lays out qpos
        for joint in body.joints:
            address[joint.name] = nq
            nq += size.get(joint.type, 1)
    if keys and len(keys[0].qpos) == nq:
        posture = np.array([keys[0].qpos[address[j]] for j in joints], dtype=float)
    else:
        posture = np.array([0.0 if r is None else 0.5 * (r[0] + r[1]) for r in ranges])
    for k, r in enumerate(ranges):
        if r is not None:
            posture[k] = np.clip(posture[k], r[0], r[1])
    return posture


def arm_spec(arm: FileArm) -> mujoco.MjSpec:
    """The file read again with only the arm in it, ready to attach (names unprefixed).

    Parameters
    ----------
    arm : FileArm

    Returns
    -------
    mujoco.MjSpec
        The arm's base on the world; its other joints, its actuators, equalities,
        tendons, sensors, contact pairs, keyframes and custom data deleted, and
        the world's other children; the arm's joints at the arm's damping,
        friction loss and armature; collision bits set; the mount body added.
    """
    spec = read_model_file(arm.path).spec
    spec.compiler.fusestatic = False  # a fused flange would leave nothing to attach to
    for kind in _DROPPED:
        for element in list(getattr(spec, kind)):
            spec.delete(element)
    for name in arm.removed:
        spec.delete(spec.joint(name))
    world = spec.worldbody
    for element in [*world.bodies, *world.geoms, *world.sites, *world.lights, *world.cameras]:
        if getattr(element, "name", None) != arm.base or not isinstance(element,
                                                                         mujoco.MjsBody):
            spec.delete(element)
    for k, name in enumerate(arm.joints):
        joint = spec.joint(name)
        joint.damping = [float(arm.damping[k]), *joint.damping[1:]]
        joint.frictionloss = float(arm.frictionloss[k])
        joint.armature = float(arm.armature[k])
    for geom in spec.body(arm.base).find_all(mujoco.mjtObj.mjOBJ_GEOM):
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = COLLIDE_ARM, COLLIDE_ENV
    for body in spec.body(arm.base).find_all(mujoco.mjtObj.mjOBJ_BODY):
        body.gravcomp = 0.0  # set on the links by cmpx.sim.robots.actuate
    if arm.mount is not None:
        parent, pos, quat = arm.mount
        spec.body(parent).add_body(name=arm.flange_body, pos=pos.tolist(), quat=quat.tolist())
    return spec


def _check_links(arm: FileArm) -> mujoco.MjModel:
    """Compile the arm alone: what MuJoCo rejects, and links under 1 g, are bad input;
    the compiled arm."""
    try:
        model = arm_spec(arm).compile()
    except ModelFileError as exc:
        raise ConfigError("robot.file", str(exc)) from None
    except Exception as exc:  # MuJoCo's compiler: a mesh, an inertia, a name
        reason = " ".join(str(exc).split())
        raise ConfigError("robot.file", f"{arm.path}: MuJoCo cannot compile the arm: "
                          f"{reason}") from None
    joint_bodies = {int(model.jnt_bodyid[model.joint(j).id]) for j in arm.joints}
    for name in arm.joints:
        body = int(model.jnt_bodyid[model.joint(name).id])
        group, mass = [body], 0.0
        while group:  # the joint's body and the fixed bodies it carries
            b = group.pop()
            mass += float(model.body_mass[b])
            group += [c for c in range(model.nbody) if model.body_parentid[c] == b
                      and c != b and c not in joint_bodies]
        if mass < MIN_LINK_MASS:
            raise ConfigError("robot.file", f"{arm.path}: the link of joint '{name}' "
                              f"({model.body(body).name}) weighs {mass:.3g} kg, under "
                              f"{MIN_LINK_MASS * 1e3:g} g: a placeholder inertial, not a link")
    return model


def add_file_arm(spec: mujoco.MjSpec, robot: RobotConf, *, arm: FileArm) -> ArmHandles:
    """Attach the arm to ``spec``'s world, its names prefixed with :data:`PREFIX`.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The scene's (or an empty one, :func:`cmpx.sim.robots.new_spec`); its
        options are given to the arm's spec first, so that attaching changes none.
    robot : RobotConf
        Unused: :func:`load_arm` read it.
    arm : FileArm

    Returns
    -------
    ArmHandles
    """
    child = arm_spec(arm)
    for name in dir(spec.option):
        if not name.startswith("_"):
            setattr(child.option, name, getattr(spec.option, name))
    spec.attach(child, prefix=PREFIX, frame=spec.worldbody.add_frame())
    p = PREFIX
    return ArmHandles(base=p + arm.base, prefix=p, links=[p + b for b in arm.links],
                      joints=[p + j for j in arm.joints],
                      flange_site=p + arm.flange_site if arm.flange_site else "",
                      flange_body=p + arm.flange_body)
