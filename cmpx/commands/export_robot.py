"""``cmpx export-robot``: an arm alone as an MJCF model file, and a ``robot=mjcf`` config on it.

``cmpx export-robot robot=<any> export.dir=<dir>`` writes

* ``<dir>/robot/<name>.xml``: the arm as the scene builds it, every number at
  full precision and read back to the same compiled arm before the command
  ends (:func:`cmpx.sim.model_file.export.export_arm`); its meshes, if any, in
  ``<dir>/robot/<name>_meshes/``;
* ``<dir>/robot/<name>.yaml``: a ``robot`` group file that extends
  ``robot=mjcf`` and names that file and its flange,

so that ``cmpx learn --config-dir <dir> robot=<name>`` learns on the file;
``<name>`` is ``export.name``, by default ``<robot.name>_file``. Hydra's record
of the export (``.hydra/``, ``export-robot.log``) goes into ``<dir>`` too.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from cmpx.errors import ConfigError, InputError
from cmpx.sim.model_file.export import export_arm, export_name

if TYPE_CHECKING:
    from cmpx.config import CmpxConf, RobotConf


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Write the arm's model file and its config, and print where they are.

    Parameters
    ----------
    conf : CmpxConf
        ``robot`` (the arm) and ``export`` (``dir``, ``name``).
    out_dir : Path
        The run directory Hydra made, ``export.dir``.

    Raises
    ------
    InputError
        ``export.dir`` is null or ``export.name`` is not a name a config group
        option can have (:func:`cmpx.sim.model_file.export.export_name`; checked
        before the run directory is made when :func:`cmpx.checks.check_run`
        calls it).
    """
    try:
        name = export_name(conf.export, conf.robot)
    except ConfigError as exc:
        raise InputError(str(exc)) from None
    folder = Path(str(conf.export.dir)).absolute() / "robot"
    folder.mkdir(parents=True, exist_ok=True)
    files, arm = export_arm(conf.robot, folder / f"{name}.xml", name)
    config = folder / f"{name}.yaml"
    config.write_text(robot_config(conf.robot, name, files[0], arm.flange_body))
    for path in (*files, config):
        print(f"wrote {path}")
    print(f"learn on it: cmpx learn --config-dir {folder.parent} robot={name}")


def robot_config(robot: RobotConf, name: str, file: Path, flange: str) -> str:
    """The ``robot`` group file of an exported arm.

    Parameters
    ----------
    robot : RobotConf
        The exported robot's section (its gravity compensation and time step
        are kept; the rest is in the file).
    name : str
        The option's name (``robot=<name>``).
    file : Path
        The model file, absolute.
    flange : str
        The body the tool attaches to, as named in the file.

    Returns
    -------
    str
        YAML text.
    """
    lines = [f"# {robot.name} as a model file (cmpx export-robot robot={robot.name}); "
             "the keys robot=mjcf leaves null come from the file.",
             "defaults:", "  - mjcf", "  - _self_",
             f"name: {name}", f"file: {file}", f"flange: {flange}"]
    if robot.gravcomp is not True:
        lines.append(f"gravcomp: {str(robot.gravcomp).lower()}")
    if robot.timestep != 0.001:
        lines.append(f"timestep: {robot.timestep!r}")
    return "\n".join(lines) + "\n"
