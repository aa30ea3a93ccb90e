"""Faults: interrupted runs keep what they finished, resume reproduces the
uninterrupted run, same seed same numbers, malformed input always exits 2."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cmpx.cli import main
from cmpx.output.mcap_log import SIGNAL_GROUPS, read_log, recover

TINY = ["task.only=[0,6,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
        "learner.max_epochs=4", "learner.e_c=8.0", "nthread=1", "log.rate_hz=50"]
LOGGED = 51
#: TINY, with every hole learning for 12 epochs: long enough (a few seconds) that a
#: signal sent when the first hole is done reaches the run before it ends.
STOPPABLE = [*TINY, "learner.max_epochs=12", "learner.e_c=1e-6"]


def start(args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    # SIGINT's default back in the child: a shell without job control starts
    # background commands (`make test &`) with SIGINT ignored, and Python then
    # keeps ignoring it; the test would send Ctrl-C to a run that cannot hear it.
    return subprocess.Popen([sys.executable, "-m", "cmpx.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for(path, timeout=120.0):
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def sorted_rows(path):
    df = pd.read_csv(path)
    return df.sort_values(["protocol", "hole", "epoch"]).reset_index(drop=True)


def _expand_run(tmp_path_factory, name, args):
    """The run directory of one uninterrupted ``cmpx expand`` with ``args``."""
    from conftest import run_cmpx_here

    out = tmp_path_factory.mktemp(name) / "run"
    done = run_cmpx_here("expand", *args, f"hydra.run.dir={out}", cwd=out.parent)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    return _expand_run(tmp_path_factory, "expand", TINY)


@pytest.fixture(scope="module")
def uninterrupted_long(tmp_path_factory):
    return _expand_run(tmp_path_factory, "expand_long", STOPPABLE)


def wait_for_rows(path, rows, timeout=120.0):
    """Until the CSV at ``path`` has ``rows`` rows below its header."""
    deadline = time.monotonic() + timeout
    while not path.exists() or len(path.read_text().splitlines()) < 1 + rows:
        assert time.monotonic() < deadline, f"{path} never had {rows} rows"
        time.sleep(0.05)


@pytest.mark.slow
def test_a_stopped_run_keeps_its_files_and_resumes_to_the_same_numbers(uninterrupted_long,
                                                                       tmp_path):
    """Ctrl-C (SIGINT) once the first hole is done, resume; SIGTERM (a scheduler's
    kill) once the second is done, resume again: each stop exits 1 with what it
    finished intact, and the twice-resumed run ends with the uninterrupted numbers."""
    uninterrupted = uninterrupted_long
    run = tmp_path / "run"
    kept: set[int] = set()  # the holes finished before the current run started
    for k, sig in enumerate((signal.SIGINT, signal.SIGTERM)):
        proc = start(["expand", *STOPPABLE, f"hydra.run.dir={run}", *(["resume=true"] * k)],
                     tmp_path)
        wait_for_rows(run / "summary.csv", k + 1)  # hole k is finished
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == 0:
            pytest.skip(f"the run finished before {sig.name} arrived")
        assert proc.returncode == 1, (sig.name, err)
        assert "interrupted" in err and "Traceback" not in err
        # what it finished is there and readable: the MCAP is a complete file
        mcap = run / ("run.mcap" if k == 0 else f"run.resume-{k}.mcap")
        rows = pd.read_csv(run / "epochs.csv")
        new_rows = rows[~rows.hole.isin(kept)]  # the rows this run executed
        assert len(read_log(mcap)["/joint_state"]) == len(new_rows) * LOGGED, sig.name
        finished = pd.read_csv(run / "summary.csv")
        assert k + 1 <= len(finished) < 3, sig.name
        kept = set(finished.hole)

    # The last resume gets no signal: no process of its own is needed.
    from conftest import run_cmpx_here

    done = run_cmpx_here("expand", *STOPPABLE, f"hydra.run.dir={run}", "resume=true",
                         cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    pd.testing.assert_frame_equal(sorted_rows(run / "epochs.csv"),
                                  sorted_rows(uninterrupted / "epochs.csv"))
    pd.testing.assert_frame_equal(pd.read_csv(run / "summary.csv"),
                                  pd.read_csv(uninterrupted / "summary.csv"))
    for n in (1, 2):  # nothing thrown away
        assert (run / f"epochs.before-resume-{n}.csv").exists(), n


@pytest.mark.slow
def test_after_sigkill_the_rows_are_intact_and_the_mcap_recovers(tmp_path):
    run = tmp_path / "run"
    proc = start(["learn", *TINY, "learner.max_epochs=20", "learner.e_c=1e-6",
                  f"hydra.run.dir={run}"], tmp_path)
    epochs = run / "epochs.csv"
    wait_for(epochs)
    deadline = time.monotonic() + 120
    while len(epochs.read_text().splitlines()) < 1 + 2 * 3:  # two epochs of three holes
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.kill()
    proc.communicate(timeout=60)
    rows = pd.read_csv(epochs)  # every row written is whole
    assert len(rows) >= 6 and not rows.isna()[["e_p", "epoch", "hole"]].any().any()
    with pytest.raises(Exception):  # noqa: B017 -- no summary section: the normal reader fails
        read_log(run / "run.mcap")
    log = read_log(run / "run.mcap", recover=True)
    # The table is written first and the log flushed after every epoch: the log
    # holds every epoch of the table but, at most, the last one (3 holes) the
    # kill cut off between the two.
    assert len(rows) - 3 <= len(log["/epoch_summary"]) <= len(rows)
    assert len(log["/epoch_summary"]) >= 3
    n = recover(run / "run.mcap", tmp_path / "fixed.mcap")
    fixed = read_log(tmp_path / "fixed.mcap")  # a complete file again
    assert n == sum(len(v) for v in fixed.values())
    for group in SIGNAL_GROUPS:
        assert len(fixed[group.topic]) == len(log[group.topic])


@pytest.mark.slow
def test_a_new_run_into_an_old_run_directory_sets_the_old_files_aside(cmpx):
    """Not resumed: the earlier run's tables, log and database move to previous-1/
    whole, and the new epochs.csv holds the new run's rows only (not appended)."""
    run = cmpx.cwd / "run"
    args = ["learn", *TINY, "learner.max_epochs=2", f"hydra.run.dir={run}"]
    for _ in range(2):
        done = cmpx(*args)
        assert done.returncode == 0, done.stderr
    first, second = pd.read_csv(run / "previous-1" / "epochs.csv"), pd.read_csv(run / "epochs.csv")
    assert len(second) == len(first) == 6
    pd.testing.assert_frame_equal(first, second)  # same seed, same numbers
    for name in ("summary.csv", "run.mcap", "database.npz"):
        assert (run / "previous-1" / name).exists() and (run / name).exists(), name
    assert len(read_log(run / "run.mcap")["/epoch_summary"]) == 6


