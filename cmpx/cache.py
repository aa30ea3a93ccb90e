"""The per-user cache directory: the compiled native loop and the identified plant.

``$CMPX_CACHE_DIR``, else ``$XDG_CACHE_HOME/cmpx``, else ``~/.cache/cmpx``.
Everything cmpx keeps between runs lives here and nowhere else.

What is read back from the cache is trusted only if nobody but the user could
have put it there, the test pip and Python's ``tempfile`` rely on: the
directory and the file are owned by the current user, and neither is writable
by group or others. :func:`trusted_cache_dir` gives a directory that passes
(creating it with mode 0700 if needed); :func:`check_trusted` checks a file
in it before it is loaded. Both raise :class:`UntrustedCacheError`, whose
message is one line naming the path and the reason.

A reader of the cache does::

    from cmpx.cache import UntrustedCacheError, check_trusted, trusted_cache_dir

    try:
        path = trusted_cache_dir() / "plant-<key>.json"
        if path.exists():
            check_trusted(path)
            ...  # parse it (never unpickle)
    except UntrustedCacheError as exc:
        ...  # do without the cache, and say so with str(exc)
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

__all__ = ["UntrustedCacheError", "cache_dir", "check_trusted", "fallback_dir",
           "trusted_cache_dir"]


class UntrustedCacheError(OSError):
    """A cache path another user could have written.

    ``str(exc)`` is one line, ``"<path>: <reason>"``; ``exc.path`` is the path.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


def cache_dir() -> Path:
    """The cache directory this user's environment names (it may not exist yet).

    Returns
    -------
    pathlib.Path
        ``$CMPX_CACHE_DIR``, else ``$XDG_CACHE_HOME/cmpx``, else ``~/.cache/cmpx``.
    """
    if os.environ.get("CMPX_CACHE_DIR"):
        return Path(os.environ["CMPX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cmpx"


def fallback_dir() -> Path:
    """Where the cache goes when :func:`cache_dir` cannot be created or written.

    Returns
    -------
    pathlib.Path
        ``<tmp>/cmpx-<uid>``, ``<tmp>`` being :func:`tempfile.gettempdir`.
    """
    return Path(tempfile.gettempdir()) / f"cmpx-{os.geteuid()}"


def _who(uid: int) -> str:
    try:
        import pwd

        return f"uid {uid} ({pwd.getpwuid(uid).pw_name})"
    except (ImportError, KeyError):
        return f"uid {uid}"


def _check_stat(path: Path, st: os.stat_result, *, exact_mode: int | None = None) -> None:
    uid = os.geteuid()
    if st.st_uid != uid:
        raise UntrustedCacheError(path, f"owned by {_who(st.st_uid)}, not by you ({_who(uid)})")
    mode = stat.S_IMODE(st.st_mode)
    if exact_mode is not None and mode != exact_mode:
        raise UntrustedCacheError(path, f"mode {mode:04o}, expected {exact_mode:04o}")
    writable = [who for who, bit in (("group", stat.S_IWGRP), ("others", stat.S_IWOTH))
                if mode & bit]
    if writable:
        raise UntrustedCacheError(path, f"writable by {' and '.join(writable)} (mode {mode:04o})")


def check_trusted(path: str | os.PathLike, st: os.stat_result | None = None) -> Path:
    """Check that only the current user can have written ``path``.

    Parameters
    ----------
    path : path-like
        A cache directory or a file in one.
    st : os.stat_result, optional
        Its status, when the caller already has it (``os.fstat`` of the file
        it opened, so that the file checked is the file read).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    UntrustedCacheError
        If it is owned by another user, writable by group or others, or is
        neither a directory nor a regular file.
    FileNotFoundError
        If it does not exist.
    """
    path = Path(path)
    if st is None:
        st = os.stat(path)
    if not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)):
        raise UntrustedCacheError(path, "neither a directory nor a regular file")
    _check_stat(path, st)
    return path


def _fallback() -> Path:
    """:func:`fallback_dir`, created with mode 0700, or refused.

    It sits in a directory everybody can write to, under a name anybody can
    predict: it is used only if it is a real directory (not a link), owned by
    the user, with mode exactly 0700.
    """
    path = fallback_dir()
    try:
        os.mkdir(path, 0o700)
        os.chmod(path, 0o700)  # whatever the umask
    except FileExistsError:
        pass
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise UntrustedCacheError(path, "a symbolic link, not a directory")
    if not stat.S_ISDIR(st.st_mode):
        raise UntrustedCacheError(path, "not a directory")
    _check_stat(path, st, exact_mode=0o700)
    return path


def trusted_cache_dir() -> Path:
    """The cache directory, created if needed, checked with :func:`check_trusted`.

    :func:`cache_dir`, its symbolic links resolved so that what was checked is
    what is used; if it cannot be created, or is the user's own but read-only,
    :func:`fallback_dir` (mode exactly 0700, no symbolic link).

    Returns
    -------
    pathlib.Path
        An existing directory only the user can write, resolved.

    Raises
    ------
    UntrustedCacheError
        If the directory fails the check. There is no silent fallback then:
        the user named (or owns) a place that others can write, and is told.
    """
    path = cache_dir()
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:  # read-only, or a file in the way
        return _fallback()
    real = check_trusted(path.resolve())
    if not os.access(real, os.W_OK | os.X_OK):
        return _fallback()
    return real
