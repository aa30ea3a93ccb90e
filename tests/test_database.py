"""The CMP database H (eq 22): contents, atomic saving and every load failure."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from cmpx.database import FORMAT_VERSION, Database, DatabaseError
from cmpx.database import store as store_mod

N, M, D, NQ = 25, 7, 3, 30


def _diamond():
    c0 = np.array([0.55, 0.0])
    return [c0 + 0.05 * np.array([i, j])
            for i in range(-2, 3) for j in range(-2, 3) if abs(i) + abs(j) <= 2]


def _database(n_entries=13, with_dmp=True, seed=0) -> Database:
    rng = np.random.default_rng(seed)
    db = Database(
        N, M,
        metadata={"kernel_width": "1/dc^2", "alpha_s": 2.0,
                  "config": {"learner": {"alpha_t": 20, "beta_t": 5, "lam": 0.995}}},
    )
    for k, c in enumerate(_diamond()[:n_entries]):
        db.add(
            c,
            rng.normal(size=(N, M)),
            rng.normal(size=(D, NQ)) if with_dmp else None,
            epochs=int(rng.integers(1, 8)),
            e_p=np.float64(rng.uniform(5, 10)),  # numpy scalar: stored as a float
            hole=k,
        )
    return db


def _assert_one_line_naming(exc: pytest.ExceptionInfo, path) -> str:
    msg = str(exc.value)
    assert isinstance(exc.value, ValueError)
    assert "\n" not in msg and "\r" not in msg, msg
    assert str(path) in msg, msg
    return msg


def _rewrite(path, **changes):
    """Rewrite an npz member by member (header as a dict) without fixing the checksum."""
    with np.load(path, allow_pickle=False) as z:
        members = {k: z[k] for k in z.files}
    header = json.loads(members["header"].tobytes().decode())
    for key, value in changes.items():
        if key in header:
            header[key] = value
        else:
            members[key] = value
    members["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with open(path, "wb") as f:
        np.savez(f, **members)


# ---------------------------------------------------------------- contents


def test_add_validates_shapes_and_values():
    db = Database(N, M)
    with pytest.raises(ValueError, match=r"w_tau has shape \(20, 7\).*n_kernels=25"):
        db.add([0.5, 0.0], np.zeros((20, M)))
    with pytest.raises(ValueError, match="non-finite"):
        db.add([0.5, 0.0], np.full((N, M), np.nan))
    db.add([0.5, 0.0], np.zeros((N, M)))  # no w_q: DMP weights absent from now on
    assert db.w_q.shape == (1, 0, 0) and db.queries.shape == (1, 2)
    with pytest.raises(ValueError, match="dimension 3"):
        db.add([0.5, 0.0, 0.1], np.zeros((N, M)))
    with pytest.raises(ValueError, match="w_q has shape"):
        db.add([0.5, 0.0], np.zeros((N, M)), np.zeros((D, NQ)))
    with pytest.raises(ValueError, match="JSON"):
        db.add([0.5, 0.0], np.zeros((N, M)), note=object())
    assert len(db) == 1  # failed adds leave no trace

    with_dmp = Database(N, M)
    with_dmp.add([0.5, 0.0], np.zeros((N, M)), np.zeros((D, NQ)))
    with pytest.raises(ValueError, match="w_q is required"):
        with_dmp.add([0.6, 0.0], np.zeros((N, M)))


def test_arrays_are_read_only_and_add_copies():
    db = Database(N, M)
    w = np.ones((N, M))
    db.add([0.5, 0.0], w)
    w[:] = 7.0
    assert np.all(db.w_tau == 1.0)
    with pytest.raises(ValueError):
        db.w_tau[0, 0, 0] = 3.0


def test_without_and_remove():
    db = _database()
    loo = db.without(4)
    assert len(db) == 13 and len(loo) == 12
    keep = [k for k in range(13) if k != 4]
    np.testing.assert_array_equal(loo.queries, db.queries[keep])
    np.testing.assert_array_equal(loo.w_tau, db.w_tau[keep])
    np.testing.assert_array_equal(loo.w_q, db.w_q[keep])
    assert loo.entry_meta == [db.entry_meta[k] for k in keep]
    assert loo.metadata == db.metadata

    entry = db[-1]
    removed = db.remove(-1)
    assert len(db) == 12
    np.testing.assert_array_equal(removed.w_tau, entry.w_tau)
    assert removed.meta["hole"] == 12
    with pytest.raises(IndexError):
        db.without(12)


# ------------------------------------------------------------ save / load


@pytest.mark.parametrize("with_dmp", [True, False])
def test_round_trip_is_identical(tmp_path, with_dmp):
    db = _database(with_dmp=with_dmp)
    path = db.save(tmp_path / "h.npz")
    back = Database.load(path, n_kernels=N, n_dofs=M)
    assert back == db
    for name in ("queries", "w_tau", "w_q"):
        a, b = getattr(db, name), getattr(back, name)
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    assert back.metadata == db.metadata
    assert back.entry_meta == db.entry_meta
    assert back.entry_meta[3]["e_p"] == pytest.approx(db.entry_meta[3]["e_p"], abs=0)
    assert (back.n_kernels, back.n_dofs, back.query_dim) == (N, M, 2)
    assert back.dmp_shape == ((D, NQ) if with_dmp else (0, 0))


def test_empty_database_round_trip(tmp_path):
    db = Database(N, M, metadata={"alpha_s": 2.0})
    back = Database.load(db.save(tmp_path / "empty.npz"))
    assert back == db and len(back) == 0
    assert back.query_dim is None and back.dmp_shape is None
    # The learner knows its query dimension even if the file does not yet.
    assert Database.load(tmp_path / "empty.npz", query_dim=2).queries.shape == (0, 2)


def test_header_fields(tmp_path):
    path = _database(n_entries=5).save(tmp_path / "h.npz")
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == {"header", "queries", "w_tau", "w_q"}
        header = json.loads(z["header"].tobytes().decode())
    assert header["format"] == "cmpx-database"
    assert header["format_version"] == FORMAT_VERSION == 1
    assert (header["n_kernels"], header["n_dofs"], header["query_dim"]) == (N, M, 2)
    assert header["dmp_shape"] == [D, NQ] and header["n_entries"] == 5
    assert header["metadata"]["alpha_s"] == 2.0
    assert len(header["sha256"]) == 64


def test_overwrite_replaces_and_leaves_no_temporary_files(tmp_path):
    path = tmp_path / "h.npz"
    _database(n_entries=3).save(path)
    new = _database(n_entries=7, seed=1)
    new.save(path)
    assert Database.load(path) == new
    assert os.listdir(tmp_path) == ["h.npz"]


def test_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "h.npz"
    old = _database(n_entries=4)
    old.save(path)
    before = path.read_bytes()

    real = store_mod._write_npz

    def half_then_crash(fileobj, members):
        import io

        buf = io.BytesIO()
        real(buf, members)
        fileobj.write(buf.getvalue()[: len(buf.getvalue()) // 2])
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(store_mod, "_write_npz", half_then_crash)
    with pytest.raises(OSError, match="simulated"):
        _database(n_entries=9, seed=3).save(path)
    assert path.read_bytes() == before
    assert Database.load(path) == old
    assert os.listdir(tmp_path) == ["h.npz"]  # the partial temporary file is gone


def test_save_goes_through_the_atomic_helper(tmp_path, monkeypatch):
    """fsync of the file before the rename, of the directory after it."""
    from cmpx.output import atomic

    calls = []
    real_fsync, real_replace, real_dir = os.fsync, os.replace, atomic.fsync_dir
    monkeypatch.setattr(atomic.os, "fsync",
                        lambda fd: (calls.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(atomic.os, "replace",
                        lambda a, b: (calls.append("replace"), real_replace(a, b))[1])
    monkeypatch.setattr(atomic, "fsync_dir", lambda d: (calls.append("dir"), real_dir(d))[1])
    _database(n_entries=2).save(tmp_path / "h.npz")
    assert calls == ["fsync", "replace", "dir", "fsync"]  # the last: the directory's


def _header_without(path, key):
    with np.load(path, allow_pickle=False) as z:
        members = {k: z[k] for k in z.files}
    header = json.loads(members["header"].tobytes().decode())
    del header[key]
    members["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with open(path, "wb") as f:
        np.savez(f, **members)


def test_the_header_records_the_library_versions(tmp_path):
    from cmpx.provenance import DISTRIBUTIONS, library_versions

    db = _database(n_entries=3)
    assert db.library_versions == {}  # never saved nor loaded
    path = db.save(tmp_path / "h.npz")
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(z["header"].tobytes().decode())
    assert header["library_versions"] == library_versions()
    assert sorted(header["library_versions"]) == sorted(DISTRIBUTIONS)
    assert header["library_versions"]["numpy"] == np.__version__
    back = Database.load(path)
    assert back.library_versions == library_versions()
    assert back == db  # versions are provenance, not content
    assert back.without(0).library_versions == back.library_versions


def test_a_header_without_library_versions_loads(tmp_path):
    path = _database(n_entries=3).save(tmp_path / "h.npz")
    _header_without(path, "library_versions")  # a file of an older cmpx
    back = Database.load(path)
    assert back == _database(n_entries=3) and back.library_versions == {}


def test_library_versions_of_the_wrong_type_are_refused(tmp_path):
    path = _database(n_entries=2).save(tmp_path / "h.npz")
    _rewrite(path, library_versions={"numpy": 2})
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "library_versions" in _assert_one_line_naming(exc, path)


# --------------------------------------------------------------- failures


def test_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "no such file" in _assert_one_line_naming(exc, path)


def test_truncated_file(tmp_path):
    path = _database().save(tmp_path / "h.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "truncated" in _assert_one_line_naming(exc, path)


@pytest.mark.parametrize("content", [b"", b"this is not a database\n", b"\x93NUMPY garbage"])
def test_not_an_npz(tmp_path, content):
    path = tmp_path / "h.npz"
    path.write_bytes(content)
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    msg = _assert_one_line_naming(exc, path)
    assert "pickle" not in msg  # np.load's advice to unpickle is wrong here


def test_single_npy_array_is_rejected(tmp_path):
    path = tmp_path / "h.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "npz" in _assert_one_line_naming(exc, path)


def test_corrupt_bytes(tmp_path):
    path = _database().save(tmp_path / "h.npz")
    data = bytearray(path.read_bytes())
    # Flip bytes inside the w_tau member's payload (located by its known values).
    start = data.find(Database.load(path).w_tau.tobytes()[:64])
    assert start > 0
    for i in range(start + 100, start + 140):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "corrupt" in _assert_one_line_naming(exc, path)


def test_other_format_version(tmp_path):
    path = _database().save(tmp_path / "h.npz")
    _rewrite(path, format_version=2)
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "format_version 2" in _assert_one_line_naming(exc, path)


def test_other_format_name(tmp_path):
    path = _database().save(tmp_path / "h.npz")
    _rewrite(path, format="someone-elses-format")
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "cmpx-database" in _assert_one_line_naming(exc, path)


def test_checksum_mismatch(tmp_path):
    db = _database()
    path = db.save(tmp_path / "h.npz")
    tampered = db.w_tau.copy()
    tampered[3, 4, 5] += 1e-9  # a valid archive whose arrays differ from the header's
    _rewrite(path, w_tau=tampered)
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "checksum" in _assert_one_line_naming(exc, path)


def test_missing_member(tmp_path):
    path = _database().save(tmp_path / "h.npz")
    with np.load(path, allow_pickle=False) as z:
        members = {k: z[k] for k in z.files if k != "w_q"}
    with open(path, "wb") as f:
        np.savez(f, **members)
    with pytest.raises(DatabaseError) as exc:
        Database.load(path)
    assert "w_q" in _assert_one_line_naming(exc, path)


def test_other_n_kernels_or_n_dofs(tmp_path):
    db = Database(20, 6)
    db.add([0.55, 0.0], np.zeros((20, 6)))
    path = db.save(tmp_path / "h.npz")
    with pytest.raises(DatabaseError) as exc:
        Database.load(path, n_kernels=25, n_dofs=6)
    assert "expected n_kernels=25, file has 20" in _assert_one_line_naming(exc, path)
    with pytest.raises(DatabaseError) as exc:
        Database.load(path, n_kernels=20, n_dofs=7)
    assert "expected n_dofs=7, file has 6" in _assert_one_line_naming(exc, path)
    assert len(Database.load(path, n_kernels=20, n_dofs=6)) == 1
