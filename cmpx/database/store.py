"""The database of compliant movement primitives, H of eq 22 (Section IV).

``H = {c_k, w_q,k, w_tau,k}, k = 1..L``: every entry is one learned CMP,

* ``c_k``      the task parameter (the query point of eq 23), shape ``(Dc,)``: a
  hole's (x, y) in metres, and, when the task has several tool masses, the
  ``tool_mass`` in kg (the header names each component and its unit);
* ``w_tau,k``  the torque-primitive weights of eq 12, shape ``(N, M)`` (N kernels,
  M joints, in Nm), typically 25 x 7;
* ``w_q,k``    the DMP weights of eq 5, shape ``(D, Nq)``, or nothing (the DMP of
  a hole can be recomputed from the task; then the database stores zero-size
  arrays).

The paper's eq 22 lists only ``{w_tau,k, c_k}``; eq 23 maps a query to both
``[w_q, w_tau]``, so both are kept.

The file it is saved to and loaded from, and how an untrusted one is checked:
:mod:`cmpx.database.archive`.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cmpx.database.archive import (
    FORMAT_NAME,
    FORMAT_VERSION,
    DatabaseError,
    checksum,
    file_error,
    read_archive,
)
from cmpx.output.atomic import atomic_open
from cmpx.provenance import library_versions

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Database",
    "DatabaseError",
    "Entry",
]


class Entry(NamedTuple):
    """One database entry k: ``query`` (Dc,) m, ``w_tau`` (N, M), ``w_q`` (D, Nq), ``meta``."""

    query: np.ndarray
    w_tau: np.ndarray
    w_q: np.ndarray
    meta: dict


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _normalise_json(obj: Any, what: str) -> Any:
    # Round-trip through JSON at the time of add()/construction so that what the
    # caller sees in memory is exactly what a save/load gives back (tuples become
    # lists, numpy scalars Python numbers), and unserialisable values fail early
    # instead of at save time after an hour of learning.
    try:
        return json.loads(json.dumps(obj, default=_json_default))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} is not JSON-serialisable: {exc}") from exc


def _write_npz(fileobj, arrays: Mapping[str, np.ndarray]) -> None:
    """Write the archive members to an open binary file (separate so tests can fail it)."""
    np.savez(fileobj, **arrays)


def _as_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _robot_record(robot: Mapping[str, Any] | None, n_dofs: int) -> dict | None:
    """The header's ``robot`` record, checked: None, or a dict naming the robot,
    its joints (one per TP column, ``n_dofs``) and its model fingerprint."""
    if robot is None:
        return None
    if not isinstance(robot, Mapping):
        raise ValueError(f"robot must be a dict, got {type(robot).__name__}")
    robot = _normalise_json(dict(robot), "robot")
    name, joints, fingerprint = (robot.get(k) for k in ("name", "n_joints", "fingerprint"))
    if not isinstance(name, str) or not name:
        raise ValueError(f"robot needs a name (a non-empty string), got {name!r}")
    if isinstance(joints, bool) or not isinstance(joints, int) or joints != n_dofs:
        # The TPs have one column per joint: another count is a corrupt record.
        raise ValueError(f"robot {name!r} has n_joints={joints!r}, the TPs n_dofs={n_dofs}")
    if not isinstance(fingerprint, str) or not fingerprint:
        raise ValueError(f"robot {name!r} needs a fingerprint (a string), got {fingerprint!r}")
    return robot


def _query_labels(dim: int | None, names, units) -> tuple[tuple | None, tuple | None]:
    """The query's (names, units), checked; (x, y) in metres by default for Dc = 2."""
    if names is None and units is None:
        return (("x", "y"), ("m", "m")) if dim == 2 else (None, None)
    if names is None or units is None:
        raise ValueError("query_names and query_units go together")
    names, units = tuple(names), tuple(units)
    if not all(isinstance(v, str) for v in names + units):
        raise ValueError(f"query_names and query_units must be strings, got {names}, {units}")
    if len(names) != len(units) or (dim is not None and len(names) != dim):
        raise ValueError(f"query_names {list(names)} and query_units {list(units)} must have "
                         f"query_dim={dim} entries")
    if len(set(names)) != len(names):
        raise ValueError(f"query_names repeat a name: {list(names)}")
    return names, units


