"""``cmpx rl``: PI^BB and the CMA-ES wrapper on a known quadratic, rollouts on the
learner's execution code, the command's files read back, and its bad input."""

import copy
import dataclasses

import numpy as np
import pandas as pd
import pytest

from cmpx.cli import main
from cmpx.config import default_conf
from cmpx.database import Database
from cmpx.learner import Setup
from cmpx.rl import CmaEs, PiBB, cost_weights, run_rollouts, search

# A reduced task: short movement (~0.9 s, 900 steps), one or two holes.
SHORT = ["task.t_approach=0.5", "task.t_insert=0.3", "task.t_hold=0.1", "nthread=1"]


def _quadratic(x):
    """An ill-conditioned quadratic (condition 100) with its minimum 0 at x = 1."""
    scale = np.logspace(0, 2, x.shape[1], base=10) ** 0.5
    return (((x - 1.0) * scale) ** 2).sum(axis=1)


@pytest.mark.parametrize("cls", [PiBB, CmaEs])
def test_optimisers_reduce_a_known_quadratic(cls):
    opt = cls(np.zeros(8), 0.5, 10, np.random.default_rng(3))
    start = _quadratic(np.zeros((1, 8)))[0]
    for _ in range(80):
        x = opt.ask()
        assert x.shape == (10, 8)
        opt.tell(x, _quadratic(x))
    final = _quadratic(opt.mean[None])[0]
    assert final < 0.05 * start, (start, final)
    assert np.abs(opt.mean - 1.0).max() < 0.5


@pytest.mark.parametrize("cls", [PiBB, CmaEs])
def test_optimisers_draw_only_from_their_own_generator(cls):
    def run(noise_between):
        opt = cls(np.zeros(4), 1.0, 6, np.random.default_rng(7))
        for _ in range(5):
            x = opt.ask()
            if noise_between:
                np.random.standard_normal(3)  # noqa: NPY002 - the global generator others use
            opt.tell(x, _quadratic(x))
        return opt.mean

    assert np.array_equal(run(False), run(True))


def test_pibb_weights_and_covariance_update_by_hand():
    w = cost_weights(np.array([1.0, 2.0, 3.0]), eliteness=10.0)
    expected = np.exp(-10.0 * np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(w, expected / expected.sum())
    np.testing.assert_allclose(cost_weights(np.ones(4), 10.0), 0.25)
    opt = PiBB(np.zeros(2), 1.0, 3, np.random.default_rng(0), eliteness=10.0,
               covariance_rate=0.5, min_relative_variance=0.0)
    samples = np.array([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]])
    opt.tell(samples, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(opt.mean, w @ samples)
    np.testing.assert_allclose(opt.variance, 0.5 * 1.0 + 0.5 * (w @ samples**2))
    opt.min_relative_variance = 0.5
    opt.tell(samples, np.array([1.0, 1.0, 1.0]))
    assert opt.variance.min() >= 0.5 * opt.variance.max() - 1e-15
    opt.tell(opt.mean + np.array([[30.0, 0.0], [-30.0, 0.0], [0.0, 0.0]]), np.ones(3))
    assert opt.variance.max() == 1.0  # never above sigma0^2: far samples do not widen it


@pytest.fixture(scope="module")
def setup():
    return Setup.from_conf(default_conf([*SHORT, "task.only=[0,6]"], command="rl"))


def test_a_rollout_does_not_depend_on_its_batch_and_keeps_its_tp(setup):
    w = np.random.default_rng(0).normal(0.0, 0.5, (3, 25, 7))
    together = run_rollouts(setup, [0, 6, 0], w, [1, 1, 2])
    alone = run_rollouts(setup, [6], w[1:2], [1])
    # Bit for bit: one computation in two batches. MuJoCo steps each simulation on
    # its own data, the loop's numpy work over the batch is elementwise (or one
    # call per matrix), and e_p is summed in step order, whatever the batch size.
    assert together.e_p[1] == alone.e_p[0]
    assert together.e_p[0] != together.e_p[2]  # another TP and another noise draw
    assert not together.failed.any() and np.isfinite(together.e_p).all()


def test_search_stops_at_e_c_on_the_first_rollout_that_meets_it(setup):
    conf = copy.deepcopy(setup.conf)
    conf.learner.e_c, conf.rl.method = 1000.0, "pibb"
    results = search(dataclasses.replace(setup, conf=conf), [0, 6], np.zeros((2, 25, 7)))
    assert [r.rollouts for r in results] == [1, 1]
    assert [r.rollouts_to_e_c for r in results] == [1, 1]


@pytest.mark.slow
def test_cmpx_rl_writes_both_csvs_and_a_database_and_stops_at_its_budget(cmpx, tmp_path):
    budget, population = 8, 3  # 1 + 2 generations of 3 = 7; a third would make 10
    # e_c = 1: never met, so the budget is what stops the search
    run = cmpx("rl", *SHORT, "task.only=[6]", "learner.e_c=1", f"rl.budget={budget}",
               f"rl.population={population}", f"hydra.run.dir={tmp_path}/run")
    assert run.returncode == 0, run.stderr
    out = tmp_path / "run"
    rollouts = pd.read_csv(out / "rollouts.csv")
    summary = pd.read_csv(out / "summary.csv")
    assert list(rollouts.columns[:8]) == ["method", "init", "seed", "hole", "generation",
                                          "rollout", "e_p", "best_so_far"]
    assert len(summary) == 1
    row = summary.iloc[0]
    assert row["rollouts"] == 7 == len(rollouts) <= budget
    assert list(rollouts["rollout"]) == list(range(1, 8))
    assert list(rollouts["generation"]) == [0, 1, 1, 1, 2, 2, 2]
    np.testing.assert_array_equal(rollouts["best_so_far"], np.minimum.accumulate(rollouts["e_p"]))
    assert row["best_e_p"] == rollouts["e_p"].min()
    assert not row["converged"] and pd.isna(row["rollouts_to_e_c"])
    db = Database.load(out / "database.npz", n_kernels=25, n_dofs=7, query_dim=2)
    assert len(db) == 1 and db.entry_meta[0]["hole"] == 6
    assert db.entry_meta[0]["best_e_p"] == row["best_e_p"]
    assert np.abs(db.w_tau[0]).max() > 0  # a sampled TP, not the zero start


BAD = [
    (["rl.budget=0"], "rl.budget"),
    (["rl.sigma0=-1"], "rl.sigma0"),
    (["rl.method=reinforce"], "rl.method"),
    (["rl.init=database"], "rl.init=database"),
    (["rl.init=database", "database.path=missing.npz"], "database.path"),
]


@pytest.mark.parametrize(("overrides", "key"), BAD, ids=[b[1] for b in BAD])
def test_bad_input_exits_2_with_one_line_and_no_output(overrides, key, capsys, tmp_path,
                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    assert main(["rl", *overrides]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and key in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_new_run_sets_an_earlier_one_aside(tmp_path):
    from cmpx.output.previous import set_aside_earlier_run
    from cmpx.rl.runs import RUN_FILES

    (tmp_path / "rollouts.csv").write_text("old\n")
    (tmp_path / "summary.csv").write_text("old\n")
    set_aside_earlier_run(tmp_path, RUN_FILES)
    assert not (tmp_path / "rollouts.csv").exists()
    assert (tmp_path / "previous-1" / "rollouts.csv").read_text() == "old\n"
    set_aside_earlier_run(tmp_path, RUN_FILES)  # nothing left to move
    assert sorted(p.name for p in tmp_path.iterdir()) == ["previous-1"]