def test_resume_without_a_run_is_bad_input(cmpx):
    done = cmpx("learn", *TINY, "resume=true", f"hydra.run.dir={cmpx.cwd / 'nothing'}")
    assert done.returncode == 2
    assert "resume" in done.stderr and done.stderr.strip().count("\n") == 0
    assert not (cmpx.cwd / "nothing").exists()  # found before Hydra makes the run directory


@pytest.mark.slow
def test_same_seed_same_numbers_at_any_thread_count(cmpx, uninterrupted):
    run = cmpx.cwd / "again"
    args = [a for a in TINY if not a.startswith("nthread")]
    done = cmpx("expand", *args, "nthread=2", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    for name in ("epochs.csv", "summary.csv"):
        assert (run / name).read_bytes() == (uninterrupted / name).read_bytes(), name


# --- fuzzing the command line ------------------------------------------------------------

FLOAT_KEYS = ["learner.alpha_t", "learner.e_c", "learner.forgetting", "controller.kp_pos",
              "controller.kp_rot", "task.t_insert", "robot.timestep", "log.rate_hz"]
INT_KEYS = ["learner.n_kernels", "learner.max_epochs", "seed", "nthread"]
GROUPS = ["controller", "robot", "learner", "database", "task", "experiment"]
word = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)

#: The kinds of malformed override, each a strategy of override strings.
MALFORMED = {
    "unknown key": st.builds(lambda g, k, v: f"{g}{k}zz={v}",
                             st.sampled_from(["", "learner.", "task.", "+"]), word, st.integers()),
    "letters for a number": st.builds(
        lambda k, v: f"{k}={v}", st.sampled_from(FLOAT_KEYS + INT_KEYS),
        word.filter(lambda w: w not in ("inf", "nan", "null", "true", "false"))),
    "float for an integer": st.builds(
        lambda k, v: f"{k}={v}", st.sampled_from(INT_KEYS),
        st.floats(allow_nan=False, allow_infinity=False).filter(lambda x: x != int(x)).map(repr)),
    "not above 0": st.builds(
        lambda k, v: f"{k}={v}",
        st.sampled_from(["learner.alpha_t", "learner.e_c", "controller.kp_pos",
                         "controller.kp_rot", "learner.kernel_width"]),
        st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)),
    "forgetting above 1": st.builds(lambda v: f"learner.forgetting={v!r}",
                                    st.floats(min_value=1.0, exclude_min=True,
                                              allow_infinity=False)),
    "too few kernels": st.builds(lambda v: f"learner.n_kernels={v}", st.integers(max_value=1)),
    "hole index out of range": st.builds(lambda v: f"task.only=[{v}]",
                                         st.integers(min_value=13) | st.integers(max_value=-1)),
    "unknown group option": st.builds(lambda g, o: f"{g}={o}zz", st.sampled_from(GROUPS), word),
    "unclosed list": st.builds(lambda k, v: f"{k}=[{v}", st.sampled_from(FLOAT_KEYS),
                               st.integers()),
    "stray brackets": st.builds(lambda k: f"{k}=][", st.sampled_from(["task.holes", "learner"])),
}


