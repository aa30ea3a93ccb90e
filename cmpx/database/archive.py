"""The database's file: its format, its checksum, and an untrusted file read back.

File format (a single ``.npz``, read with ``allow_pickle=False``)::

    header    uint8 (B,)        UTF-8 JSON, see below
    queries   float64 (L, Dc)   c_k, metres
    w_tau     float64 (L, N, M) TP weights, Nm
    w_q       float64 (L, D, Nq) DMP weights (zero-size when absent)

The JSON header holds ``format`` ("cmpx-database"), ``format_version`` (1),
``n_kernels`` (N), ``n_dofs`` (M), ``query_dim`` (Dc or null for an empty
database that never saw a query), ``dmp_shape`` ([D, Nq] or null), ``n_entries``
(L), ``query_names`` and ``query_units`` (one string per query component, e.g.
["x", "y", "tool_mass"] and ["m", "m", "kg"]; absent in older files, which
load as ["x", "y"] and ["m", "m"] when Dc = 2 and as null otherwise),
``metadata`` (database-level dict: kernel width, alpha_s, the config that
produced it, ...), ``robot`` (the arm the TPs were learned on: a dict with at
least ``name``, ``n_joints`` (= ``n_dofs``) and ``fingerprint``, see
:func:`cmpx.sim.fingerprint.robot_identity`; null or absent in files written
before databases recorded it, which load with ``Database.robot`` None;
readers older than the field ignore it, so ``format_version`` stays 1),
``entry_meta`` (one dict per entry, from ``add(**meta)``),
``library_versions`` (:func:`cmpx.provenance.library_versions` of the process
that saved the file; absent in files of older versions, which load as ``{}``) and
``sha256``: the SHA-256 over, for each of ``queries``, ``w_tau``, ``w_q`` in that
order, the array's name, dtype string, shape and C-order bytes.  The header is not
in the checksum; the zip container's per-member CRC-32 guards it against bit rot,
and every field is validated on load: the format and the arrays here
(:func:`read_archive`), the fields' values by the ``Database`` built from them
(:meth:`cmpx.database.store.Database.load`).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

FORMAT_NAME = "cmpx-database"
FORMAT_VERSION = 1
#: The archive's array members, in the order the checksum reads them.
ARRAY_KEYS = ("queries", "w_tau", "w_q")
#: The header fields every file has (the others are absent in older files).
REQUIRED_FIELDS = ("n_kernels", "n_dofs", "query_dim", "dmp_shape", "n_entries",
                   "metadata", "entry_meta", "sha256")


class DatabaseError(ValueError):
    """A database file cannot be loaded; the message is one line naming the file."""


def file_error(path: Path, msg: str) -> DatabaseError:
    """The one-line error about the database file ``path``."""
    return DatabaseError(f"database {str(path)!r}: " + " ".join(str(msg).split()))


def checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """The header's ``sha256`` of the array members (see the module docstring)."""
    h = hashlib.sha256()
    for key in ARRAY_KEYS:
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(tuple(int(s) for s in a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def read_archive(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and the arrays of a database file, its format and checksum checked.

    Parameters
    ----------
    path : pathlib.Path
        The ``.npz`` file (parsed, never unpickled).

    Returns
    -------
    header : dict
        The JSON header, of this format and version, with every field of
        ``REQUIRED_FIELDS`` (their values are not checked here).
    arrays : dict of str to numpy.ndarray
        ``queries``, ``w_tau`` and ``w_q`` as stored (shapes and dtypes not
        checked here), matching the header's checksum.

    Raises
    ------
    DatabaseError
        On every problem, with a one-line message naming the file.
    """
    members = _members(path)
    header = _header(path, members.pop("header"))
    if checksum(members) != header["sha256"]:
        raise file_error(path, "checksum mismatch (the arrays are not those that were saved)")
    return header, members


def _members(path: Path) -> dict[str, np.ndarray]:
    """The archive's members ``header`` and ``ARRAY_KEYS``, read."""
    if not path.exists():
        raise file_error(path, "no such file")
    if not path.is_file():
        raise file_error(path, "not a regular file")
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except OSError as exc:
        raise file_error(path, f"cannot read ({exc})") from exc
    if not magic:
        raise file_error(path, "empty file")
    if magic != b"PK\x03\x04":
        # Checked here because np.load would read anything else as a pickle and
        # answer with advice to unpickle it, which is the wrong advice for a
        # database that is just not one.
        raise file_error(path, "not an npz archive (no zip signature)")

    members: dict[str, np.ndarray] = {}
    try:
        npz = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise file_error(path, f"not an npz archive ({exc})") from exc
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise file_error(path, f"not a readable npz archive, truncated or corrupt ({exc})") from exc
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise file_error(path, "not an npz archive (a single .npy array)")
    with npz:
        for key in ("header", *ARRAY_KEYS):
            if key not in npz.files:
                raise file_error(path, f"missing archive member {key!r}")
            try:
                members[key] = npz[key]
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
                raise file_error(path, f"corrupt archive member {key!r} ({exc})") from exc
    return members


def _header(path: Path, raw: np.ndarray) -> dict:
    """The JSON header from its archive member, of this format and version."""
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise file_error(path, f"header is {raw.dtype} {raw.shape}, expected a uint8 vector")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise file_error(path, f"corrupt header ({exc})") from exc
    if not isinstance(header, dict):
        raise file_error(path, "corrupt header (not a JSON object)")

    fmt = header.get("format")
    if fmt != FORMAT_NAME:
        raise file_error(path, f"not a {FORMAT_NAME} file (format {fmt!r})")
    version = header.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise file_error(
            path, f"format_version {version!r}, this code reads format_version {FORMAT_VERSION}"
        )
    for field in REQUIRED_FIELDS:
        if field not in header:
            raise file_error(path, f"header lacks field {field!r}")
    return header
