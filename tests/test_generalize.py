"""Generalization F: c -> [w_q, w_tau] (eq 23): GPR, LWR and the mean baseline."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning

from cmpx.config import default_conf
from cmpx.database import (
    Database,
    GPRGeneralizer,
    LWRGeneralizer,
    MeanGeneralizer,
    estimate_initial,
    make_generalizer,
)

C0 = np.array([0.55, 0.0])
# The paper's layout: 13 holes on a 5 cm diamond around C0 (configs/task/peg_in_hole.yaml).
DIAMOND = np.asarray(default_conf().task.holes)


def _features(C):
    u = (np.asarray(C) - C0) / 0.1  # in [-1, 1] on the diamond
    x, y = u[:, 0], u[:, 1]
    return np.stack([x, y, x * y, np.sin(1.2 * x + 0.7 * y), np.cos(0.9 * y) - 1, 0.5 * x**2], 1)


class SmoothMap:
    """w(c) = offset + features(c) @ A: K smooth outputs sharing a large common offset."""

    def __init__(self, k=30, seed=1):
        rng = np.random.default_rng(seed)
        self.A = rng.normal(size=(6, k))
        self.offset = 20.0 + 5.0 * rng.normal(size=k)

    def __call__(self, C):
        return self.offset + _features(C) @ self.A


def _spread(W):
    """RMS over outputs of each output's std across the examples (the offset excluded)."""
    return float(np.sqrt(np.mean(W.std(axis=0) ** 2)))


def _loo_rms(gen, C, W):
    errs = []
    for k in range(len(C)):
        keep = np.arange(len(C)) != k
        errs.append(gen.fit(C[keep], W[keep]).predict(C[k : k + 1])[0] - W[k])
    return float(np.sqrt(np.mean(np.square(errs))))


@pytest.fixture(scope="module")
def data():
    w = SmoothMap()
    noise = np.random.default_rng(2).normal(scale=0.01, size=(len(DIAMOND), 30))
    return DIAMOND, w(DIAMOND) + noise, w


@pytest.fixture(scope="module")
def loo(data):
    C, W, _ = data
    return {name: _loo_rms(make_generalizer(name), C, W) / _spread(W)
            for name in ("gpr", "lwr", "mean")}


def test_offset_dominates_spread(data):
    _, W, _ = data
    assert np.abs(W.mean(axis=0)).mean() > 10 * _spread(W)  # a large common part


@pytest.mark.slow
def test_gpr_recovers_smooth_map_leave_one_out(loo):
    # Measured 0.064; the tips of the diamond (extrapolation) dominate it.
    assert loo["gpr"] < 0.15


@pytest.mark.slow
def test_lwr_recovers_smooth_map_leave_one_out(loo):
    # Measured 0.23: an affine local fit misses the curvature the GP captures.
    assert loo["lwr"] < 0.4


@pytest.mark.slow
def test_mean_baseline_is_worse_than_gpr(loo):
    # The mean ignores c: its LOO error is the spread itself (~1.08 with L = 12).
    assert loo["mean"] > 0.9
    assert loo["gpr"] < 0.25 * loo["mean"]
    assert loo["lwr"] < 0.5 * loo["mean"]


def test_gpr_interpolates_between_holes(data):
    C, W, w = data
    gen = GPRGeneralizer().fit(C, W)
    mid = C0 + np.array([[0.025, 0.025], [-0.025, 0.0], [0.0, 0.035]])
    err = np.sqrt(np.mean((gen.predict(mid) - w(mid)) ** 2))
    assert err < 0.05 * _spread(W)


@pytest.mark.slow
def test_gpr_std_small_at_data_and_grows_away(data):
    C, W, _ = data
    gen = GPRGeneralizer().fit(C, W)
    mean, std = gen.predict(C, return_std=True)
    assert mean.shape == std.shape == W.shape
    s = _spread(W)
    assert std.mean() < 0.1 * s
    ray = np.array([C0 + [d, 0.0] for d in (0.1, 0.15, 0.2, 0.3, 0.5)])  # 0.1 = a tip
    far = gen.predict(ray, return_std=True)[1].mean(axis=1)
    assert np.all(np.diff(far) > 0)
    assert far[-1] > 10 * std.mean()
    assert far[-1] > s  # far from H the GP is back to its prior: no better than the mean