# 3 derandomized examples of each kind over the three commands, at ~0.4 s of
# CPU each (Hydra's composition): the suite's time budget (CI runs it whole)
# does not afford more.
@pytest.mark.slow
@pytest.mark.parametrize("kind", MALFORMED)
@settings(max_examples=3, deadline=5000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), command=st.sampled_from(["learn", "loo", "expand"]))
def test_fuzzed_malformed_overrides_exit_2_with_one_line(kind, data, command, capsys, tmp_path,
                                                         monkeypatch):
    override = data.draw(MALFORMED[kind], label="override")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    code = main([command, override, "--cfg", "job"])
    out = capsys.readouterr()
    assert code == 2, (override, out.out[-300:])
    err = out.err.strip()
    assert err.startswith(f"cmpx {command}: ") and err.count("\n") == 0, err
    assert "Traceback" not in err


@pytest.mark.slow
def test_another_seed_draws_other_noise_and_friction(cmpx):
    runs = {}
    for seed in (0, 1):
        run = cmpx.cwd / f"seed{seed}"
        # One epoch: from the second on the TPs differ too, and on this short, fast
        # movement a peg that lands 0.1 mm beyond the chamfer under one seed sits on
        # the block's top while the other goes in (a different task outcome).
        done = cmpx("learn", *TINY, "learner.max_epochs=1", "log.mcap=false", f"seed={seed}",
                    f"hydra.run.dir={run}")
        assert done.returncode == 0, done.stderr
        runs[seed] = pd.read_csv(run / "epochs.csv").sort_values(["hole", "epoch"])
    a, b = runs[0]["e_p"].to_numpy(), runs[1]["e_p"].to_numpy()
    assert not (a == b).any()
    assert abs(a - b).max() < 0.1 * a.max()  # small perturbations, the same task


@pytest.mark.slow
def test_a_diverging_hole_is_marked_failed_and_the_others_finish(tmp_path, monkeypatch):
    """A simulation that goes bad (here: NaN torques injected at one hole) is
    marked failed in both tables with its reason; the other holes learn on, and
    the command ends with a run-time error (exit 1) after writing everything."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT in the cwd
    import numpy as np
    from hydra import compose, initialize_config_module

    from cmpx.commands import protocols as command
    from cmpx.config import register, to_conf
    from cmpx.sim.batch import SceneBatch

    register()
    with initialize_config_module("cmpx.configs", version_base="1.3"):
        conf = to_conf(compose("learn", overrides=[*TINY, "log.mcap=false"]))
    step = SceneBatch.step

    def failing_step(self, tau):
        far = np.isclose(self.holes[:, 0], 0.65)
        if self._steps == 50 and far.any():
            tau = tau.copy()
            tau[far] = np.nan
        step(self, tau)

    monkeypatch.setattr(SceneBatch, "step", failing_step)
    with pytest.raises(RuntimeError, match="diverged"):
        command.learn(conf, tmp_path)
    rows = pd.read_csv(tmp_path / "epochs.csv")
    bad = rows[rows["hole"] == 12]
    assert len(bad) == 1 and bad["failed"].all()
    assert "non-finite torque at step 50" in bad["reason"].iloc[0]
    others = rows[rows["hole"] != 12]
    assert not others["failed"].any() and set(others["hole"]) == {0, 6}
    summary = pd.read_csv(tmp_path / "summary.csv").set_index("hole")
    assert summary.loc[12, "failed"] and not summary.loc[12, "converged"]
    assert not summary.loc[[0, 6], "failed"].any()
