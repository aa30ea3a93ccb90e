"""A validated config from Hydra overrides, composed as ``cmpx <command>`` composes it
(:func:`cmpx.config.default_conf`), with one-line errors."""

from __future__ import annotations

from collections.abc import Sequence

from cmpx.config import CmpxConf
from cmpx.errors import one_line


class OverrideError(ValueError):
    """An override that does not compose or validate; its message is one line
    naming the key."""


def compose_conf(overrides: Sequence[str] = (), command: str = "learn") -> CmpxConf:
    """The config of ``cmpx <command> <overrides>``, as validated dataclasses.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides (``key=value``, ``group=option``), as on the command line.
    command : str
        The primary config, ``configs/<command>.yaml``.

    Returns
    -------
    CmpxConf
        The composed and validated config (``hydra`` node left out).

    Raises
    ------
    OverrideError
        When an override does not parse, names no key, or gives a value the
        schema or its range checks reject (one line).
    """
    from cmpx.config import default_conf

    try:
        return default_conf(overrides, command)
    except Exception as exc:  # Hydra's and OmegaConf's errors name the override
        raise OverrideError(one_line(exc)) from exc
