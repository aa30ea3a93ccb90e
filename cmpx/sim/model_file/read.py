"""Reading a model file another project wrote, MJCF or URDF, into a ``mujoco.MjSpec``.

What this module handles, so that the arm module (:mod:`cmpx.sim.model_file.arm`)
sees one kind of spec whatever the file was:

* **Mesh paths.** Every mesh file becomes an absolute path: MuJoCo resolves a
  relative one against the spec it is compiled in, which after the arm is
  attached to the scene is no longer the file's. A URDF's ``package://<pkg>/<rest>``
  (which MuJoCo cannot open) is looked for as ``<pkg>/<rest>`` and ``<rest>`` in
  the URDF's folder and the folders above it (:data:`PACKAGE_SEARCH_DEPTH`).
* **Formats MuJoCo cannot read.** A mesh it would load as COLLADA (``.dae``) is
  bad input, named with the file. A URDF's ``<visual>`` elements are dropped
  before MuJoCo reads it: its URDF compiler discards them anyway, so a ``.dae``
  visual mesh is never loaded.
* **URDF compilation defaults.** MuJoCo compiles a URDF with ``fusestatic`` on,
  which folds fixed links (a flange, a hand) into their parent; it is switched
  off, so that a fixed link can be named as the flange.
* **URDF torque limits.** A joint's ``<limit effort>`` [Nm] is read here
  (:attr:`ModelFile.efforts`); MuJoCo keeps it as the joint's actuator force range.

A file that cannot be read is a :class:`ModelFileError`: one line, the file and why.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco

#: The file formats, by suffix.
FORMATS = {".xml": "MJCF", ".urdf": "URDF"}
#: Mesh formats MuJoCo 4 has no decoder for, by suffix.
UNREADABLE_MESHES = {".dae": "COLLADA"}
#: How many folders above a URDF's own a ``package://`` mesh is looked for in.
PACKAGE_SEARCH_DEPTH = 4


class ModelFileError(ValueError):
    """A model file that cannot be used: its path and the reason, in one line.

    Parameters
    ----------
    path : Path or str
        The file.
    reason : str
        Why it cannot be used.
    """

    def __init__(self, path, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


@dataclass
class ModelFile:
    """A model file read into a spec.

    Attributes
    ----------
    path : Path
        The file, absolute.
    format : str
        ``"MJCF"`` or ``"URDF"``.
    spec : mujoco.MjSpec
        As MuJoCo parsed it, mesh files made absolute; nothing compiled yet.
    efforts : dict of str to float
        A URDF's joint efforts [Nm] by joint name (empty for MJCF).
    """

    path: Path
    format: str
    spec: mujoco.MjSpec
    efforts: dict[str, float] = field(default_factory=dict)


def read_model_file(path) -> ModelFile:
    """Parse an MJCF ``.xml`` or a URDF ``.urdf``.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    ModelFile

    Raises
    ------
    ModelFileError
        No such file, another suffix, malformed XML, a mesh that is missing or in
        a format MuJoCo cannot read, or what MuJoCo's parser rejects.
    """
    path = Path(path).expanduser().absolute()
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ModelFileError(path, f"not a model file: the suffix must be "
                                   f"{' or '.join(FORMATS)} (MJCF or URDF)")
    if not path.is_file():
        raise ModelFileError(path, "no such file")
    try:
        root = ET.fromstring(path.read_bytes())
    except ET.ParseError as exc:
        raise ModelFileError(path, f"malformed XML: {exc}") from exc
    except OSError as exc:
        raise ModelFileError(path, f"cannot be read: {exc.strerror or exc}") from exc
    want = "mujoco" if kind == "MJCF" else "robot"
    if root.tag != want:
        raise ModelFileError(path, f"the root element is <{root.tag}>, a{'n' * (kind == 'MJCF')}"
                                   f" {kind} file's is <{want}>")
    if kind == "URDF":
        return _read_urdf(path, root)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo's parser: ValueError with a multi-line message
        raise ModelFileError(path, _mujoco_reason(exc)) from exc
    folder = Path(spec.modelfiledir or path.parent) / (spec.meshdir or "")
    for mesh in spec.meshes:
        if mesh.file:
            mesh.file = str(_checked_mesh(path, (folder / mesh.file).resolve(), mesh.file))
    spec.meshdir = ""
    return ModelFile(path, kind, spec)


def _read_urdf(path: Path, root: ET.Element) -> ModelFile:
    """A URDF: visuals dropped, meshes resolved, fusestatic off, efforts read."""
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        mesh.set("filename", str(_checked_mesh(path, _urdf_mesh(path, name), name)))
    for old in root.findall("mujoco"):
        root.remove(old)
    # MuJoCo's own extension element: its compiler settings for this URDF.
    ext = ET.Element("mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true", strippath="false")
    root.insert(0, ext)
    efforts = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            try:
                efforts[joint.get("name", "")] = float(limit.get("effort"))
            except ValueError as exc:
                raise ModelFileError(path, f"joint {joint.get('name')}: effort "
                                           f"'{limit.get('effort')}' is not a number") from exc
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except Exception as exc:
        raise ModelFileError(path, _mujoco_reason(exc)) from exc
    return ModelFile(path, "URDF", spec, efforts)


def _urdf_mesh(path: Path, name: str) -> Path:
    """Where a URDF's mesh ``filename`` is: ``package://``, ``file://`` or relative."""
    if name.startswith("file://"):
        return Path(name[len("file://"):])
    if not name.startswith("package://"):
        return (path.parent / name).resolve()
    package, _, rest = name[len("package://"):].partition("/")
    folders = [path.parent, *list(path.parent.parents)[:PACKAGE_SEARCH_DEPTH]]
    for folder in folders:
        for candidate in (folder / package / rest, folder / rest):
            if candidate.is_file():
                return candidate.resolve()
        if folder.name == package and (folder / rest).is_file():
            return (folder / rest).resolve()
    raise ModelFileError(path, f"mesh {name} not found: looked for {package}/{rest} and {rest} "
                               f"in {path.parent} and the {PACKAGE_SEARCH_DEPTH} folders above")


def _checked_mesh(path: Path, mesh: Path, named: str) -> Path:
    """``mesh``, or the reason it cannot be loaded."""
    fmt = UNREADABLE_MESHES.get(mesh.suffix.lower())
    if fmt is not None:
        raise ModelFileError(path, f"mesh {named} is {fmt} ({mesh.suffix}), which MuJoCo "
                                   "cannot read: convert it to .stl or .obj")
    if not mesh.is_file():
        raise ModelFileError(path, f"mesh {named} not found ({mesh})")
    return mesh


def _mujoco_reason(exc: BaseException) -> str:
    """MuJoCo's message in one line."""
    return " ".join(line.strip() for line in str(exc).splitlines() if line.strip()) \
        or type(exc).__name__
