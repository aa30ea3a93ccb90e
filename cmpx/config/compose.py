"""The configuration composed from the YAML as ``cmpx <command>`` composes it,
and turned into validated dataclasses.

The primary configs in ``configs/`` start their defaults list with the schema
(``cmpx_schema``, :func:`cmpx.config.hydra_compose.register`), so every group
file and every override is merged onto typed nodes. :func:`to_conf`
turns a composed config into :class:`~cmpx.config.schema.CmpxConf` and runs
the range checks; :func:`default_conf` does both from overrides, for
notebooks and tests.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Sequence

from omegaconf import DictConfig, OmegaConf

from cmpx.config.hydra_compose import compose_hydra, configs_signature
from cmpx.config.schema import CmpxConf
from cmpx.config.validate import validate
from cmpx.errors import ConfigError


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
    return copy.deepcopy(_validated(command, tuple(overrides), configs_signature()))


@functools.lru_cache(maxsize=16)
def _validated(command: str, overrides: tuple[str, ...], files: tuple) -> CmpxConf:
    # Tests and notebooks compose the same command line many times; ``files``
    # (the configs' signature) in the key makes an edited config another key.
    return to_conf(compose_hydra(command, overrides, hydra_node=False).cfg)


def to_conf(cfg: DictConfig) -> CmpxConf:
    """Turn a composed config into validated dataclasses.

    Hydra composes onto the schema (``cmpx_schema``), so every value is
    already typed; what composition still lets through is a key added with
    ``+key=value``, which is rejected here, and a key no file gave a value.
    ``hydra`` (Hydra's own node) is left out. Each section is turned into its
    dataclass where it stands (a merge onto a fresh schema would type every
    value a second time: it cost three times as much).

    Parameters
    ----------
    cfg : DictConfig
        A config composed by Hydra (with or without its ``hydra`` node); an
        untyped one is merged onto the schema first.

    Returns
    -------
    CmpxConf

    Raises
    ------
    ConfigError
        A key the schema does not have, a key no YAML file gives a value (a
        group file that leaves one out), or a value out of range
        (:func:`validate`).
    omegaconf.errors.ValidationError
        A value of the wrong type met while resolving an interpolation.
    """
    keys = [k for k in cfg.keys() if k != "hydra"]
    if OmegaConf.get_type(cfg) is not CmpxConf:  # not composed onto the schema: type it now
        plain = {k: OmegaConf.to_container(cfg[k], resolve=True)
                 if isinstance(cfg[k], DictConfig) else cfg[k] for k in keys}
        cfg = OmegaConf.merge(OmegaConf.structured(CmpxConf), plain)
    extra = _first_extra(cfg, keys)
    if extra is not None:
        key, kind = extra
        raise ConfigError(key, f"Key '{key.rsplit('.', 1)[-1]}' not in '{kind.__name__}'")
    missing = _first_missing(cfg, keys=keys)
    if missing is not None:
        raise ConfigError(missing, "has no value: a group file must give every key of its "
                                   "section (or extend the default with a defaults list)")
    values = {}
    for key in keys:
        node = cfg[key]
        values[key] = OmegaConf.to_object(node) if isinstance(node, DictConfig) else node
    conf = CmpxConf(**values)  # its __post_init__ types the task's section
    validate(conf)
    return conf


def _first_extra(cfg: DictConfig, keys=None, prefix: str = "") -> tuple[str, type] | None:
    """The full key of the first key its dataclass does not have, and that
    dataclass; None when there is none (sections typed Any are the task's,
    typed by :func:`cmpx.config.schema.task_section`)."""
    kind = OmegaConf.get_type(cfg)
    if not dataclasses.is_dataclass(kind):
        return None
    names = {f.name for f in dataclasses.fields(kind)}
    for key in cfg.keys() if keys is None else keys:
        if key not in names:
            return f"{prefix}{key}", kind
        node = cfg._get_node(key)
        if isinstance(node, DictConfig) and not (node._is_missing() or node._is_none()):
            found = _first_extra(node, prefix=f"{prefix}{key}.")
            if found is not None:
                return found
    return None


def _first_missing(cfg: DictConfig, prefix: str = "", keys=None) -> str | None:
    """The full key of the first value left ``???``, or None."""
    for key in cfg.keys() if keys is None else keys:
        if OmegaConf.is_missing(cfg, key):
            return f"{prefix}{key}"
        node = cfg[key]
        if isinstance(node, DictConfig):
            found = _first_missing(node, f"{prefix}{key}.")
            if found is not None:
                return found
    return None
