"""Hydra's composition of ``cmpx <command> <overrides>``, fast when repeated.

Hydra composes in two steps: the group choices (``robot=panda``,
``experiment=quick``, ``hydra/launcher=joblib``) build the defaults tree and
merge its files; then the ``key=value`` overrides are applied to the result, in
order (``hydra/_internal/config_loader_impl.py``, ``_load_configuration_impl``).
The first step costs about 0.1 s, the second a few milliseconds. A notebook
sweep, a preflight of a multirun and the test suite compose many command lines
that differ only in their values, so the first step's result is kept, per
command and group choices, and each command line applies its values to a copy
with Hydra's own function for it. Which override is a group choice is decided
by Hydra's rule (``hydra/_internal/defaults_list.py``, ``Overrides``): a key
naming a config group, its value not a dict.

What Hydra's loader then writes into the ``hydra`` node from the whole
command line (the override lists, ``override_dirname``, ``runtime.cwd``,
``job.env_set``) is written again here for the whole command line; nothing
else in the node depends on the values. ``tests/test_hydra_compose.py``
compares the two routes, config and error message, over the command lines of
every kind.

Only the package's configs are kept: a command line with a search path of its
own (``--config-dir``), a sweep or a ``+group``/``~group`` goes through
Hydra's composition whole, every time. A kept composition is dropped when a
file under the package's ``configs/`` changes (its path, size or mtime), so a
config edited in a running notebook is read again.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf, open_dict

from cmpx.config.schema import CmpxConf
from cmpx.registry import CONFIG_MODULE


class Composition(NamedTuple):
    """A command line's composed config and the Hydra config loader that made it."""

    cfg: DictConfig  # with its ``hydra`` node unless it was left out
    config_loader: Any  # hydra's ConfigLoader (a run's HydraContext needs it)


def compose_hydra(command: str, overrides: Sequence[str] = (), *,
                  hydra_node: bool = True) -> Composition:
    """The config Hydra's compose API gives for ``cmpx <command> <overrides>``.

    Equal to ``hydra.compose(command, overrides, return_hydra_config=hydra_node)``
    under ``initialize_config_module`` of the package's configs (job name: the
    command), and raising the same errors; a repeated command line's group
    choices are composed once (the module's docstring).

    Parameters
    ----------
    command : str
        The primary config, ``configs/<command>.yaml``.
    overrides : sequence of str
        Hydra overrides as on the command line.
    hydra_node : bool
        Whether the config keeps Hydra's own ``hydra`` node (a run needs it;
        the app's config alone is a third of the copy).

    Returns
    -------
    Composition
        A fresh config (the caller may change it) and its config loader.

    Raises
    ------
    hydra.errors.HydraException, omegaconf.errors.OmegaConfBaseException
        Hydra's own errors for a bad override, group option or value.
    """
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.override_parser.overrides_parser import OverridesParser

    overrides = list(overrides)
    parsed = OverridesParser.create().parse_overrides(overrides)
    if any(_composed_whole(o) for o in parsed):
        return _without_hydra(_hydra_compose_now(command, overrides), hydra_node)
    files = configs_signature()
    repository = _repository(files)
    is_value = [isinstance(o.value(), dict) or not repository.group_exists(o.key_or_group)
                for o in parsed]
    values = [o for o, value in zip(parsed, is_value, strict=True) if value]
    groups = tuple(o.input_line for o, value in zip(parsed, is_value, strict=True) if not value)
    if hydra_node or any(o.is_hydra_override() for o in values):
        base = _hydra_compose(command, groups, files)
    else:  # nothing to apply to the hydra node: the app's config alone is copied
        base = _app_compose(command, groups, files)
    cfg = copy.deepcopy(base.cfg)
    OmegaConf.clear_cache(cfg)  # a resolved ${now:} must not be reused by a later run
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
    if "hydra" in cfg:
        _record_command_line(cfg, parsed)
    return _without_hydra(Composition(cfg, base.config_loader), hydra_node)


