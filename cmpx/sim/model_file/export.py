"""Any robot's arm written alone as an MJCF file, and read back to the same model.

``cmpx export-robot`` (:mod:`cmpx.commands.export_robot`) calls :func:`export_arm`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

from cmpx.errors import ConfigError
from cmpx.sim.model_file.arm import PAYLOAD_NUMERIC, POSTURE_KEY
from cmpx.sim.model_file.write import check_round_trip, write_mjcf
from cmpx.sim.robots import ArmHandles, add_arm, new_spec

if TYPE_CHECKING:
    from cmpx.config import RobotConf
    from cmpx.config.schema import ExportConf

#: What ``export.name`` may be: a Hydra option's name and a file's.
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


def export_name(export: ExportConf, robot: RobotConf) -> str:
    """The exported robot's name, ``export.name`` or ``<robot.name>_file``, checked
    with ``export.dir``.

    Parameters
    ----------
    export : ExportConf
        ``dir`` (required) and ``name``.
    robot : RobotConf
        The robot to export (its ``name``).

    Returns
    -------
    str

    Raises
    ------
    ConfigError
        ``export.dir`` is null, or the name is not letters, digits, ``_``, ``.``, ``-``.
    """
    if export.dir is None:
        raise ConfigError("export.dir", "required: the folder that gets robot/<name>.xml and "
                                        "robot/<name>.yaml (export.dir=<dir>)")
    name = export.name or f"{robot.name}_file"
    if not NAME.fullmatch(name):
        raise ConfigError("export.name", f"'{name}' must be letters, digits, _, . or -")
    return name


def export_arm(robot: RobotConf, path: Path, name: str) -> tuple[list[Path], ArmHandles]:
    """Write the arm ``robot`` names, alone, as an MJCF file that ``robot=mjcf`` reads back
    to the same model.

    The arm is built as the scene builds it (:func:`cmpx.sim.robots.add_arm`: the
    robot's bodies, joints with their damping, friction loss and armature, motors
    at its torque limits, gravity compensation on its links) on an empty world;
    its posture goes in as the keyframe :data:`~cmpx.sim.model_file.arm.POSTURE_KEY`
    and ``robot.rated_payload`` as the numeric
    :data:`~cmpx.sim.model_file.arm.PAYLOAD_NUMERIC`, the two things a model
    file does not otherwise say, so that their defaults read from the file are
    the robot's.

    Parameters
    ----------
    robot : RobotConf
        Any robot's section (a built-in arm's, or ``robot=mjcf``'s).
    path : Path
        The ``.xml`` to write; the meshes, if any, go into ``<stem>_meshes/`` beside it.
    name : str
        The model's name in the file.

    Returns
    -------
    files : list of Path
        Every file written, the XML first.
    arm : ArmHandles
        The names in the file (its flange body: ``arm.flange_body``).

    Raises
    ------
    ValueError
        The written file does not compile to the same arm, array for array
        (:func:`~cmpx.sim.model_file.write.check_round_trip`).
    """
    spec = new_spec(robot.timestep)
    spec.modelname = name
    model, arm = add_arm(spec, robot)
    compiled = spec.compile()
    qpos = compiled.qpos0.copy()
    for joint, angle in zip(arm.joints, model.posture, strict=True):
        qpos[compiled.jnt_qposadr[compiled.joint(joint).id]] = angle
    spec.add_key(name=POSTURE_KEY, qpos=qpos.tolist())
    spec.add_numeric(name=PAYLOAD_NUMERIC, data=[float(robot.rated_payload)])
    files = write_mjcf(spec, Path(path))
    check_round_trip(spec.compile(), Path(path))
    return files, arm
