"""The analyses' name for :func:`cmpx.api.compose` without the model's checks.

The experiment scripts compose many variants of one config (a gain, a law, a
noise); they are range-checked as the command line checks them, and errors
are the command line's one line (:class:`cmpx.InputError`, here also called
``OverrideError``, the name the scripts catch).
"""

from __future__ import annotations

from collections.abc import Sequence

from cmpx.api import compose
from cmpx.config import CmpxConf
from cmpx.errors import InputError

#: An override that does not compose or validate: :class:`cmpx.InputError` itself.
OverrideError = InputError


def compose_conf(overrides: Sequence[str] = (), command: str = "learn") -> CmpxConf:
    """``cmpx.compose(command, overrides, check=False)``: the config of ``cmpx
    <command> <overrides>`` as validated dataclasses, one-line errors naming the key.

    Raises
    ------
    OverrideError
        When an override does not parse, names no key, or gives a value the
        schema or its range checks reject.
    """
    return compose(command, overrides, check=False)
