"""The configuration composed from the YAML as ``cmpx <command>`` composes it,
and turned into validated dataclasses.

:func:`register` puts the schema into Hydra's ConfigStore as ``cmpx_schema``;
the primary configs in ``configs/`` start their defaults list with it, so every
group file and every override is merged onto typed nodes. :func:`to_conf`
turns a composed config into :class:`~cmpx.config.schema.CmpxConf` and runs
the range checks; :func:`default_conf` does both from overrides, for
notebooks and tests.
"""

from __future__ import annotations

import copy
import functools
import importlib
from collections.abc import Sequence

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from cmpx.config.schema import CmpxConf
from cmpx.config.validate import validate
from cmpx.errors import ConfigError
from cmpx.registry import CONFIG_MODULE


def default_conf(overrides: Sequence[str] = (), command: str = "learn") -> CmpxConf:
    """The configuration of ``cmpx <command> <overrides>``, composed from the YAML.

    For notebooks and tests: the same composition as the command line (the
    package's ``configs/``, the schema first), validated. Each call returns
    fresh dataclasses, so a caller may change them.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides (``key=value``, ``group=option``), as on the command line.
    command : str
        The primary config, ``configs/<command>.yaml``.

    Returns
    -------
    CmpxConf
        The validated config (Hydra's own ``hydra`` node left out).

    Raises
    ------
    ConfigError
        A value out of range.
    omegaconf.errors.OmegaConfBaseException, hydra.errors.HydraException
        An override that names no key, has the wrong type, or does not parse.
    """
    return copy.deepcopy(_composed(command, tuple(overrides)))


@functools.lru_cache(maxsize=16)
def _composed(command: str, overrides: tuple[str, ...]) -> CmpxConf:
    # Composing and validating costs ~0.3 s; tests compose the same config many times.
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register()
    # Hydra's compose API needs its global state to itself: a running Hydra app's
    # (or an enclosing initialize block's) is set aside and put back.
    running = GlobalHydra.instance().hydra if GlobalHydra.instance().is_initialized() else None
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(CONFIG_MODULE, version_base="1.3", job_name=command):
            return to_conf(compose(command, overrides=list(overrides)))
    finally:
        if running is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(running)


def to_conf(cfg: DictConfig) -> CmpxConf:
    """Turn a composed config into validated dataclasses.

    The config is merged once more onto a fresh schema so that keys added with
    Hydra's ``+key=value`` (which composition accepts even onto a schema) are
    rejected too; ``hydra`` (Hydra's own node) is left out.

    Parameters
    ----------
    cfg : DictConfig
        A config composed by Hydra (with or without its ``hydra`` node).

    Returns
    -------
    CmpxConf

    Raises
    ------
    omegaconf.errors.MissingMandatoryValue
        A key no YAML file gives a value (a group file that leaves one out).
    omegaconf.errors.ConfigKeyError, omegaconf.errors.ValidationError
        An unknown key or a value of the wrong type.
    ConfigError
        A value out of range (:func:`validate`).
    """
    mine = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    plain = OmegaConf.to_container(mine, resolve=True)
    merged = OmegaConf.merge(OmegaConf.structured(CmpxConf), plain)
    missing = _first_missing(merged)
    if missing is not None:
        raise ConfigError(missing, "has no value: a group file must give every key of its "
                                   "section (or extend the default with a defaults list)")
    conf = OmegaConf.to_object(merged)
    assert isinstance(conf, CmpxConf)
    validate(conf)
    return conf


def _first_missing(cfg: DictConfig, prefix: str = "") -> str | None:
    """The full key of the first value left ``???``, or None."""
    for key in cfg.keys():
        if OmegaConf.is_missing(cfg, key):
            return f"{prefix}{key}"
        node = cfg[key]
        if isinstance(node, DictConfig):
            found = _first_missing(node, f"{prefix}{key}.")
            if found is not None:
                return found
    return None


def register() -> None:
    """Register the schema the primary configs name first, and ``${cmpx_root:...}``."""
    ConfigStore.instance().store(name="cmpx_schema", node=CmpxConf)
    importlib.import_module("cmpx.seeding").register_resolver()  # the seeding options' paths
