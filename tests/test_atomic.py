"""cmpx.output.atomic, the one way cmpx writes a whole file: the old file or
the new one, never part of one, and nothing written through a planted name."""

import os
import stat

import pytest

from cmpx.output import atomic
from cmpx.output.atomic import atomic_open, atomic_write
from cmpx.output.tables import write_csv_atomic


def test_text_and_bytes_replace_the_file(tmp_path):
    path = tmp_path / "f.txt"
    atomic_write(path, "é\r\nx\n")  # UTF-8, newlines as given, whatever the locale
    assert path.read_bytes() == "é\r\nx\n".encode()
    atomic_write(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_a_failure_mid_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "f.txt"
    atomic_write(path, "old")
    with pytest.raises(RuntimeError, match="simulated"), atomic_open(path) as f:
        f.write("new, half of it")
        f.flush()
        raise RuntimeError("simulated crash")
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.txt"]  # the temporary file is gone


def test_a_failure_writing_a_table_leaves_the_old_table(tmp_path):
    path = tmp_path / "summary.csv"
    write_csv_atomic(path, [{"a": 1.5, "b": "x"}], ("a", "b"))
    before = path.read_bytes()
    assert before == b"a,b\r\n1.5,x\r\n"
    with pytest.raises(KeyError):  # the second row lacks a column
        write_csv_atomic(path, [{"a": 2.0, "b": "y"}, {"a": 3.0}], ("a", "b"))
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["summary.csv"]


def test_the_file_is_synced_before_the_rename_and_the_directory_after(tmp_path, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(atomic.os, "fsync",
                        lambda fd: (calls.append(("fsync", stat.S_ISDIR(os.fstat(fd).st_mode))),
                                    real_fsync(fd))[1])
    monkeypatch.setattr(atomic.os, "replace",
                        lambda a, b: (calls.append(("replace", None)), real_replace(a, b))[1])
    atomic_write(tmp_path / "f", b"x")
    assert calls == [("fsync", False), ("replace", None), ("fsync", True)]


def test_a_planted_temporary_name_is_not_written_through(tmp_path, monkeypatch):
    victim = tmp_path / "elsewhere"
    victim.write_text("keep")
    monkeypatch.setattr(atomic.secrets, "token_hex", lambda n: "fixed")
    (tmp_path / ".f.fixed.tmp").symlink_to(victim)
    with pytest.raises(FileExistsError):
        atomic_write(tmp_path / "f", "new")
    assert victim.read_text() == "keep" and not (tmp_path / "f").exists()


def test_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        mode = stat.S_IMODE(atomic_write(tmp_path / "a", "x").stat().st_mode)
        assert mode == 0o644  # an ordinary file, not tempfile's 0600
        lib = atomic_write(tmp_path / "b", b"x", file_mode=0o755)
        assert stat.S_IMODE(lib.stat().st_mode) == 0o755
    finally:
        os.umask(old)


def test_bad_modes_are_refused(tmp_path):
    for kwargs in ({"mode": "a"}, {"mode": "wb", "newline": ""}, {"mode": "wb", "encoding": "x"}):
        with pytest.raises(ValueError), atomic_open(tmp_path / "f", **kwargs):
            pass
    assert os.listdir(tmp_path) == []
