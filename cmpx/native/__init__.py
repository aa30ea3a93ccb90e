"""The native (C) learning loop: ``loop.c``, built on first use and run by MuJoCo.

:func:`load` compiles ``loop.c`` against the headers of the installed MuJoCo
(so the struct layout is the one the running library has) with the system C
compiler, once per source / MuJoCo / compiler combination, into a cache
directory (``$CMPX_CACHE_DIR``, else ``$XDG_CACHE_HOME/cmpx``, else
``~/.cache/cmpx``; a temporary directory if that is read-only), and loads it
with ctypes. Without a compiler it returns
None and says why: :mod:`cmpx.execution` then runs its numpy loop, which
computes the same numbers up to rounding.

:func:`control_callback` installs the library's ``cmpx_control`` as MuJoCo's
``mjcb_control`` for the duration of a ``with`` block and restores what was
there before.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import mujoco

from cmpx.cache import cache_dir

SOURCE = Path(__file__).with_name("loop.c")
#: Plain IEEE arithmetic (no fast-math, no contraction into FMA): the same
#: rounding on every machine and at every optimisation level.
#: Unrolling and no errno for sqrt change no result.
CFLAGS = ("-O3", "-funroll-loops", "-fno-math-errno", "-std=c99", "-fPIC", "-shared",
          "-ffp-contract=off", "-fno-fast-math")

_i32, _f64, _ptr = ctypes.c_int32, ctypes.c_double, ctypes.c_void_p
NT, NMAX = 6, 16


class Loop(ctypes.Structure):
    """The ``cmpx_loop`` struct of loop.c (same fields, same order)."""

    _fields_ = [
        ("cookie", _f64),
        *((name, _i32) for name in ("nsim", "nv", "nsteps", "nkernels", "log_stride", "nlog",
                                    "tip_site", "hole_top_site", "root_body", "sensor_adr",
                                    "learn", "has_cap")),
        ("kp", _f64 * NT), ("root", _f64 * NT), ("damping", _f64 * NT), ("kn", _f64),
        ("tau_limit", _f64 * NMAX), ("orient_map", _f64 * 36),
        ("forgetting", _f64), ("cap", _f64),
        *((name, _ptr) for name in (
            "alpha", "beta", "ref_p", "ref_v", "noise_p", "noise_v", "psi_n", "active", "gain",
            "psi",
            "weights", "covariance", "errors", "force", "saturated",
            "log_q", "log_qd", "log_tau_u", "log_tau_f", "log_p", "log_force", "log_depth",
            "step", "expected_time", "fail_kind", "fail_step", "warnings", "basis")),
    ]


_state: dict[str, object] = {}


def _include_dir() -> Path:
    return Path(mujoco.__file__).parent / "include"


def _compiler() -> list[str] | None:
    for cand in (os.environ.get("CC"), sysconfig.get_config_var("CC"), "cc", "gcc", "clang"):
        if not cand:
            continue
        words = shlex.split(cand)
        if words and shutil.which(words[0]):
            return words
    return None


def _build(target: Path, cc: list[str]) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    # compiled beside the target and renamed into place: concurrent processes
    # (a joblib sweep) never load a half-written library
    fd, tmp = tempfile.mkstemp(prefix=target.stem + ".", suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        cmd = [*cc, *CFLAGS, f"-I{_include_dir()}", str(SOURCE), "-o", tmp, "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no output)"])[0]
            raise OSError(f"{shlex.join(cmd[:1])} failed: {first}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load():
    """The loaded library (ctypes.CDLL), or None if it cannot be built here;
    :func:`unavailable` then says why. Built at most once per process."""
    if "lib" in _state:
        return _state["lib"]
    lib, why = None, ""
    try:
        cc = _compiler()
        if cc is None:
            raise OSError("no C compiler found (set CC)")
        if not (_include_dir() / "mujoco" / "mujoco.h").exists():
            raise OSError(f"MuJoCo's headers are not in {_include_dir()}")
        key = hashlib.sha256()
        key.update(SOURCE.read_bytes())
        for header in sorted((_include_dir() / "mujoco").glob("*.h")):
            key.update(header.read_bytes())
        key.update(" ".join([*cc, *CFLAGS, mujoco.__version__, sys.platform]).encode())
        name = f"loop-{key.hexdigest()[:16]}.so"
        target = cache_dir() / name
        if not target.exists():
            try:
                _build(target, cc)
            except PermissionError:  # a read-only home: the temporary directory
                target = Path(tempfile.gettempdir()) / f"cmpx-{os.getuid()}" / name
                if not target.exists():
                    _build(target, cc)
        lib = ctypes.CDLL(str(target))
        if lib.cmpx_abi() != ctypes.sizeof(Loop):
            raise OSError(f"{target}: struct size {lib.cmpx_abi()} != {ctypes.sizeof(Loop)}")
        lib.cmpx_set_loop.argtypes = [ctypes.c_void_p]
        lib.cmpx_set_loop.restype = None
    except OSError as exc:
        lib, why = None, str(exc)
    _state["lib"], _state["why"] = lib, why
    return lib


def unavailable() -> str:
    """Why :func:`load` returned None ('' if it did not)."""
    load()
    return str(_state["why"])


def _mjcb_control() -> ctypes.c_void_p:
    if "mjcb" not in _state:
        libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*")) or sorted(
            Path(mujoco.__file__).parent.glob("libmujoco*.dylib"))
        if not libs:
            raise OSError("libmujoco not found next to the mujoco package")
        # the library the bindings already loaded: dlopen returns that handle
        _state["mjcb"] = ctypes.c_void_p.in_dll(ctypes.CDLL(str(libs[0])), "mjcb_control")
    return _state["mjcb"]  # type: ignore[return-value]


@contextlib.contextmanager
def control_callback(loop: Loop):
    """MuJoCo calls loop.c's ``cmpx_control`` in every mj_step inside this block
    (on the simulations whose userdata carry ``loop.cookie``)."""
    lib = load()
    if lib is None:
        raise RuntimeError(f"the native loop is unavailable: {unavailable()}")
    slot = _mjcb_control()
    before = slot.value
    lib.cmpx_set_loop(ctypes.byref(loop))
    slot.value = ctypes.cast(lib.cmpx_control, ctypes.c_void_p).value
    try:
        yield
    finally:
        slot.value = before
        lib.cmpx_set_loop(None)
