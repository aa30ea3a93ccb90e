"""The three protocols on a reduced task: through the command line, the files it
writes read back (docs/ describes them); and called in process."""

import numpy as np
import pandas as pd
import pytest

from cmpx.database import Database
from cmpx.output.mcap_log import SIGNAL_GROUPS, SUMMARY_TOPIC, read_log

# Two holes far apart, a 1 s movement, at most 4 epochs; e_c set so that the
# near hole converges within them and the far one may not (both paths tested).
TINY = ["task.only=[0,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
        "learner.max_epochs=4", "learner.e_c=8.0", "nthread=1", "log.rate_hz=50"]
STEPS = 1001  # 1.0 s at 1 kHz, both ends included
LOGGED = 51  # every 20th step


@pytest.fixture(scope="module")
def learn_run(tmp_path_factory):
    from conftest import run_cmpx_here

    out = tmp_path_factory.mktemp("learn") / "run"
    done = run_cmpx_here("learn", *TINY, f"hydra.run.dir={out}", cwd=out.parent)
    assert done.returncode == 0, done.stderr
    return out, done


@pytest.mark.slow
def test_learn_writes_its_output_files(learn_run):
    out, done = learn_run
    for name in ("epochs.csv", "summary.csv", "database.npz", "run.mcap", ".hydra/config.yaml"):
        assert (out / name).exists(), name
    assert "protocol learn" in done.stdout  # the final table
    # the stability check of eq 19 for the gains runs first and is logged: gamma from
    # the cache `cmpx stability` fills, or one line saying it is not there
    assert "stability (eq 19): " in (out / "learn.log").read_text()


@pytest.mark.slow
def test_epoch_counts_follow_the_epochs_table(learn_run):
    out, _ = learn_run
    epochs = pd.read_csv(out / "epochs.csv")
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["hole"]) == {0, 12}
    for _, row in summary.iterrows():
        rows = epochs[epochs["hole"] == row["hole"]].sort_values("epoch")
        assert list(rows["epoch"]) == list(range(1, len(rows) + 1))
        assert (rows["converged"] == (rows["e_p"] <= rows["e_c"])).all()
        hits = rows[rows["converged"]]
        if row["converged"]:
            # the count includes the first execution that met e_c, and learning stops there
            assert row["epochs"] == hits["epoch"].min() == len(rows)
        else:
            assert hits.empty and row["epochs"] == len(rows) == 4
        assert row["e_p_first"] == rows["e_p"].iloc[0]
        assert row["initial"] == "zero"
    # learning reduces the error
    first = epochs[epochs["epoch"] == 1]["e_p"].to_numpy()
    last = epochs.groupby("hole")["e_p"].last().to_numpy()
    assert np.all(last < 0.8 * first)


@pytest.mark.slow
def test_mcap_messages_match_the_epochs_table(learn_run):
    out, _ = learn_run
    epochs = pd.read_csv(out / "epochs.csv")
    log = read_log(out / "run.mcap")
    executions = len(epochs)  # one row per hole per epoch
    for group in SIGNAL_GROUPS:
        messages = log[group.topic]
        assert len(messages) == executions * LOGGED, group.topic
        counts = pd.Series(messages["hole"]).value_counts().sort_index()
        assert counts.to_dict() == (epochs["hole"].value_counts() * LOGGED).sort_index().to_dict()
    summaries = pd.DataFrame(log[SUMMARY_TOPIC])
    assert len(summaries) == executions
    merged = summaries.merge(epochs, on=["hole", "epoch"], suffixes=("_mcap", ""))
    assert np.allclose(merged["e_p_mcap"], merged["e_p"])
    # the logged error is the measured p_d - p: the true one plus sensor noise
    ts = log["/task_space"]
    noise = ts["error"] - (ts["desired"] - ts["actual"])
    assert 0 < np.abs(noise).max() < 6 * 5e-5  # noise.position_std, 6 sigma
    assert abs(noise.std() - 5e-5) < 1e-5
    js = log["/joint_state"]
    assert np.allclose(js["t"][: 2 * LOGGED : 2], np.arange(LOGGED) * 0.02)


@pytest.mark.slow
def test_database_holds_the_converged_tps(learn_run):
    out, _ = learn_run
    summary = pd.read_csv(out / "summary.csv")
    db = Database.load(out / "database.npz", n_kernels=25, n_dofs=7)
    converged = summary[summary["converged"]]
    assert len(db) == len(converged) >= 1
    assert db.w_tau.shape == (len(db), 25, 7)
    assert np.abs(db.w_tau).max() > 0.1  # something was learned
    assert db.w_q.shape[1:] == (3, 25)  # the holes' position DMPs


