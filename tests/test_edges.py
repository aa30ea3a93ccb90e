"""The command line at its edges: OpenGL chosen without MUJOCO_GL, resume into
another config, a full disk before and during a run, overrides on both sides
of ``-m``. Each runs cmpx as a user does (a subprocess, in an empty folder)
where the edge is the process's own start; the rest in this process.
"""

import ctypes.util
import errno
import hashlib
import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from conftest import run_cmpx_here

from cmpx.cli import BadInput, check_output_dir, preflight, split_overrides

#: One hole, two epochs (e_c never met), a 0.6 s movement: a run in about a second.
SHORT = ("experiment=quick", "task.only=[6]", "learner.max_epochs=2", "learner.e_c=0.001",
         "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1")


def _user_env(**extra) -> dict:
    """The environment of a user's shell: none of the suite's MUJOCO_GL or HYDRA_FULL_ERROR."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "HYDRA_FULL_ERROR")}
    env.update(extra)
    return env


def _cmpx(*args, cwd, env=None, timeout=120):
    """``cmpx <args>`` in this process (conftest.run_cmpx_here); with ``env``, a
    process of its own started with exactly that environment."""
    if env is None:
        return run_cmpx_here(*args, cwd=cwd)
    return subprocess.run([sys.executable, "-m", "cmpx.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _checksums(directory: Path) -> dict[str, str]:
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A `cmpx learn` run made by the CLI (so with Hydra's .hydra/config.yaml)."""
    cwd = tmp_path_factory.mktemp("short")
    done = _cmpx("learn", *SHORT, "hydra.run.dir=run", cwd=cwd)
    assert done.returncode == 0, done.stderr
    return cwd / "run"


# --- OpenGL -------------------------------------------------------------------------

@pytest.mark.skipif(not (ctypes.util.find_library("EGL") or ctypes.util.find_library("OSMesa")),
                    reason="neither libEGL nor libOSMesa: no headless OpenGL on this machine")
