"""Atomic file replacement: the one way cmpx writes a whole file.

A reader (another process, or a later run after a crash) sees either the old
file or the new one, never a partial one: the bytes go to a temporary file in
the target's own directory (a rename is atomic only within one filesystem),
that file is fsync'ed, renamed over the target, and the directory is fsync'ed
so that the rename itself survives a power loss.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def fsync_dir(directory: Path) -> None:
    """Make a rename (or a new file) in ``directory`` durable.

    Best effort: some filesystems do not let a directory be opened or synced,
    and by then the data is already safe in the file.

    Parameters
    ----------
    directory : path-like
        The directory whose entries changed.
    """
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", *, newline: str | None = None,
                file_mode: int = 0o666, encoding: str | None = None) -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` when the block ends without error.

    Parameters
    ----------
    path : path-like
        The file to write (exactly that name).
    mode : {"w", "wb"}
        Text or binary.
    newline : str, optional
        As for :func:`open` in text mode (``""`` for the csv module).
    file_mode : int
        Permissions before the umask (0o666: as for any ordinary file;
        ``tempfile`` would force 0600).
    encoding : str, optional
        Text mode only; default UTF-8, whatever the locale.

    Yields
    ------
    file object
        Write to it; on an exception the temporary file is removed and
        ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    if mode == "wb" and (newline is not None or encoding is not None):
        raise ValueError("newline and encoding apply to text mode only")
    if mode == "w" and encoding is None:
        encoding = "utf-8"
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    tmp = directory / f".{path.name}.{secrets.token_hex(6)}.tmp"
    # O_EXCL: never write through a file (or a link) someone else put there.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, file_mode)
    try:
        with os.fdopen(fd, mode, newline=newline, encoding=encoding) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(directory)


def atomic_write(path: str | os.PathLike, data: str | bytes, *, file_mode: int = 0o666) -> Path:
    """Replace ``path`` by ``data`` atomically.

    Parameters
    ----------
    path : path-like
        The file to write (exactly that name).
    data : str or bytes
        The whole content; text is written as UTF-8, newlines as given.
    file_mode : int
        As for :func:`atomic_open`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    binary = isinstance(data, bytes)
    with atomic_open(path, "wb" if binary else "w", newline=None if binary else "",
                     file_mode=file_mode, encoding=None if binary else "utf-8") as f:
        f.write(data)
    return Path(path)
