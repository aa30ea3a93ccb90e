import os
import subprocess
import sys
from pathlib import Path

import pytest

# For this process only (the in-process tests that draw): offscreen rendering
# needs a headless OpenGL platform, chosen before the first import of mujoco
# anywhere in the suite. The cmpx processes the tests start do not inherit it
# (run_cmpx): a user's shell has no MUJOCO_GL, and cmpx must choose its own.
_SUITE_MUJOCO_GL = os.environ.get("MUJOCO_GL")
os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]

# The in-process tests get the cmpx processes' BLAS setting (cmpx/blas.py):
# the suite's workers share the cores, and the matrices are small.
from cmpx.blas import one_blas_thread  # noqa: E402

one_blas_thread()


def run_cmpx(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the console script's entry point in a fresh interpreter, as a user would."""
    full_env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    if _SUITE_MUJOCO_GL is None:  # set above for this process only
        full_env.pop("MUJOCO_GL", None)
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "cmpx.cli", *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=120,
    )


#: The only variable a run in this process can take from ``env=``: MuJoCo reads
#: MUJOCO_GL once, at its import, so a test that sets others needs a process.
_IN_PROCESS_ENV = ("HYDRA_FULL_ERROR",)


def run_cmpx_here(*args: str, cwd: Path, env: dict | None = None
                  ) -> subprocess.CompletedProcess:
    """The console script's entry point, ``cmpx.cli.main(args)``, in this process.

    What a user's shell gives the command is the same: the current directory,
    HYDRA_FULL_ERROR only if asked, stdout and stderr, the exit code, and an
    uncaught exception printed as a traceback with exit code 1. What a process
    would drop at its exit is put back: the directory, the signal handlers,
    the logging handlers Hydra added (its log file closed), the environment.
    The interpreter's start (imports of MuJoCo, Hydra, scikit-learn: about a
    second of CPU) is paid once per test worker instead of once per command.
    """
    import contextlib
    import io
    import logging
    import signal
    import traceback

    from cmpx.cli import main

    env = dict(env or {})
    if set(env) - set(_IN_PROCESS_ENV):
        return run_cmpx(*args, cwd=cwd, env=env)
    saved_env = {k: os.environ.get(k) for k in _IN_PROCESS_ENV}
    saved_cwd = os.getcwd()
    saved_signals = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    loggers = [logging.getLogger(), logging.getLogger("cmpx")]
    saved_handlers = [list(lg.handlers) for lg in loggers]
    saved_levels = [lg.level for lg in loggers]
    out, err = io.StringIO(), io.StringIO()
    for k in _IN_PROCESS_ENV:
        os.environ.pop(k, None)
    os.environ.update(env)
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            except Exception:  # what the interpreter prints of an uncaught exception
                traceback.print_exc()
                code = 1
    finally:
        os.chdir(saved_cwd)
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        for s, handler in saved_signals.items():
            signal.signal(s, handler)
        for lg, handlers, level in zip(loggers, saved_handlers, saved_levels, strict=True):
            for h in lg.handlers:
                if h not in handlers:
                    lg.removeHandler(h)
                    h.close()
            lg.setLevel(level)
        logging.raiseExceptions = True
    return subprocess.CompletedProcess(["cmpx", *args], code, out.getvalue(), err.getvalue())


@pytest.fixture
def cmpx(tmp_path):
    """cmpx run from an empty folder, so that any output directory it makes shows:
    in this process (:func:`run_cmpx_here`); ``cmpx.process(...)`` runs it in a
    fresh interpreter, for what only a process shows (its environment, its start)."""

    def _run(*args: str, **kw) -> subprocess.CompletedProcess:
        return run_cmpx_here(*args, cwd=tmp_path, **kw)

    def _process(*args: str, **kw) -> subprocess.CompletedProcess:
        return run_cmpx(*args, cwd=tmp_path, **kw)

    _run.cwd = tmp_path
    _run.process = _process
    return _run