def test_render_chooses_its_headless_gl_without_mujoco_gl(short_run, tmp_path):
    """`cmpx render` from a shell without MUJOCO_GL: mujoco would pick GLFW (a display)
    if anything imported it before cmpx.render chose EGL or OSMesa."""
    env = _user_env()
    assert "MUJOCO_GL" not in env
    done = _cmpx("render", f"render.run={short_run}", "render.hole=6", "render.width=64",
                 "render.height=48", "render.fps=10", f"hydra.run.dir={tmp_path / 'video'}",
                 cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    video = tmp_path / "video" / "hole6_epoch2.mp4"
    import imageio.v3 as iio

    frames = iio.imread(video, index=None)
    assert frames.shape[1:] == (48, 64, 3) and frames.shape[0] == 7  # 0.6 s at 10 fps


# --- resume -------------------------------------------------------------------------

@pytest.mark.parametrize("override, key", [("seed=7", "seed"),
                                           ("learner.alpha_t=10", "learner.alpha_t"),
                                           ("robot=panda", "robot.name")])
def test_resume_into_another_config_is_bad_input(short_run, override, key):
    with pytest.raises(BadInput, match=rf"^resume: {key}=.* but the run in .* has {key}="):
        preflight("learn", [*SHORT, f"hydra.run.dir={short_run}", "resume=true", override])


def test_resume_may_change_what_is_logged_and_the_threads(short_run):
    composed = preflight("learn", [*SHORT, f"hydra.run.dir={short_run}", "resume=true",
                                   "log.progress=false", "log.rate_hz=20", "nthread=1"])
    assert composed is not None and composed.conf.resume


def test_resume_without_the_runs_config_is_bad_input(short_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(short_run, copy, ignore=shutil.ignore_patterns(".hydra"))
    with pytest.raises(BadInput, match=r"has no \.hydra/config\.yaml"):
        preflight("learn", [*SHORT, f"hydra.run.dir={copy}", "resume=true"])


def test_a_refused_resume_changes_nothing_and_the_same_config_resumes(short_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(short_run, run)
    before = _checksums(run)
    done = _cmpx("learn", *SHORT, f"hydra.run.dir={run}", "resume=true", "seed=7", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "seed=7" in done.stderr, done.stderr
    assert _checksums(run) == before
    done = _cmpx("learn", *SHORT, f"hydra.run.dir={run}", "resume=true", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (run / "summary.csv").read_text() == (short_run / "summary.csv").read_text()


# --- a full disk ----------------------------------------------------------------------

def test_a_full_disk_before_the_start_is_bad_input(tmp_path, monkeypatch):
    """The probe write fails as on a full disk (in this process: /dev/full's ENOSPC)."""
    import cmpx.cli as cli

    def full(path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(cli, "_write_probe", full)
    with pytest.raises(BadInput, match=r"^hydra\.run\.dir=.*: the disk is full"):
        check_output_dir("hydra.run.dir", str(tmp_path / "run"))
    assert list(tmp_path.iterdir()) == []


def test_the_mcap_log_on_a_full_device_raises_one_oserror_naming_it(tmp_path):
    """/dev/full fails every write with ENOSPC: the SDK's per-message warnings are
    kept back and its FoxgloveError becomes an OSError naming the file."""
    import logging

    import numpy as np

    from cmpx.output.mcap_log import McapLog

    printed = []

    class Catch(logging.Handler):
        def emit(self, record):
            printed.append(record)

    handler = Catch()
    logging.getLogger().addHandler(handler)
    try:
        with pytest.raises(OSError) as caught:
            with McapLog(Path("/dev/full")) as log:
                K = 2000
                fields = {"t": np.zeros((1, K)), "q": np.zeros((1, K, 7)),
                          "q_dot": np.zeros((1, K, 7)), "tau_u": np.zeros((1, K, 7)),
                          "tau_f": np.zeros((1, K, 7)), "p_d": np.zeros((1, K, 3)),
                          "p": np.zeros((1, K, 3)), "e": np.zeros((1, K, 3)),
                          "e_rot": np.zeros((1, K, 3)), "contact_force": np.zeros((1, K)),
                          "depth": np.zeros((1, K))}
                for _ in range(3):
                    log.write_execution(np.array([0]), np.array([1]), fields, [{}], 2.0)
    finally:
        logging.getLogger().removeHandler(handler)
    # The SDK gives no errno here (the tmpfs test below shows ENOSPC named as such).
    assert caught.value.filename == "/dev/full"
    assert not [r for r in printed if r.name.startswith("foxglove")]


def test_a_failed_append_leaves_no_half_row(tmp_path, monkeypatch):
    from cmpx.output.tables import AppendCsv

    table = AppendCsv(tmp_path / "t.csv", ("a", "b"))
    table.write([{"a": 1, "b": 2.5}])
    whole = (tmp_path / "t.csv").read_text()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError) as caught:
        table.write([{"a": 3, "b": "x" * 10000}])
    monkeypatch.undo()
    assert caught.value.filename == str(tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_text() == whole
    table.write([{"a": 4, "b": 0.5}])  # the table goes on where it was
    table.close()
    assert (tmp_path / "t.csv").read_text() == whole + "4,0.5\n"


def _tmpfs(path: Path, size: str) -> bool:
    """Mount a tmpfs of ``size`` at ``path``; False where this user may not."""
    path.mkdir()
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    mounted = []

    def make(size: str) -> Path:
        path = tmp_path / f"fs-{uuid.uuid4().hex[:6]}"
        if not _tmpfs(path, size):
            pytest.skip("a tmpfs cannot be mounted here (needs root)")
        mounted.append(path)
        return path

    yield make
    for path in mounted:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_tmpfs_at_the_start_exits_2_and_makes_nothing(tmpfs, tmp_path):
    fs = tmpfs("64k")
    fd = os.open(fs / "fill", os.O_WRONLY | os.O_CREAT)
    try:  # fill it
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    done = _cmpx("learn", "experiment=quick", f"hydra.run.dir={fs / 'run'}", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "the disk is full" in done.stderr, done.stderr
    assert sorted(p.name for p in fs.iterdir()) == ["fill"]


def test_a_tmpfs_that_fills_during_the_run_exits_1_with_one_line(tmpfs, tmp_path):
    import pandas as pd

    fs = tmpfs("700k")
    done = _cmpx("learn", "experiment=quick", f"hydra.run.dir={fs / 'run'}", cwd=tmp_path)
    assert done.returncode == 1
    lines = done.stderr.splitlines()
    assert len(lines) <= 3 and "the disk is full" in lines[-1], done.stderr
    assert "run.mcap" in lines[-1] or "epochs.csv" in lines[-1]
    epochs = pd.read_csv(fs / "run" / "epochs.csv")
    # Every epoch that finished is there: whole batches of the 3 holes, epoch 1 at least.
    assert len(epochs) >= 3 and epochs["e_p"].notna().all()
    assert set(epochs.groupby("epoch").size()) == {3}


# --- the command line ---------------------------------------------------------------

def test_overrides_may_stand_on_both_sides_of_multirun():
    line = split_overrides(["experiment=quick", "-m", "seed=0,1"])
    assert line.multirun and line.overrides == ["experiment=quick", "seed=0,1"]
    assert line.hydra_argv() == ["--multirun", "experiment=quick", "seed=0,1"]
    line = split_overrides(["a=1", "--cfg", "job", "b=2"])
    assert line.hydra_argv() == ["--cfg", "job", "a=1", "b=2"]


def test_a_sweep_after_m_runs_every_job(tmp_path):
    done = _cmpx("learn", *SHORT, "learner.max_epochs=1", "log.mcap=false", "-m", "seed=0,1",
                 "hydra.sweep.dir=sweep", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir()) == ["0", "1"]


def test_a_run_recorded_before_a_key_was_added_resumes(short_run, tmp_path):
    """A key the run's .hydra/config.yaml lacks (added to cmpx since) counts as null:
    the run resumes; a key it lacks that this config sets is a difference."""
    import shutil

    from omegaconf import OmegaConf

    run = tmp_path / "old"
    shutil.copytree(short_run, run)
    recorded = OmegaConf.load(run / ".hydra" / "config.yaml")
    del recorded.robot["file"]  # null in this config
    del recorded.learner["alpha_r"]  # 0.0 in this config: not null
    OmegaConf.save(recorded, run / ".hydra" / "config.yaml")
    with pytest.raises(BadInput, match=r"^resume: learner\.alpha_r=0\.0 but the run in .* has "
                                       r"learner\.alpha_r=<absent>;"):
        preflight("learn", [*SHORT, f"hydra.run.dir={run}", "resume=true"])
    del recorded.learner  # put alpha_r back: the file key alone is absent
    recorded.learner = OmegaConf.load(short_run / ".hydra" / "config.yaml").learner
    OmegaConf.save(recorded, run / ".hydra" / "config.yaml")
    assert preflight("learn", [*SHORT, f"hydra.run.dir={run}", "resume=true"]) is not None
