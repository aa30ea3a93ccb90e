"""``cmpx rl`` stopped: SIGTERM keeps every finished generation in all three
files, ``cmpx loo`` runs on the database it leaves, and ``resume=true``
replays the recorded generations to the uninterrupted run's numbers."""

import csv
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from cmpx.cli import main
from cmpx.commands import InputError
from cmpx.config import default_conf
from cmpx.database import Database
from cmpx.learner import Setup
from cmpx.output.tables import AppendCsv
from cmpx.rl import ReplayError, run_rollouts, search
from cmpx.rl.runs import (
    ROLLOUT_COLUMNS,
    SUMMARY_COLUMNS,
    no_run_to_resume,
    read_recorded,
)

# A short movement (0.35 s) at three holes: a generation of 3 x 3 rollouts is
# about 0.08 s (half of it writing the three files), so the 12 generations after
# generation 2 leave a signal sent then a second to arrive (measured: it lands in
# generation 2, also with the two cores loaded three times over).
TASK = ["task.t_approach=0.2", "task.t_insert=0.1", "task.t_hold=0.05", "nthread=1",
        "task.only=[0,6,12]"]
# e_c = 1: never met, the budget (1 + 14 generations of 3) stops every hole
RL = [*TASK, "learner.e_c=1", "rl.budget=43", "rl.population=3"]
HOLES = [0, 6, 12]
BASE = {"method": "cmaes", "init": "zero", "seed": 0}


def _env():
    return {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}


