"""The errors that are bad input (exit 2), and the one line they are reported in.

Both the command line (:mod:`cmpx.cli`) and the Python API (a config composed
from overrides, :mod:`cmpx.analysis.compose`) report bad input as one line
that names the key or the file: :func:`one_line` folds Hydra's and
OmegaConf's multi-line messages into it. This module imports nothing of
cmpx, so that the schema, the registries and the robots can all raise these
without importing one another.
"""

from __future__ import annotations

__all__ = ["ConfigError", "InputError", "one_line"]


class ConfigError(ValueError):
    """A config value that is well-typed but out of range.

    Parameters
    ----------
    key : str
        The full key, e.g. ``task.dmp.alpha_s``; the message starts with it.
    message : str
        What is wrong with the value.
    """

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


class InputError(ValueError):
    """Bad input found while running (e.g. an unreadable database): exit 2."""


def one_line(exc: BaseException) -> str:
    """Fold Hydra's and OmegaConf's multi-line messages into one line.

    Parameters
    ----------
    exc : BaseException
        The error raised while composing or validating.

    Returns
    -------
    str
        The innermost cause's message (the one that names the key), led by
        the full key when the message does not name it.
    """
    inner = exc
    while inner.__cause__ is not None:
        inner = inner.__cause__
    text = str(inner)
    key = getattr(inner, "full_key", None)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    # OmegaConf appends "full_key: ...", "object_type=..." lines; the key goes first.
    noise = ("full_key:", "object_type=", "reference_type=")
    lines = [ln for ln in lines if not ln.startswith(noise)]
    message = " ".join(lines) or type(inner).__name__
    # Hydra lists a group's options one per line and then its whole search path.
    message = message.split(" Config search path:")[0]
    if message.startswith("In '"):
        message = message.split(": ", 1)[-1]
    if key and key not in message:
        message = f"{key}: {message}"
    return message
