"""The cache is trusted only if nobody but the user could have written it.

Each way another user could have planted the native library (a cache
directory or a library file owned by someone else, a directory group or
others can write, a temporary-directory fallback made by someone else) is
refused: ``engine=auto`` runs the numpy loop and says so in one line naming
the path, ``engine=native`` exits 2 with that line before any output
directory exists. CI runs as root, so "another user" is made with os.chown.
"""

import os
import stat
import tempfile

import pytest

from cmpx import cache, native
from cmpx.cache import UntrustedCacheError, check_trusted, trusted_cache_dir

OTHER_UID = 54321  # no such user needs to exist for chown
as_root = pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")


@pytest.fixture
def fresh(monkeypatch):
    """No library loaded yet, no warning printed yet, in this process."""
    from cmpx import execution

    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setattr(execution, "_warned", [])


def _fallback_env(tmp_path, monkeypatch):
    """A cache directory that cannot be created (under a regular file), so the
    fallback in a temporary directory of this test's own is used."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("CMPX_CACHE_DIR", str(blocker / "cache"))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp / f"cmpx-{os.geteuid()}"


def _other_owner(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    d.mkdir(mode=0o700)
    os.chown(d, OTHER_UID, -1)
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    return d, f"owned by uid {OTHER_UID}"


def _writable_by(mode, words):
    def setup(tmp_path, monkeypatch):
        d = tmp_path / "cache"
        d.mkdir()
        os.chmod(d, mode)
        monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
        return d, f"writable by {words}"
    return setup


def _library_of_other_owner(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    d.mkdir(mode=0o700)
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    lib = d / native.library_name(native._compiler() or ["cc"])
    lib.write_bytes(b"\x7fELF planted")  # never loaded: refused first
    os.chmod(lib, 0o755)
    os.chown(lib, OTHER_UID, -1)
    return lib, f"owned by uid {OTHER_UID}"


def _library_group_writable(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    d.mkdir(mode=0o700)
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    lib = d / native.library_name(native._compiler() or ["cc"])
    lib.write_bytes(b"\x7fELF planted")
    os.chmod(lib, 0o775)
    return lib, "writable by group"


def _fallback_of_other_owner(tmp_path, monkeypatch):
    fb = _fallback_env(tmp_path, monkeypatch)
    fb.mkdir(mode=0o700)
    os.chown(fb, OTHER_UID, -1)
    return fb, f"owned by uid {OTHER_UID}"


def _fallback_wrong_mode(tmp_path, monkeypatch):
    fb = _fallback_env(tmp_path, monkeypatch)
    fb.mkdir()
    os.chmod(fb, 0o755)  # not writable by others, but not the 0700 cmpx makes
    return fb, "mode 0755, expected 0700"


def _fallback_symlink(tmp_path, monkeypatch):
    fb = _fallback_env(tmp_path, monkeypatch)
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    fb.symlink_to(target)
    return fb, "symbolic link"


REFUSED = {
    "directory owned by another user": pytest.param(_other_owner, marks=as_root),
    "world-writable directory": pytest.param(_writable_by(0o707, "others")),
    "group-writable directory": pytest.param(_writable_by(0o770, "group")),
    "library owned by another user": pytest.param(_library_of_other_owner, marks=as_root),
    "group-writable library": pytest.param(_library_group_writable),
    "fallback owned by another user": pytest.param(_fallback_of_other_owner, marks=as_root),
    "fallback of another mode": pytest.param(_fallback_wrong_mode),
    "fallback a symbolic link": pytest.param(_fallback_symlink),
}


@pytest.fixture(scope="module")
def scene():
    import numpy as np

    from cmpx.config import default_conf
    from cmpx.sim import compile_scene
    from cmpx.sim.batch import SceneBatch

    conf = default_conf()
    return SceneBatch(compile_scene(conf.robot, conf.task), np.asarray(conf.task.holes)[:1],
                      nthread=1)


@pytest.mark.parametrize("setup", REFUSED.values(), ids=REFUSED.keys())
def test_a_cache_others_could_write_is_refused(setup, tmp_path, monkeypatch, fresh, capsys,
                                               scene):
    from cmpx import execution
    from cmpx.cli import main

    path, reason = setup(tmp_path, monkeypatch)
    before = sorted(p.name for p in path.parent.iterdir())

    # the check itself: one line, "<path>: <reason>"
    with pytest.raises(UntrustedCacheError) as exc:
        check_trusted(trusted_cache_dir() / path.name if path.suffix == ".so"
                      else trusted_cache_dir())
    assert str(exc.value) == f"{exc.value.path}: {exc.value.reason}"
    assert str(exc.value).startswith(str(path)) and reason in str(exc.value)
    assert "\n" not in str(exc.value)

    # engine=auto: the numpy loop, and one line naming the path and the reason
    assert native.load() is None
    assert native.unavailable().startswith(str(path)) and reason in native.unavailable()
    capsys.readouterr()
    assert execution._use_native(scene, "auto") is False
    assert execution._use_native(scene, "auto") is False  # said once only
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and reason in err[0] and "numpy" in err[0]

    # engine=native: exit 2 with that line, before any output directory
    out = tmp_path / "run"
    assert main(["learn", "engine=native", f"hydra.run.dir={out}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and reason in err[0]
    assert not out.exists()
    # nothing was built into (or beside) the refused place
    assert sorted(p.name for p in path.parent.iterdir()) == before


@pytest.mark.slow  # a fresh interpreter
def test_engine_native_exits_2_from_the_command_line(cmpx, tmp_path):
    cache_path = tmp_path / "shared-cache"
    cache_path.mkdir()
    os.chmod(cache_path, 0o777)
    out = cmpx("learn", "engine=native", "hydra.run.dir=run",
               env={"CMPX_CACHE_DIR": str(cache_path)})
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{cache_path}: writable by group and others" in lines[0]
    assert not (cmpx.cwd / "run").exists()


@pytest.mark.slow  # a build from scratch
@pytest.mark.skipif(native._compiler() is None, reason="no C compiler")
def test_the_users_own_cache_builds_and_loads(tmp_path, monkeypatch, fresh):
    d = tmp_path / "home" / ".cache" / "cmpx"
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    old = os.umask(0o002)  # a umask that would make group-writable files
    try:
        assert native.load() is not None, native.unavailable()
    finally:
        os.umask(old)
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    (lib,) = d.glob("loop-*.so")
    assert not stat.S_IMODE(lib.stat().st_mode) & 0o022
    assert sorted(p.name for p in d.iterdir()) == [lib.name]  # no build leftovers


def test_an_existing_cache_of_the_user_is_kept_as_it_is(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    d.mkdir()
    os.chmod(d, 0o755)  # what an older cmpx (or mkdir -p) made: fine
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    assert trusted_cache_dir() == d.resolve()
    assert stat.S_IMODE(d.stat().st_mode) == 0o755


def test_the_fallback_is_made_private(tmp_path, monkeypatch):
    fb = _fallback_env(tmp_path, monkeypatch)
    old = os.umask(0)
    try:
        assert trusted_cache_dir() == fb == cache.fallback_dir()
    finally:
        os.umask(old)
    st = os.lstat(fb)
    assert stat.S_ISDIR(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o700
    assert st.st_uid == os.geteuid()
    assert trusted_cache_dir() == fb  # and accepted the next time


def test_a_link_to_a_trusted_directory_is_resolved(tmp_path, monkeypatch):
    real = tmp_path / "disk" / "cache"
    real.mkdir(parents=True)
    link = tmp_path / "cache-link"
    link.symlink_to(real)
    monkeypatch.setenv("CMPX_CACHE_DIR", str(link))
    assert trusted_cache_dir() == real.resolve()


@as_root
def test_a_link_to_a_directory_of_another_user_is_refused(tmp_path, monkeypatch):
    real = tmp_path / "theirs"
    real.mkdir()
    os.chown(real, OTHER_UID, -1)
    link = tmp_path / "cache-link"
    link.symlink_to(real)
    monkeypatch.setenv("CMPX_CACHE_DIR", str(link))
    with pytest.raises(UntrustedCacheError, match=f"{real.resolve()}: owned by uid {OTHER_UID}"):
        trusted_cache_dir()


def test_a_cache_entry_that_is_no_regular_file_is_refused(tmp_path):
    fifo = tmp_path / "entry"
    os.mkfifo(fifo)
    with pytest.raises(UntrustedCacheError, match="neither a directory nor a regular file"):
        check_trusted(fifo)


def test_a_read_only_cache_of_the_user_falls_back_to_the_private_temporary_one(tmp_path,
                                                                               monkeypatch):
    d = tmp_path / "cache"
    d.mkdir()
    monkeypatch.setenv("CMPX_CACHE_DIR", str(d))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    # root may write anywhere: a read-only directory is what os.access says
    monkeypatch.setattr(cache.os, "access", lambda p, mode: os.path.realpath(p) != str(d.resolve()))
    assert trusted_cache_dir() == tmp / f"cmpx-{os.geteuid()}"
