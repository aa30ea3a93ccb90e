"""The extension points of cmpx, each with its one registry.

Every name an extension point accepts is written once, here, and the schema
(:mod:`cmpx.config`), the code that builds the part and the tables that label
it all read it from here. Two kinds:

* **Code**, a :class:`Registry`: the generalizers F of eq 23
  (:data:`GENERALIZERS`, ``database.generalizer``) and the black-box optimisers
  of ``cmpx rl`` (:data:`RL_METHODS`, ``rl.method``). Each entry is a
  ``"module:attribute"`` string, imported only when the part is built, so that
  reading the names (``cmpx --help``, the checks of bad input) imports neither
  scikit-learn nor MuJoCo. A part of your own needs no edit of the package:
  the config names it by its ``"module:attribute"`` (the module anywhere Python
  imports from, a folder on ``PYTHONPATH``), e.g.
  ``database.generalizer=my_generalizers:NearestGeneralizer`` in a group file
  of ``--config-dir`` (docs/extending.md); :meth:`Registry.add` gives it a short
  name within one Python process.
* **Configs**, a :class:`ConfigGroup`: the robots (:data:`ROBOTS`), the
  learning laws (:data:`LEARNING_LAWS`) and the tasks (:data:`TASKS`) are the
  option files of their Hydra config group, one file each, which names its
  module (``robot.module``) and gives its values; ``--config-dir`` adds files
  of your own, and Hydra lists a group's options when one is not found.

:data:`STABILITY_AXES` is the fixed set of the 1-DOF loop's axes.

Nothing here imports cmpx beyond :mod:`cmpx.errors`.
"""

from __future__ import annotations

import importlib
import importlib.resources
import importlib.util
import inspect
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cmpx.errors import ConfigError

__all__ = [
    "CONFIG_MODULE",
    "GENERALIZERS",
    "LEARNING_LAWS",
    "RL_METHODS",
    "ROBOTS",
    "STABILITY_AXES",
    "TASKS",
    "ConfigGroup",
    "Entry",
    "Registry",
    "load_target",
]

#: The Python package that holds the Hydra configs (``configs/`` in the source
#: tree, shipped as ``cmpx.configs`` in the wheel); its groups are the
#: registries of the parts made of config files.
CONFIG_MODULE = "cmpx.configs"


@dataclass(frozen=True)
class Entry:
    """One registered part.

    Attributes
    ----------
    target : str
        ``"module:attribute"``, imported when the part is built.
    label : str
        Its name in figures and tables.
    """

    target: str
    label: str


def load_target(key: str, target: str, kind: str | None = None) -> Any:
    """The object ``"module:attribute"`` names, checked to be of ``kind``.

    Parameters
    ----------
    key : str
        The config key that named it; every error's message starts with it.
    target : str
        ``"module:attribute"`` (the attribute may be dotted).
    kind : str, optional
        ``"module:attribute"`` of the class the object must be an instance of,
        or a subclass of when the object is a class; None: any callable.

    Returns
    -------
    object

    Raises
    ------
    ConfigError
        ``target`` is not ``module:attribute``, the module is not found or
        fails to import, it has no such attribute, or the object is not of
        ``kind``.
    """
    module, _, attribute = target.partition(":")
    if not module or not attribute:
        raise ConfigError(key, f"'{target}' is not module:attribute")
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        found = None
    if found is None:
        raise ConfigError(key, f"no Python module '{module}' (a folder on PYTHONPATH holds "
                               "a module of your own)")
    try:
        obj: Any = importlib.import_module(module)
    except Exception as exc:  # a module of the user's own: any failure is bad input
        first = (str(exc).splitlines() or [""])[0]
        raise ConfigError(key, f"'{module}' fails to import: {type(exc).__name__}: "
                               f"{first}") from exc
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise ConfigError(key, f"'{module}' defines no {attribute}")
        obj = getattr(obj, part)
    _check_kind(key, target, obj, kind)
    return obj


def _check_kind(key: str, target: str, obj: Any, kind: str | None) -> None:
    if kind is None:
        if not callable(obj):
            raise ConfigError(key, f"'{target}' is not callable")
        return
    module, _, name = kind.partition(":")
    base = getattr(importlib.import_module(module), name)
    if not (isinstance(obj, base) or (inspect.isclass(obj) and issubclass(obj, base))):
        raise ConfigError(key, f"'{target}' is not a {module}.{name}")