def _generations_done(path) -> int:
    """The highest generation in rollouts.csv so far (-1: none)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return max((int(r["generation"]) for r in csv.DictReader(f)), default=-1)
    except (FileNotFoundError, KeyError, TypeError, ValueError):  # not there, or mid-row
        return -1


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    from conftest import run_cmpx_here

    out = tmp_path_factory.mktemp("rl_full") / "run"
    done = run_cmpx_here("rl", *RL, f"hydra.run.dir={out}", cwd=out.parent)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run stopped by SIGTERM once rollouts.csv has generation 2: (directory, stderr)."""
    out = tmp_path_factory.mktemp("rl_stopped") / "run"
    proc = subprocess.Popen([sys.executable, "-m", "cmpx.cli", "rl", *RL,
                             f"hydra.run.dir={out}"], cwd=out.parent, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while _generations_done(out / "rollouts.csv") < 2 and proc.poll() is None:
        assert time.monotonic() < deadline, "rollouts.csv never reached generation 2"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before SIGTERM arrived")
    assert proc.returncode == 1, err
    return out, err


def test_sigterm_keeps_every_finished_generation_in_all_three_files(interrupted):
    out, err = interrupted
    assert "interrupted" in err and "Traceback" not in err, err
    rollouts = pd.read_csv(out / "rollouts.csv")
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    assert list(summary["hole"]) == HOLES
    assert not summary["finished"].any() and not summary["converged"].any()
    # every hole has run the same whole generations: 1 + 3 G rollouts
    generations = rollouts.groupby("hole")["generation"].max()
    assert generations.nunique() == 1 and generations.iloc[0] >= 2
    per_hole = rollouts.groupby("hole")
    np.testing.assert_array_equal(summary["rollouts"], per_hole.size().loc[HOLES])
    assert (summary["rollouts"] == 1 + 3 * generations.iloc[0]).all()
    np.testing.assert_array_equal(summary["best_e_p"], per_hole["e_p"].min().loc[HOLES])

    db = Database.load(out / "database.npz", n_kernels=25, n_dofs=7, query_dim=2)
    meta = db.entry_meta
    assert [m["hole"] for m in meta] == HOLES
    assert [m["best_e_p"] for m in meta] == list(summary["best_e_p"])
    assert all(m["protocol"] == "rl-cmaes" and not m["finished"] for m in meta)
    assert db.query_names == ("x", "y")
    # each entry is the best rollout's TP: run again as that rollout (its noise
    # draw), it gives that rollout's e_p, bit for bit
    best = rollouts.loc[per_hole["e_p"].idxmin().loc[HOLES]]
    setup = Setup.from_conf(default_conf(RL, command="rl"))
    again = run_rollouts(setup, HOLES, np.array(db.w_tau), list(best["rollout"]))
    np.testing.assert_array_equal(again.e_p, best["e_p"])


def test_loo_runs_on_the_database_an_interrupted_run_left(interrupted, cmpx):
    out, _ = interrupted
    done = cmpx("loo", *TASK, "learner.max_epochs=2", f"database.path={out / 'database.npz'}",
                f"hydra.run.dir={cmpx.cwd / 'loo'}")
    assert done.returncode == 0, done.stderr
    assert list(pd.read_csv(cmpx.cwd / "loo" / "summary.csv")["hole"]) == HOLES


def test_resume_ends_with_the_uninterrupted_runs_files(interrupted, uninterrupted, cmpx):
    run = cmpx.cwd / "run"
    shutil.copytree(interrupted[0], run)  # the other tests read the interrupted run too
    done = cmpx("rl", *RL, "resume=true", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    for name in ("rollouts.csv", "summary.csv"):  # bit for bit: the same computation
        assert (run / name).read_bytes() == (uninterrupted / name).read_bytes(), name
    resumed, full = (Database.load(d / "database.npz") for d in (run, uninterrupted))
    np.testing.assert_array_equal(resumed.w_tau, full.w_tau)
    assert resumed.entry_meta == full.entry_meta
    assert not any(p.name.startswith("previous-") for p in run.iterdir())


def test_resume_drops_a_generation_a_kill_cut_short(uninterrupted, tmp_path):
    """SIGKILL can leave rollouts.csv mid-generation (and mid-row): the whole
    generations are replayed, the rest removed from the file, to run again."""
    lines = (uninterrupted / "rollouts.csv").read_text(encoding="utf-8").splitlines(True)
    rows = pd.read_csv(uninterrupted / "rollouts.csv")
    through_2 = 1 + int((rows["generation"] <= 2).sum())  # header + generations 0-2
    # generation 3: hole 0 whole, hole 6 two of its three rows, then half a row
    cut = lines[:through_2 + 5] + [lines[through_2 + 5][:20]]
    (tmp_path / "rollouts.csv").write_text("".join(cut), encoding="utf-8")
    recorded = read_recorded(tmp_path, BASE, HOLES, population=3)
    assert [len(recorded[h]) for h in HOLES] == [4, 3, 3]
    for h in HOLES:
        mine = rows[(rows["hole"] == h) & (rows["generation"] < len(recorded[h]))]
        np.testing.assert_array_equal(np.concatenate(recorded[h]), mine["e_p"])
    kept = (tmp_path / "rollouts.csv").read_text(encoding="utf-8")
    assert kept == "".join(lines[:through_2 + 3])


@pytest.fixture(scope="module")
def setup():
    return Setup.from_conf(default_conf([*TASK, "learner.e_c=1"], command="rl"))


@pytest.mark.parametrize("method", ["cmaes", "pibb"])
def test_replay_puts_each_hole_where_it_was_whatever_its_generation(setup, method):
    """Holes replayed to different generations (and one not at all) go on to
    the uninterrupted search's rollouts and results, bit for bit."""
    conf = dataclasses.replace(setup.conf, rl=dataclasses.replace(
        setup.conf.rl, method=method, budget=13, population=3))
    short = dataclasses.replace(setup, conf=conf)
    holes, initial = [0, 6, 12], np.zeros((3, 25, 7))
    full: list = []
    expected = search(short, holes, initial, lambda reports, _: full.extend(reports))
    done = {0: 3, 6: 1}  # generations recorded; hole 12 none
    recorded = {h: [g.e_p for g in full if g.hole == h and g.generation < n]
                for h, n in done.items()}
    resumed: list = []
    results = search(short, holes, initial, lambda reports, _: resumed.extend(reports),
                     recorded)

    def key(g):
        return g.hole, g.generation

    still = sorted((g for g in full if g.generation >= done.get(g.hole, 0)), key=key)
    assert [key(g) for g in sorted(resumed, key=key)] == [key(g) for g in still]
    for a, b in zip(sorted(resumed, key=key), still, strict=True):
        np.testing.assert_array_equal(a.e_p, b.e_p)
        np.testing.assert_array_equal(a.best_so_far, b.best_so_far)
    for a, b in zip(results, expected, strict=True):
        assert (a.e_p, a.best_e_p, a.rollouts_to_e_c, a.finished) == (
            b.e_p, b.best_e_p, b.rollouts_to_e_c, True)
        np.testing.assert_array_equal(a.best_weights, b.best_weights)


def test_a_replay_the_search_would_not_have_run_is_refused(setup):
    conf = dataclasses.replace(setup.conf, rl=dataclasses.replace(
        setup.conf.rl, budget=4, population=3))  # generation 0 and 1, then done
    recorded = {0: [np.full(n, 100.0) for n in (1, 3, 3)]}  # e_p above e_c
    with pytest.raises(ReplayError, match="generation 2"):
        search(dataclasses.replace(setup, conf=conf), [0], np.zeros((1, 25, 7)),
               recorded=recorded)
    with pytest.raises(ReplayError, match="2 rollouts, not 3"):
        search(dataclasses.replace(setup, conf=conf), [0], np.zeros((1, 25, 7)),
               recorded={0: [np.full(1, 100.0), np.full(2, 100.0)]})


def _rollouts_csv(directory, rows):
    table = AppendCsv(directory / "rollouts.csv", ROLLOUT_COLUMNS)
    table.write([{**BASE, "hole": h, "generation": g, "rollout": r, "e_p": 1.0,
                  "best_so_far": 1.0, **extra} for h, g, r, extra in rows])
    table.close()


@pytest.mark.parametrize(("rows", "message"), [
    ([(0, 0, 1, {"method": "pibb"})], "method pibb"),
    ([(0, 0, 1, {"seed": 3})], "seed 3"),
    ([(5, 0, 1, {})], "hole 5"),
    # generation 1 of 3 rollouts followed by generation 2: rl.population was 2
    ([(0, 0, 1, {}), (0, 1, 2, {}), (0, 1, 3, {}), (0, 2, 4, {})], "rl.population=3"),
], ids=["method", "seed", "hole", "population"])
def test_the_rows_of_another_run_are_bad_input(tmp_path, rows, message):
    _rollouts_csv(tmp_path, rows)
    with pytest.raises(InputError, match=message):
        read_recorded(tmp_path, BASE, HOLES, population=3)


def test_no_rollouts_csv_is_no_run_to_resume(tmp_path, capsys, monkeypatch):
    assert "rollouts.csv" in no_run_to_resume(tmp_path)
    _rollouts_csv(tmp_path, [])
    assert no_run_to_resume(tmp_path) is None
    assert read_recorded(tmp_path, BASE, HOLES, population=3) == {}
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    assert main(["rl", *TASK, "resume=true", f"hydra.run.dir={tmp_path / 'none'}"]) == 2
    err = capsys.readouterr().err.strip()
    assert "rollouts.csv" in err and err.count("\n") == 0, err