@pytest.mark.slow
def test_gpr_latent_std_excludes_noise(data):
    C, W, _ = data
    noisy = GPRGeneralizer().fit(C, W).predict(C, return_std=True)[1]
    latent = GPRGeneralizer(std_includes_noise=False).fit(C, W).predict(C, return_std=True)[1]
    assert np.all(latent <= noisy + 1e-12) and latent.mean() < noisy.mean()


@pytest.mark.slow
def test_gpr_same_seed_same_prediction(data):
    C, W, _ = data
    q = C0 + np.array([[0.03, -0.02], [0.12, 0.0]])
    a_m, a_s = GPRGeneralizer(n_restarts_optimizer=4, random_state=7).fit(C, W).predict(
        q, return_std=True)
    b_m, b_s = GPRGeneralizer(n_restarts_optimizer=4, random_state=7).fit(C, W).predict(
        q, return_std=True)
    np.testing.assert_array_equal(a_m, b_m)
    np.testing.assert_array_equal(a_s, b_s)


@pytest.mark.slow
def test_gpr_bound_notice_is_silenced_locally_and_recorded():
    C = DIAMOND
    W = SmoothMap(k=4)(C)  # noise-free: the WhiteKernel ends on its lower bound
    filters_before = list(warnings.filters)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gen = GPRGeneralizer().fit(C, W)
    assert any("noise_level" in name for name in gen.hyperparameters_at_bounds_)
    assert warnings.filters == filters_before


def test_lwr_reproduces_an_affine_map():
    rng = np.random.default_rng(4)
    B, a = rng.normal(size=(2, 5)), 10 + rng.normal(size=5)
    W = a + (DIAMOND - C0) @ B * 10
    err = _loo_rms(LWRGeneralizer(), DIAMOND, W)
    assert err < 1e-2 * _spread(W)
    far = LWRGeneralizer().fit(DIAMOND, W).predict(np.array([[5.0, 5.0]]))
    assert np.all(np.isfinite(far))  # no underflow far from the data


def test_mean_generalizer_statistics(data):
    C, W, _ = data
    mean, std = MeanGeneralizer().fit(C, W).predict(C[:3], return_std=True)
    np.testing.assert_allclose(mean, np.tile(W.mean(0), (3, 1)))
    np.testing.assert_allclose(std, np.tile(W.std(0, ddof=1), (3, 1)))


@pytest.mark.parametrize("name", ["gpr", "lwr", "mean"])
def test_empty_database_predicts_zeros(name):
    gen = make_generalizer(name).fit(np.zeros((0, 2)), np.zeros((0, 6)))
    mean, std = gen.predict(np.array([[0.5, 0.1], [0.6, 0.0]]), return_std=True)
    assert mean.shape == std.shape == (2, 6)
    assert np.all(mean == 0) and np.all(std == 0)


@pytest.mark.parametrize("name", ["gpr", "lwr", "mean"])
def test_single_example_is_returned_everywhere(name):
    w = np.arange(6.0) + 3
    gen = make_generalizer(name).fit(np.array([[0.55, 0.0]]), w[None])
    mean, std = gen.predict(np.array([[0.55, 0.0], [0.9, -0.4]]), return_std=True)
    np.testing.assert_array_equal(mean, np.tile(w, (2, 1)))
    assert np.all(std == 0)


def test_make_generalizer():
    assert isinstance(make_generalizer("gpr", n_restarts_optimizer=1), GPRGeneralizer)
    assert make_generalizer("lwr", bandwidth=0.07).bandwidth == 0.07
    with pytest.raises(ValueError, match="'gpr', 'lwr', 'mean'"):
        make_generalizer("knn")


