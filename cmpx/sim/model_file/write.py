"""An arm's spec written as an MJCF file, every number at full precision, and checked.

MuJoCo's own writer (``MjSpec.to_xml``) keeps about 6 significant digits and
writes what the compiler made of a value rather than the value (a capsule's
``fromto`` as a position and quaternion, a full inertia tensor as its principal
moments and axes): measured on the built-in arms, a round trip through it moves
link masses by up to 5e-6 kg, inertias by up to 4e-7 kg m^2 and the LWR-4's
joint ranges by 5e-6 rad. This writer writes each attribute the spec holds as
Python's shortest exact text of the float (``repr``), and only the attributes
that differ from MuJoCo's defaults, so that the file parses back into the same
spec; :func:`check_round_trip` then compiles both and compares every array of
the bodies, joints, dofs, geoms, sites, actuators and meshes exactly, and a
difference is an error, not a file that is nearly right.

What it writes: the compiler's angle unit and autolimits, the time step and
integrator, the meshes (their files copied into a folder beside the XML), the
body tree with inertials, joints, geoms and sites, torque motors, and keyframes.
A spec with anything else that changes the compiled arm (a general actuator, an
orientation given as Euler angles) fails the round trip and is named.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

_FRESH = mujoco.MjSpec()
#: MuJoCo's default of every element kind: an attribute equal to it is not written.
_DEFAULTS = {
    "body": _FRESH.worldbody.add_body(),
    "joint": _FRESH.worldbody.add_body().add_joint(),
    "geom": _FRESH.worldbody.add_geom(),
    "site": _FRESH.worldbody.add_site(),
    "mesh": _FRESH.add_mesh(),
    "actuator": _FRESH.add_actuator(),
}
#: Per element kind: (MJCF attribute, spec attribute).
_ATTRIBUTES = {
    "body": (("pos", "pos"), ("quat", "quat"), ("gravcomp", "gravcomp"), ("mocap", "mocap")),
    "joint": (("type", "type"), ("pos", "pos"), ("axis", "axis"), ("ref", "ref"),
              ("springref", "springref"), ("stiffness", "stiffness"), ("damping", "damping"),
              ("frictionloss", "frictionloss"), ("armature", "armature"),
              ("limited", "limited"), ("range", "range"),
              ("actuatorfrclimited", "actfrclimited"), ("actuatorfrcrange", "actfrcrange"),
              ("actuatorgravcomp", "actgravcomp"), ("margin", "margin"),
              ("solreflimit", "solref_limit"), ("solimplimit", "solimp_limit"),
              ("solreffriction", "solref_friction"), ("solimpfriction", "solimp_friction"),
              ("group", "group")),
    "geom": (("type", "type"), ("size", "size"), ("pos", "pos"), ("quat", "quat"),
             ("rgba", "rgba"), ("contype", "contype"), ("conaffinity", "conaffinity"),
             ("condim", "condim"), ("group", "group"), ("priority", "priority"),
             ("friction", "friction"), ("solref", "solref"), ("solimp", "solimp"),
             ("margin", "margin"), ("gap", "gap"), ("density", "density"), ("mass", "mass"),
             ("mesh", "meshname")),
    "site": (("type", "type"), ("size", "size"), ("pos", "pos"), ("quat", "quat"),
             ("rgba", "rgba"), ("group", "group")),
    "mesh": (("scale", "scale"), ("refpos", "refpos"), ("refquat", "refquat"),
             ("maxhullvert", "maxhullvert")),
    "actuator": (("gear", "gear"), ("ctrllimited", "ctrllimited"), ("ctrlrange", "ctrlrange"),
                 ("forcelimited", "forcelimited"), ("forcerange", "forcerange")),
}
#: The compiled arrays :func:`check_round_trip` compares, by prefix (their addresses
#: into the model's name and path buffers excepted: the names' texts are compared).
_COMPARED = ("body_", "jnt_", "dof_", "geom_", "site_", "actuator_", "mesh_", "key_")
_NOT_COMPARED = ("mesh_pathadr",)


def _text(value) -> str:
    """An attribute's text: enums by MuJoCo's keyword, floats exactly (``repr``)."""
    if hasattr(value, "name") and hasattr(value, "value"):  # a pybind11 enum
        word = value.name.split("_", 1)[1].lower()
        return {"true": "true", "false": "false", "auto": "auto"}.get(word, word)
    if isinstance(value, str):
        return value
    values = np.atleast_1d(np.asarray(value))
    if values.dtype.kind in "iub":
        return " ".join(str(int(v)) for v in values)
    if values.dtype == np.float32:  # colours: the shortest text of the float32 itself
        return " ".join(str(v) for v in values)
    return " ".join(repr(float(v)) for v in values)


def _differs(a, b) -> bool:
    if isinstance(a, str) or hasattr(a, "value"):
        return a != b
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape != b.shape or not np.array_equal(a, b, equal_nan=True)


def _set(node: ET.Element, kind: str, element, skip=()) -> None:
    default = _DEFAULTS[kind]
    if getattr(element, "name", ""):
        node.set("name", element.name)
    for attribute, field in _ATTRIBUTES[kind]:
        if attribute in skip:
            continue
        value = getattr(element, field)
        if _differs(value, getattr(default, field)):
            node.set(attribute, _text(value))


def _orientation_check(element, what: str) -> None:
    if element.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
        raise ValueError(f"{what} '{element.name}': its orientation is not a quaternion; "
                         "resolve it before writing")


def _body(parent: ET.Element, body: mujoco.MjsBody) -> None:
    _orientation_check(body, "body")
    node = ET.SubElement(parent, "body")
    _set(node, "body", body)
    if body.explicitinertial:
        inertial = ET.SubElement(node, "inertial", mass=_text(body.mass), pos=_text(body.ipos))
        if np.isnan(body.fullinertia[0]):
            inertial.set("quat", _text(body.iquat))
            inertial.set("diaginertia", _text(body.inertia))
        else:
            inertial.set("fullinertia", _text(body.fullinertia))
    for joint in body.joints:
        _set(ET.SubElement(node, "joint"), "joint", joint)
    for geom in body.geoms:
        _orientation_check(geom, "geom")
        if np.isnan(geom.fromto[0]):
            _set(ET.SubElement(node, "geom"), "geom", geom)
        else:  # the compiler makes pos, quat and the half-length from fromto
            g = ET.SubElement(node, "geom")
            _set(g, "geom", geom, skip=("pos", "quat"))
            g.set("fromto", _text(geom.fromto))
    for site in body.sites:
        _orientation_check(site, "site")
        _set(ET.SubElement(node, "site"), "site", site)
    for child in body.bodies:
        _body(node, child)


def mjcf_text(spec: mujoco.MjSpec, mesh_files: dict[str, str] | None = None) -> str:
    """The MJCF of an arm's spec, every number exact.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The arm alone (:func:`cmpx.sim.robots.new_spec` and a robot's model function
        with its motors).
    mesh_files : dict of str to str, optional
        Each mesh's name -> its ``file`` attribute in the written file; default
        the spec's own.

    Returns
    -------
    str
        The XML text.

    Raises
    ------
    ValueError
        An actuator that is not a torque motor on a joint, or an orientation that
        is not a quaternion.
    """
    root = ET.Element("mujoco", model=spec.modelname or "arm")
    ET.SubElement(root, "compiler", angle="degree" if spec.compiler.degree else "radian",
                  autolimits="true" if spec.compiler.autolimits else "false")
    ET.SubElement(root, "option", timestep=_text(spec.option.timestep),
                  integrator=_text(mujoco.mjtIntegrator(int(spec.option.integrator))))
    if spec.meshes:
        asset = ET.SubElement(root, "asset")
        for mesh in spec.meshes:
            node = ET.SubElement(asset, "mesh", name=mesh.name,
                                 file=(mesh_files or {}).get(mesh.name, mesh.file))
            _set(node, "mesh", mesh)
    world = ET.SubElement(root, "worldbody")
    for body in spec.worldbody.bodies:
        _body(world, body)
    if spec.actuators:
        actuators = ET.SubElement(root, "actuator")
        for act in spec.actuators:
            motor = act.gaintype == mujoco.mjtGain.mjGAIN_FIXED and act.gainprm[0] == 1 \
                and act.biastype == mujoco.mjtBias.mjBIAS_NONE
            if act.trntype != mujoco.mjtTrn.mjTRN_JOINT or not motor:
                raise ValueError(f"actuator '{act.name}': only torque motors on joints "
                                 "are written")
            _set(ET.SubElement(actuators, "motor", joint=act.target), "actuator", act)
    if spec.numerics:
        custom = ET.SubElement(root, "custom")
        for numeric in spec.numerics:
            ET.SubElement(custom, "numeric", name=numeric.name, data=_text(numeric.data))
    if spec.keys:
        keyframe = ET.SubElement(root, "keyframe")
        for key in spec.keys:
            ET.SubElement(keyframe, "key", name=key.name, qpos=_text(key.qpos))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def write_mjcf(spec: mujoco.MjSpec, path: Path) -> list[Path]:
    """Write :func:`mjcf_text` to ``path``, the meshes copied into ``<stem>_meshes/``.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The arm alone; its meshes' files absolute (as :mod:`cmpx.sim.model_file`
        reads them).
    path : Path
        The XML file to write.

    Returns
    -------
    list of Path
        Every file written, the XML first.
    """
    path = Path(path)
    written, names = [], {}
    folder = path.parent / f"{path.stem}_meshes"
    for mesh in spec.meshes:
        source = Path(mesh.file)
        target = folder / source.name
        k = 1
        while target in names.values() and names.get(mesh.name) != target:
            target, k = folder / f"{source.stem}_{k}{source.suffix}", k + 1
        if target not in written:
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            written.append(target)
        names[mesh.name] = target
    text = mjcf_text(spec, {name: f"{folder.name}/{p.name}" for name, p in names.items()})
    path.write_text(text)
    return [path, *written]


def check_round_trip(original: mujoco.MjModel, path: Path) -> None:
    """Raise ValueError unless ``path`` compiles to ``original``'s arrays exactly.

    Parameters
    ----------
    original : mujoco.MjModel
        The spec that was written, compiled.
    path : Path
        The written file.
    """
    model = mujoco.MjSpec.from_file(str(path)).compile()
    for name in dir(original):
        if not name.startswith(_COMPARED) or name in _NOT_COMPARED:
            continue
        a, b = getattr(original, name), getattr(model, name)
        if isinstance(a, np.ndarray) and not (a.shape == b.shape
                                              and np.array_equal(a, b, equal_nan=True)):
            raise ValueError(f"{path}: {name} differs from the arm that was written")
    names = lambda m, kind, n: [mujoco.mj_id2name(m, kind, i) for i in range(n)]  # noqa: E731
    for kind, n in ((mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
                    (mujoco.mjtObj.mjOBJ_SITE, "nsite")):
        if names(original, kind, getattr(original, n)) != names(model, kind, getattr(model, n)):
            raise ValueError(f"{path}: the {n[1:]} names differ from the arm that was written")