class Database:
    """The database H of eq 22: L learned CMPs with their task parameters.

    Parameters
    ----------
    n_kernels : int
        N, the number of TP kernels (eq 12).
    n_dofs : int
        M, the number of joints.
    query_dim : int or None
        Dc, the dimension of a task parameter c; None: taken from the first ``add``.
    dmp_shape : (int, int) or None
        (D, Nq) of the DMP weights; (0, 0) means the database stores no DMP weights;
        None: taken from the first ``add`` ((0, 0) if it passes no ``w_q``).
    metadata : dict or None
        Database-level JSON-serialisable information (kernel width, alpha_s, the
        producing config, ...), saved in the file header.
    query_names, query_units : sequence of str or None
        The name and unit of each query component (Dc each); None: (x, y) in
        metres when Dc = 2, else unnamed.
    robot : dict or None
        The arm the TPs are learned on (:func:`cmpx.sim.fingerprint.robot_identity`:
        ``name``, ``n_joints`` = ``n_dofs``, ``fingerprint``, and whatever else it
        records); None: unknown (a file that predates the field).

    Attributes
    ----------
    queries, w_tau, w_q : numpy.ndarray
        Read-only views: ``queries`` (L, Dc) m, ``w_tau`` (L, N, M) Nm,
        ``w_q`` (L, D, Nq) (zero-size when there are no DMP weights).
    library_versions : dict of str to str
        The library versions the loaded file was saved with (``{}`` for a
        database not loaded from a file, or from a file that predates the
        field); :meth:`save` records the current ones. Not compared by ``==``.
    robot : dict or None
        The ``robot`` parameter, saved in the header and compared by ``==``.
    """

    __hash__ = None  # mutable, compared by value

    def __init__(
        self,
        n_kernels: int,
        n_dofs: int,
        query_dim: int | None = None,
        dmp_shape: Sequence[int] | None = None,
        metadata: Mapping[str, Any] | None = None,
        query_names: Sequence[str] | None = None,
        query_units: Sequence[str] | None = None,
        robot: Mapping[str, Any] | None = None,
    ) -> None:
        self.n_kernels = _as_int(n_kernels, "n_kernels", 1)
        self.n_dofs = _as_int(n_dofs, "n_dofs", 1)
        self.query_dim = None if query_dim is None else _as_int(query_dim, "query_dim", 1)
        if dmp_shape is None:
            self.dmp_shape: tuple[int, int] | None = None
        else:
            if len(dmp_shape) != 2:
                raise ValueError(f"dmp_shape must be (D, Nq), got {tuple(dmp_shape)!r}")
            d, nq = (_as_int(s, "dmp_shape", 0) for s in dmp_shape)
            if (d == 0) != (nq == 0):
                raise ValueError(f"dmp_shape must be (D, Nq) with both or neither 0, got {(d, nq)}")
            self.dmp_shape = (d, nq)
        self.metadata: dict = _normalise_json(dict(metadata or {}), "metadata")
        self.query_names, self.query_units = _query_labels(self.query_dim, query_names,
                                                           query_units)
        self.robot: dict | None = _robot_record(robot, self.n_dofs)
        self._queries = np.zeros((0, self.query_dim or 0))
        self._w_tau = np.zeros((0, self.n_kernels, self.n_dofs))
        self._w_q = np.zeros((0, *(self.dmp_shape or (0, 0))))
        self._meta: list[dict] = []
        self.library_versions: dict[str, str] = {}

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return self._w_tau.shape[0]

    def __repr__(self) -> str:
        return (
            f"Database(L={len(self)}, n_kernels={self.n_kernels}, n_dofs={self.n_dofs}, "
            f"query_dim={self.query_dim}, dmp_shape={self.dmp_shape})"
        )

    @staticmethod
    def _view(a: np.ndarray) -> np.ndarray:
        v = a.view()
        v.flags.writeable = False
        return v

    @property
    def queries(self) -> np.ndarray:
        """c_k for all entries, (L, Dc) in metres (read-only)."""
        return self._view(self._queries)

    @property
    def w_tau(self) -> np.ndarray:
        """TP weights w_tau,k, (L, N, M) (read-only)."""
        return self._view(self._w_tau)

    @property
    def w_q(self) -> np.ndarray:
        """DMP weights w_q,k, (L, D, Nq), zero-size when absent (read-only)."""
        return self._view(self._w_q)

    @property
    def has_dmp(self) -> bool:
        """Whether the entries carry DMP weights (D * Nq > 0)."""
        return self.dmp_shape is not None and self.dmp_shape[0] * self.dmp_shape[1] > 0

    @property
    def entry_meta(self) -> list[dict]:
        """Per-entry metadata given to ``add(**meta)``, a list of L dicts (copies)."""
        return copy.deepcopy(self._meta)

    def _index(self, k: int) -> int:
        n = len(self)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"entry index must be an integer, got {k!r}")
        if not -n <= k < n:
            raise IndexError(f"entry {k} out of range for a database of {n} entries")
        return int(k) % n

    def __getitem__(self, k: int) -> Entry:
        k = self._index(k)
        return Entry(
            self._queries[k].copy(),
            self._w_tau[k].copy(),
            self._w_q[k].copy(),
            copy.deepcopy(self._meta[k]),
        )

    def __iter__(self):
        return (self[k] for k in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Database):
            return NotImplemented
        return (
            (self.n_kernels, self.n_dofs, self.query_dim, self.dmp_shape, self.query_names,
             self.query_units)
            == (other.n_kernels, other.n_dofs, other.query_dim, other.dmp_shape,
                other.query_names, other.query_units)
            and self.metadata == other.metadata
            and self.robot == other.robot
            and self._meta == other._meta
            and all(
                a.shape == b.shape and np.array_equal(a, b)
                for a, b in zip(
                    (self._queries, self._w_tau, self._w_q),
                    (other._queries, other._w_tau, other._w_q),
                    strict=True,
                )
            )
        )

    # ---------------------------------------------------------------- mutation
    def add(self, c, w_tau, w_q=None, **meta) -> int:
        """Append one learned CMP and return its index k.

        Parameters
        ----------
        c : array-like (Dc,)
            The task parameter (query point), metres; a scalar is read as (1,).
        w_tau : array-like (N, M)
            TP weights; must match the database's ``n_kernels`` and ``n_dofs``.
        w_q : array-like (D, Nq) or None
            DMP weights; None only when the database stores no DMP weights.
        **meta
            JSON-serialisable per-entry information (epochs, e_p, hole id, ...).
        """
        c = np.atleast_1d(np.array(c, dtype=np.float64))
        if c.ndim != 1 or c.size == 0:
            raise ValueError(f"query c must be a vector (Dc,), got shape {c.shape}")
        if self.query_dim is not None and c.shape[0] != self.query_dim:
            raise ValueError(
                f"query c has dimension {c.shape[0]}, database expects {self.query_dim}"
            )
        w_tau = np.array(w_tau, dtype=np.float64)
        if w_tau.shape != (self.n_kernels, self.n_dofs):
            raise ValueError(
                f"w_tau has shape {w_tau.shape}, database expects "
                f"(n_kernels={self.n_kernels}, n_dofs={self.n_dofs})"
            )
        if w_q is None:
            if self.has_dmp:
                raise ValueError(
                    f"w_q is required: the database stores DMP weights {self.dmp_shape}"
                )
            w_q = np.zeros((0, 0))
        else:
            w_q = np.array(w_q, dtype=np.float64)
            if w_q.ndim != 2:
                raise ValueError(f"w_q must be (D, Nq), got shape {w_q.shape}")
            expected = self.dmp_shape if self.dmp_shape is not None else w_q.shape
            if w_q.shape != tuple(expected):
                raise ValueError(f"w_q has shape {w_q.shape}, database expects {tuple(expected)}")
        for name, a in (("c", c), ("w_tau", w_tau), ("w_q", w_q)):
            if not np.all(np.isfinite(a)):
                # One NaN in H would poison every later generalization (eq 23).
                raise ValueError(f"{name} contains non-finite values")
        meta = _normalise_json(meta, "entry metadata")

        if self.query_dim is None:
            if self.query_names is not None and len(self.query_names) != c.shape[0]:
                raise ValueError(f"query c has dimension {c.shape[0]}, the database's "
                                 f"query_names {list(self.query_names)} name "
                                 f"{len(self.query_names)}")
            self.query_dim = c.shape[0]
            self._queries = np.zeros((0, self.query_dim))
            if self.query_names is None:
                self.query_names, self.query_units = _query_labels(self.query_dim, None, None)
        if self.dmp_shape is None:
            self.dmp_shape = (int(w_q.shape[0]), int(w_q.shape[1]))
            self._w_q = np.zeros((0, *self.dmp_shape))
        self._queries = np.concatenate([self._queries, c[None]], axis=0)
        self._w_tau = np.concatenate([self._w_tau, w_tau[None]], axis=0)
        self._w_q = np.concatenate([self._w_q, w_q.reshape(1, *self.dmp_shape)], axis=0)
        self._meta.append(meta)
        return len(self) - 1

    def remove(self, k: int) -> Entry:
        """Delete entry k in place and return it."""
        k = self._index(k)
        entry = self[k]
        self._queries = np.delete(self._queries, k, axis=0)
        self._w_tau = np.delete(self._w_tau, k, axis=0)
        self._w_q = np.delete(self._w_q, k, axis=0)
        del self._meta[k]
        return entry

    def copy(self) -> Database:
        """A deep copy."""
        return self.subset(range(len(self)))

    def subset(self, indices) -> Database:
        """A copy holding only the entries ``indices`` (in that order)."""
        idx = [self._index(k) for k in indices]
        out = Database(self.n_kernels, self.n_dofs, self.query_dim, self.dmp_shape, self.metadata,
                       self.query_names, self.query_units, self.robot)
        out._queries = self._queries[idx].copy()
        out._w_tau = self._w_tau[idx].copy()
        out._w_q = self._w_q[idx].copy()
        out._meta = [copy.deepcopy(self._meta[k]) for k in idx]
        out.library_versions = dict(self.library_versions)
        return out

    def without(self, k: int) -> Database:
        """A copy with every entry but k (the leave-one-out database)."""
        k = self._index(k)
        return self.subset(i for i in range(len(self)) if i != k)

    # ---------------------------------------------------------- generalization
    def flat_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """The regression targets of eq 23: ``(w_q (L, D*Nq), w_tau (L, N*M))``, row-major."""
        n = len(self)
        d, nq = self.dmp_shape or (0, 0)
        return (self._w_q.reshape(n, d * nq).copy(),
                self._w_tau.reshape(n, self.n_kernels * self.n_dofs).copy())

    def generalize(self, query, generalizer="gpr", **params):
        """F of eq 23 for ``query`` (Dc,) or (Q, Dc); see ``estimate_initial``."""
        from .generalize import estimate_initial

        return estimate_initial(self, query, generalizer, **params)

    # ---------------------------------------------------------------- file I/O
    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "queries": np.ascontiguousarray(self._queries, dtype="<f8"),
            "w_tau": np.ascontiguousarray(self._w_tau, dtype="<f8"),
            "w_q": np.ascontiguousarray(self._w_q, dtype="<f8"),
        }

    def _header(self, arrays: Mapping[str, np.ndarray]) -> dict:
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "n_kernels": self.n_kernels,
            "n_dofs": self.n_dofs,
            "query_dim": self.query_dim,
            "query_names": None if self.query_names is None else list(self.query_names),
            "query_units": None if self.query_units is None else list(self.query_units),
            "dmp_shape": None if self.dmp_shape is None else list(self.dmp_shape),
            "n_entries": len(self),
            "metadata": self.metadata,
            "robot": self.robot,
            "entry_meta": self._meta,
            "library_versions": library_versions(),
            "sha256": checksum(arrays),
        }

    def save(self, path) -> Path:
        """Write the database to ``path`` (exactly that name) atomically.

        Through :func:`cmpx.output.atomic.atomic_open`: a crash or an exception
        at any point leaves either the old file or the new one, never a partial
        file.

        Parameters
        ----------
        path : path-like
            The ``.npz`` file to write.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        path = Path(path)
        arrays = self._arrays()
        header = json.dumps(self._header(arrays), sort_keys=True, default=_json_default)
        members = {"header": np.frombuffer(header.encode("utf-8"), dtype=np.uint8), **arrays}
        with atomic_open(path, "wb") as f:
            _write_npz(f, members)
        return path

    @classmethod
    def load(
        cls,
        path,
        n_kernels: int | None = None,
        n_dofs: int | None = None,
        query_dim: int | None = None,
    ) -> Database:
        """Read a database written by :meth:`save` (parsed, never unpickled).

        Parameters
        ----------
        path : path-like
            The ``.npz`` file.
        n_kernels, n_dofs, query_dim : int, optional
            When given, must match the file (a TP of another kernel count is
            meaningless to the current learner).

        Returns
        -------
        Database
            With :attr:`library_versions` from the header (``{}`` if absent)
            and :attr:`robot` (None if absent: the robot is not compared here,
            see :func:`cmpx.seeding.load_database`).

        Raises
        ------
        DatabaseError
            On every problem, with a one-line message naming the file.
        """
        path = Path(path)
        header, arrays = read_archive(path)

        def fail(msg: str) -> DatabaseError:
            return file_error(path, msg)

        try:
            db = cls(header["n_kernels"], header["n_dofs"], header["query_dim"],
                     header["dmp_shape"], header["metadata"], header.get("query_names"),
                     header.get("query_units"), header.get("robot"))
        except (TypeError, ValueError) as exc:
            raise fail(f"invalid header ({exc})") from exc
        n = header["n_entries"]
        meta = header["entry_meta"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise fail(f"invalid header (n_entries={n!r})")
        if not (isinstance(meta, list) and len(meta) == n
                and all(isinstance(m, dict) for m in meta)):
            raise fail(f"invalid header (entry_meta is not a list of {n} dicts)")
        expected_shapes = {
            "queries": (n, db.query_dim or 0),
            "w_tau": (n, db.n_kernels, db.n_dofs),
            "w_q": (n, *(db.dmp_shape or (0, 0))),
        }
        for key, shape in expected_shapes.items():
            a = arrays[key]
            if a.dtype != np.float64 or a.shape != shape:
                raise fail(f"array {key!r} is {a.dtype} {a.shape}, header implies float64 {shape}")
            if not np.all(np.isfinite(a)):
                raise fail(f"array {key!r} holds non-finite values")

        for name, want, have in (("n_kernels", n_kernels, db.n_kernels),
                                 ("n_dofs", n_dofs, db.n_dofs),
                                 ("query_dim", query_dim, db.query_dim)):
            if name == "query_dim" and want is not None and have is None and n == 0:
                # An empty database that never saw a query has no dimension yet.
                db.query_dim = want
                db._queries = np.zeros((0, want))
                arrays["queries"] = db._queries
                continue
            if want is not None and want != have:
                raise fail(f"expected {name}={want}, file has {have}")

        db._queries = arrays["queries"].copy()
        db._w_tau = arrays["w_tau"].copy()
        db._w_q = arrays["w_q"].copy()
        db._meta = meta
        versions = header.get("library_versions", {})
        if not (isinstance(versions, dict)
                and all(isinstance(v, str) for v in versions.values())):
            raise fail("invalid header (library_versions is not a dict of version strings)")
        db.library_versions = versions
        return db