@pytest.mark.slow
def test_loo_from_a_database_file(learn_run, cmpx):
    out, _ = learn_run
    run = cmpx.cwd / "loo"
    done = cmpx("loo", *TINY, f"database.path={out / 'database.npz'}", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(run / "summary.csv")
    assert set(summary["protocol"]) == {"loo"}
    # with one other hole in the database, the estimate is not zero
    assert (summary["initial"] != "zero").all() or len(Database.load(out / "database.npz")) < 2


@pytest.mark.slow
def test_loo_learns_its_database_first_without_one(cmpx):
    run = cmpx.cwd / "loo"
    done = cmpx("loo", *TINY, "log.mcap=false", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(run / "summary.csv")
    assert list(summary["protocol"].unique()) == ["learn", "loo"]
    assert not (run / "run.mcap").exists()


@pytest.mark.slow
def test_expand_follows_task_order_and_grows_the_database(cmpx):
    run = cmpx.cwd / "expand"
    done = cmpx("expand", *TINY, "task.order=[12,0]", "database.generalizer=mean",
                f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(run / "summary.csv")
    assert list(summary["hole"]) == [12, 0]
    assert list(summary["order"]) == [1, 2]
    assert summary["initial"].iloc[0] == "zero"
    expected_second = "mean" if summary["converged"].iloc[0] else "zero"
    assert summary["initial"].iloc[1] == expected_second
    db = Database.load(run / "database.npz")
    assert len(db) == int(summary["converged"].sum())


@pytest.mark.slow
@pytest.mark.parametrize("content", [None, b"not a database", b""])
def test_a_bad_database_file_exits_2_before_any_output(cmpx, content):
    path = cmpx.cwd / "db.npz"
    if content is not None:
        path.write_bytes(content)
    run = cmpx.cwd / "run"
    done = cmpx("loo", *TINY, f"database.path={path}", f"hydra.run.dir={run}")
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0, done.stderr
    assert "database.path" in done.stderr and "db.npz" in done.stderr
    assert not run.exists()


@pytest.mark.slow
def test_joblib_multirun_runs_two_jobs(cmpx):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    sweep = cmpx.cwd / "sweep"
    done = cmpx("learn", "-m", "seed=0,1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                *TINY[:-1], "learner.max_epochs=1", "log.mcap=false",
                f"hydra.sweep.dir={sweep}")
    assert done.returncode == 0, done.stderr
    tables = [pd.read_csv(sweep / str(job) / "summary.csv") for job in (0, 1)]
    assert [int(t["seed"].iloc[0]) for t in tables] == [0, 1]


@pytest.mark.slow
def test_a_sweep_aggregates_into_one_table(cmpx):
    # what experiments/aggregate_sweep.py hands to fig5.py: every job's summary.csv
    from cmpx.analysis.figures_fig5 import REQUIRED
    from cmpx.analysis.summaries import SUMMARY_FILE, epochs_table, load_summaries

    sweep = cmpx.cwd / "sweep"
    done = cmpx("learn", "-m", "seed=0,1", *TINY[:-1], "learner.max_epochs=2", "log.mcap=false",
                f"hydra.sweep.dir={sweep}")
    assert done.returncode == 0, done.stderr
    files = sorted(sweep.rglob(SUMMARY_FILE))
    assert len(files) == 2
    _, rows = load_summaries([str(f) for f in files], REQUIRED)
    assert sorted(rows["seed"].unique()) == [0, 1] and len(rows) == 4
    table = epochs_table(rows)
    learn = table[table["protocol"] == "learn"].iloc[0]
    assert learn["n"] == 4 and learn["mean_epochs"] == pytest.approx(rows["epochs"].mean())


# ---------------------------------------------------------------- in process
# The protocols called directly on three holes (near tip, centre, far tip) of the
# same short movement, e_c = 14: every hole meets it within 4 epochs from a zero
# TP (hole 0 at epoch 1, holes 6 and 12 at epoch 2), so every TP enters the database.
THREE = ["task.only=[0,6,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
         "learner.max_epochs=4", "learner.e_c=14.0", "nthread=1", "log.mcap=false"]


class Recorder:
    """Keeps what a protocol reports, with the database's holes at each save."""

    def __init__(self):
        self.epochs, self.done, self.saved = [], [], []

    def epoch(self, protocol, report):
        self.epochs.append((protocol, report.holes.tolist(), report.epochs.tolist()))

    def hole_done(self, protocol, result, order=None, gp_std=None):
        self.done.append((protocol, result.hole, order))

    def database(self, db):
        self.saved.append([m["hole"] for m in db.entry_meta])


@pytest.fixture(scope="module")
def three():
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    return Setup.from_conf(compose_conf(THREE))


@pytest.fixture(scope="module")
def learned(three):
    from cmpx import protocols

    recorder = Recorder()
    results, db = protocols.learn(three, recorder)
    return results, db, recorder


def with_database(setup, **changes):
    import dataclasses

    database = dataclasses.replace(setup.conf.database, **changes)
    return dataclasses.replace(setup, conf=dataclasses.replace(setup.conf, database=database))


def initials_given(monkeypatch):
    """Wrap the protocols' learn_holes to keep each call's (holes, initial TPs, name)."""
    from cmpx import protocols

    calls = []
    original = protocols.learn_holes

    def recording(setup, holes, initial, name, **kw):
        calls.append((list(holes), np.array(initial), name))
        return original(setup, holes, initial, name, **kw)

    monkeypatch.setattr(protocols, "learn_holes", recording)
    return calls


def test_learn_in_process_stores_each_tp_in_its_converging_epoch(three, learned):
    results, db, recorder = learned
    assert [r.hole for r in results] == [0, 6, 12]
    assert [(r.epochs, r.converged, r.initial) for r in results] == [
        (1, True, "zero"), (2, True, "zero"), (2, True, "zero")]
    # saved when hole 0 converged (epoch 1), when 6 and 12 did (epoch 2), and at the end
    assert recorder.saved == [[0], [0, 6, 12], [0, 6, 12]]
    assert recorder.epochs == [("learn", [0, 6, 12], [1, 1, 1]), ("learn", [6, 12], [2, 2])]
    assert recorder.done == [("learn", 0, None), ("learn", 6, None), ("learn", 12, None)]
    by_hole = {r.hole: r for r in results}
    for i, meta in enumerate(db.entry_meta):
        r = by_hole[meta["hole"]]
        assert meta["epochs"] == r.epochs and meta["protocol"] == "learn"
        assert np.array_equal(db.w_tau[i], r.weights)
        assert np.array_equal(db.queries[i], three.holes[r.hole])
        assert np.array_equal(db.w_q[i], three.dmp_weights[r.hole])


def test_loo_starts_each_hole_from_the_others_only(three, learned, monkeypatch):
    from cmpx import protocols
    from cmpx.database.generalize import estimate_initial

    learn_results, db, _ = learned
    # locally weighted regression: cheap, and an estimate that included the hole
    # would be dominated by its own TP
    setup = with_database(three, generalizer="lwr")
    calls = initials_given(monkeypatch)
    results = protocols.loo(setup, Recorder(), db)
    ((holes, initial, name),) = calls  # all holes in one batch
    assert holes == [0, 6, 12] and name == "lwr"
    assert [r.initial for r in results] == ["lwr"] * 3
    for i, k in enumerate(holes):
        row = [m["hole"] for m in db.entry_meta].index(k)
        own = db.w_tau[row]
        without = estimate_initial(db.without(row), setup.holes[k],
                                   protocols.generalizer(setup)).w_tau
        with_it = estimate_initial(db, setup.holes[k], protocols.generalizer(setup)).w_tau
        assert np.array_equal(initial[i], without)  # the same fit on the same entries
        assert np.linalg.norm(with_it - own) < 0.5 * np.linalg.norm(without - own)
    # the others' TPs are a better start than zero: the first errors drop
    first_loo = sum(r.e_p[0] for r in results)
    first_zero = sum(r.e_p[0] for r in learn_results)
    assert first_loo < 0.9 * first_zero


def test_expand_grows_the_database_one_hole_at_a_time_in_order(three, monkeypatch):
    import dataclasses

    from cmpx import protocols

    conf = three.conf
    setup = dataclasses.replace(three, conf=dataclasses.replace(
        conf, task=dataclasses.replace(conf.task, order=[0, 12, 6]),
        database=dataclasses.replace(conf.database, generalizer="mean")))
    calls = initials_given(monkeypatch)
    recorder = Recorder()
    results, db = protocols.expand(setup, recorder)
    assert [r.hole for r in results] == [0, 12, 6]
    assert all(r.converged for r in results)
    assert recorder.done == [("expand", 0, 1), ("expand", 12, 2), ("expand", 6, 3)]
    assert recorder.saved == [[0], [0, 12], [0, 12, 6]]  # one entry per hole, in order
    assert [m["protocol"] for m in db.entry_meta] == ["expand"] * 3
    assert [name for _, _, name in calls] == ["zero", "mean", "mean"]
    assert [r.initial for r in results] == ["zero", "mean", "mean"]
    first, second, third = (initial[0] for _, initial, _ in calls)
    assert not first.any()
    # each hole starts from the database as it stood: hole 0's TP, then the mean of two
    assert np.array_equal(second, results[0].weights)
    assert np.allclose(third, (results[0].weights + results[1].weights) / 2, rtol=0,
                       atol=1e-12)
    for i, r in enumerate(results):
        assert np.array_equal(db.w_tau[i], r.weights)


def test_expansion_order_spans_the_holes_first_and_keeps_the_unlisted_last(three):
    import dataclasses

    from cmpx.protocols import expansion_order, selected_holes

    def with_task(**changes):
        task = dataclasses.replace(three.conf.task, **changes)
        return dataclasses.replace(three, conf=dataclasses.replace(three.conf, task=task))

    assert selected_holes(three) == [0, 6, 12]
    assert expansion_order(three) == [0, 12, 6]  # the two tips, then the centre
    assert expansion_order(with_task(order=[6])) == [6, 0, 12]
    assert expansion_order(with_task(order=[12, 3, 0])) == [12, 0, 6]  # 3 is not selected
    assert selected_holes(with_task(only=None)) == list(range(13))