def _without_hydra(composition: Composition, hydra_node: bool) -> Composition:
    """The composition without its ``hydra`` node unless it is asked for, as
    Hydra's compose API leaves it out."""
    if not hydra_node and "hydra" in composition.cfg:
        with open_dict(composition.cfg):
            del composition.cfg["hydra"]
    return composition


def _composed_whole(override) -> bool:
    """Whether Hydra's composition sees this override before the defaults
    tree is built, or treats it as more than a choice or a value."""
    key = override.key_or_group
    return (override.is_sweep_override() or override.is_delete() or override.is_add()
            or override.is_force_add() or key == "hydra.searchpath"
            or key.startswith("hydra.searchpath."))


@functools.lru_cache(maxsize=32)
def _hydra_compose(command: str, overrides: tuple[str, ...], files: tuple) -> Composition:
    # ``files`` (the configs' signature) is in the key: a changed file is another key.
    return _hydra_compose_now(command, list(overrides))


@functools.lru_cache(maxsize=32)
def _app_compose(command: str, groups: tuple[str, ...], files: tuple) -> Composition:
    composed = _hydra_compose(command, groups, files)
    return _without_hydra(Composition(copy.deepcopy(composed.cfg), composed.config_loader),
                          hydra_node=False)


def _hydra_compose_now(command: str, overrides: list[str]) -> Composition:
    from hydra import compose

    with _initialized(command) as hydra:
        cfg = compose(command, overrides=overrides, return_hydra_config=True)
        return Composition(cfg, hydra.config_loader())


@functools.lru_cache(maxsize=4)
def _repository(files: tuple):
    """The package's config repository, which tells a group from a key (no
    composition needed: Hydra makes it from the search path)."""
    with _initialized("learn") as hydra:
        return hydra.config_loader().repository


@contextlib.contextmanager
def _initialized(command: str):
    """Hydra initialized on the package's configs, as ``cmpx <command>`` runs."""
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register()
    # Hydra's compose API needs its global state to itself: a running Hydra app's
    # (or an enclosing initialize block's) is set aside and put back.
    running = GlobalHydra.instance().hydra if GlobalHydra.instance().is_initialized() else None
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(CONFIG_MODULE, version_base="1.3", job_name=command):
            yield GlobalHydra.instance()
    finally:
        if running is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(running)


def _record_command_line(cfg: DictConfig, parsed) -> None:
    """What Hydra's loader writes into the ``hydra`` node from the whole
    command line, after the overrides are applied (``_load_configuration_impl``)."""
    from hydra._internal.config_loader_impl import get_overrides_dirname

    task = [o for o in parsed if not o.is_hydra_override()]
    cfg.hydra.overrides.task = [o.input_line for o in task]
    cfg.hydra.overrides.hydra = [o.input_line for o in parsed if o.is_hydra_override()]
    with open_dict(cfg.hydra):
        for key in cfg.hydra.job.env_copy:
            cfg.hydra.job.env_set[key] = os.environ[key]
    cfg.hydra.runtime.cwd = os.getcwd()
    naming = cfg.hydra.job.config.override_dirname
    cfg.hydra.job.override_dirname = get_overrides_dirname(
        overrides=task, kv_sep=naming.kv_sep, item_sep=naming.item_sep,
        exclude_keys=naming.exclude_keys)


def register() -> None:
    """Register the schema the primary configs name first, and ``${cmpx_root:...}``."""
    ConfigStore.instance().store(name="cmpx_schema", node=CmpxConf)
    importlib.import_module("cmpx.seeding").register_resolver()  # the seeding options' paths


def configs_signature() -> tuple:
    """Every file under the package's configs with its size and mtime."""
    from importlib import resources

    root = Path(str(resources.files(CONFIG_MODULE)))
    found = []
    for folder, _, names in os.walk(root):
        for name in names:
            if name.endswith((".yaml", ".yml")):
                stat = os.stat(os.path.join(folder, name))
                found.append((os.path.join(folder, name), stat.st_size, stat.st_mtime_ns))
    return tuple(sorted(found))