def test_predict_validates_inputs(data):
    C, W, _ = data
    gen = MeanGeneralizer()
    with pytest.raises(Exception, match="not fitted"):
        gen.predict(C)
    gen.fit(C, W)
    with pytest.raises(ValueError, match="dimension 3"):
        gen.predict(np.zeros((1, 3)))
    with pytest.raises(ValueError):
        gen.fit(C, W[:-1])


# ------------------------------------------------- on a database of CMPs


def _tp_database(with_dmp=True):
    """13 holes, TPs (25 x 7) and DMP weights (3 x 10) smooth in c, with a common part."""
    rng = np.random.default_rng(5)
    tau_map, q_map = SmoothMap(k=25 * 7, seed=6), SmoothMap(k=3 * 10, seed=7)
    db = Database(25, 7)
    for k, c in enumerate(DIAMOND):
        w_tau = tau_map(c[None])[0] + rng.normal(scale=0.01, size=175)
        w_q = q_map(c[None])[0].reshape(3, 10) if with_dmp else None
        db.add(c, w_tau.reshape(25, 7), w_q, hole=k)
    return db


@pytest.mark.slow
def test_estimate_initial_leave_one_out_on_a_database():
    db = _tp_database()
    errs = []
    for k in range(len(db)):
        est = db.without(k).generalize(db.queries[k], "gpr", n_restarts_optimizer=1)
        assert est.w_tau.shape == est.w_tau_std.shape == (25, 7)
        assert est.w_q.shape == est.w_q_std.shape == (3, 10)
        errs.append(est.w_tau - db.w_tau[k])
    rms = np.sqrt(np.mean(np.square(errs)))
    assert rms < 0.15 * _spread(db.w_tau.reshape(len(db), -1))


def test_estimate_initial_several_queries_and_instances():
    db = _tp_database(with_dmp=False)
    proto = LWRGeneralizer(bandwidth=0.06)
    est = estimate_initial(db, db.queries[:4], proto)
    assert est.w_tau.shape == (4, 25, 7) and est.w_q.shape == (4, 0, 0)
    assert not hasattr(proto, "n_outputs_")  # the prototype is cloned, not fitted
    one = estimate_initial(db, db.queries[2], proto)
    np.testing.assert_allclose(one.w_tau, est.w_tau[2])


def test_estimate_initial_empty_database_is_zero():
    db = Database(25, 7, dmp_shape=(3, 10))
    est = db.generalize([0.55, 0.0])
    assert est.w_tau.shape == (25, 7) and est.w_q.shape == (3, 10)
    assert all(np.all(a == 0) for a in est)


@pytest.mark.slow
def test_gpr_warns_when_the_selected_optimum_is_not_stationary(data, monkeypatch):
    from cmpx.database import generalize as gen_mod

    C, W, _ = data
    real = gen_mod.scipy.optimize.minimize

    def stalled(fun, x0, **kwargs):
        res = real(fun, x0, **kwargs)
        res.status, res.message, res.jac = 2, "ABNORMAL (simulated)", res.jac + 1e3
        return res

    monkeypatch.setattr(gen_mod.scipy.optimize, "minimize", stalled)
    with pytest.warns(ConvergenceWarning, match="stationary"):
        gen = GPRGeneralizer(n_restarts_optimizer=2).fit(C, W)
    assert len(gen.optimizer_runs_) == 3
    assert not any(run["stationary"] for run in gen.optimizer_runs_)


@pytest.mark.slow
def test_gpr_abnormal_stop_at_a_stationary_point_does_not_warn():
    # Noise-free DMP-like weights: sklearn's own optimiser reports "ABNORMAL" line
    # searches here although the optimum is reached (see GPRGeneralizer._optimize).
    rng = np.random.default_rng(0)
    W = SmoothMap(k=30, seed=7)(DIAMOND)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(0, 13, 3):
            keep = np.arange(13) != k
            GPRGeneralizer(n_restarts_optimizer=1, random_state=int(rng.integers(100))).fit(
                DIAMOND[keep], W[keep])