class Registry(Mapping[str, Any]):
    """The named implementations of one extension point made of code.

    A mapping from each registered name to its part, imported on first
    access; :meth:`load` also takes a ``"module:attribute"`` of your own.

    Parameters
    ----------
    key : str
        The config key that names a part, e.g. ``"database.generalizer"``.
    kind : str or None
        ``"module:attribute"`` of the class every part subclasses (or is an
        instance of); None: every part is a callable.
    entries : mapping of str to Entry
        The parts that ship, in the order tables and figures list them.
    """

    def __init__(self, key: str, kind: str | None, entries: Mapping[str, Entry]):
        self.key = key
        self.kind = kind
        self._entries = dict(entries)

    def __getitem__(self, name: str) -> Any:
        return load_target(self.key, self._entries[name].target, self.kind)

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def names(self) -> tuple[str, ...]:
        """The registered names, in order."""
        return tuple(self._entries)

    def label(self, name: str) -> str:
        """How figures and tables name ``name``: its entry's label, or the name itself."""
        entry = self._entries.get(name)
        return entry.label if entry is not None else name

    def add(self, name: str, target: str, label: str | None = None) -> None:
        """Register a part of your own under a short name, for this process.

        Parameters
        ----------
        name : str
            Not yet registered and without ``:``.
        target : str
            Its ``"module:attribute"``, imported when it is built.
        label : str, optional
            Its name in figures and tables; default ``name``.

        Raises
        ------
        ValueError
            ``name`` is taken or holds ``:``.
        """
        if name in self._entries or ":" in name:
            raise ValueError(f"{self.key}: '{name}' is taken or holds ':'; registered: "
                             f"{', '.join(self._entries)}")
        self._entries[name] = Entry(target, label or name)

    def load(self, name: str) -> Any:
        """The part ``name`` names: a registered name, or ``"module:attribute"``.

        Raises
        ------
        ConfigError
            An unknown name (the message lists the registered ones), or a
            ``module:attribute`` that does not import or is not of the kind.
        """
        if isinstance(name, str) and name in self._entries:
            return self[name]
        if isinstance(name, str) and ":" in name:
            return load_target(self.key, name, self.kind)
        what = self.key.rsplit(".", 1)[-1]
        raise ConfigError(self.key, f"unknown {what} '{name}', valid: "
                          f"{', '.join(repr(n) for n in self._entries)} "
                          "or a module:attribute of your own")

    def check(self, name: str) -> None:
        """Raise :class:`ConfigError` under :attr:`key` unless :meth:`load` finds
        ``name``; a registered name is not imported."""
        if not (isinstance(name, str) and name in self._entries):
            self.load(name)


class ConfigGroup:
    """The parts of an extension point made of config files: a Hydra config group.

    Parameters
    ----------
    group : str
        The group's folder, e.g. ``"robot"``; an option is ``<group>=<name>``.
    declares : tuple of (str, str), optional
        ``(attribute, kind)``: the module an option names defines ``attribute``,
        an instance of ``kind`` (``"module:attribute"`` of a class).
    """

    def __init__(self, group: str, declares: tuple[str, str] | None = None):
        self.group = group
        self.declares = declares

    def names(self, config_dir: str | Path | None = None) -> list[str]:
        """The group's options: the files the package ships, and those of a
        ``--config-dir``.

        Parameters
        ----------
        config_dir : str or Path, optional
            A folder of your own group files (``<config_dir>/<group>/*.yaml``).

        Returns
        -------
        list of str
            Sorted names (``<group>=<name>``).
        """
        folder = importlib.resources.files(CONFIG_MODULE) / self.group
        found = {p.name.removesuffix(".yaml") for p in folder.iterdir()
                 if p.name.endswith(".yaml")}
        if config_dir is not None:
            found |= {p.stem for p in (Path(config_dir) / self.group).glob("*.yaml")}
        return sorted(found)

    def declared(self, key: str, module: str) -> Any:
        """What ``module``, named by an option's config, declares (a robot's ``ROBOT``).

        Parameters
        ----------
        key : str
            The config key that names the module (``robot.module``).
        module : str
            The module's import name.

        Raises
        ------
        ConfigError
            The module is not found, fails to import, or defines no attribute
            of the kind (:func:`load_target`).
        """
        if self.declares is None:
            raise TypeError(f"the {self.group} group's modules declare nothing")
        attribute, kind = self.declares
        return load_target(key, f"{module}:{attribute}", kind)


GENERALIZERS = Registry("database.generalizer", "cmpx.database.generalize:Generalizer", {
    "gpr": Entry("cmpx.database.generalize:GPRGeneralizer", "GPR"),
    "lwr": Entry("cmpx.database.generalize:LWRGeneralizer", "LWR"),
    "mean": Entry("cmpx.database.generalize:MeanGeneralizer", "mean baseline"),
})

#: Each builds an optimiser with ``ask()`` and ``tell(samples, costs)`` from
#: ``(rl, mean, rng)`` (:mod:`cmpx.rl.methods`).
RL_METHODS = Registry("rl.method", None, {
    "cmaes": Entry("cmpx.rl.methods:cmaes", "CMA-ES"),
    "pibb": Entry("cmpx.rl.methods:pibb", "PI^BB"),
})

ROBOTS = ConfigGroup("robot", declares=("ROBOT", "cmpx.sim.robots:RobotModel"))
LEARNING_LAWS = ConfigGroup("learner")
TASKS = ConfigGroup("task")

#: The 1-DOF loop's axis -> its row of the task space [position; orientation]:
#: the tip's position along x, y, z, or its rotation about them (rx, ry, rz:
#: the orientation channel of the feedback error).
STABILITY_AXES: Mapping[str, int] = MappingProxyType(
    {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5})
