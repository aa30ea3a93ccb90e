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


@pytest.fixture
def cmpx(tmp_path):
    """cmpx run from an empty folder, so that any output directory it makes shows."""

    def _run(*args: str, **kw) -> subprocess.CompletedProcess:
        return run_cmpx(*args, cwd=tmp_path, **kw)

    _run.cwd = tmp_path
    return _run
