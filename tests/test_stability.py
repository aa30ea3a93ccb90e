"""The stability check of Section III-C (cmpx/stability.py) and `cmpx stability`."""

import dataclasses

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from scipy import signal

from cmpx import stability as st
from cmpx.config import (
    ConfigError,
    StabilityConf,
    default_conf,
    validate,
)

TF = st.TransferFunction
CONF = default_conf()


def test_ratio_is_exactly_one_without_learning():
    P = TF((45.0,), (1.0, 250.0, 1900.0, 2100.0))
    C = st.pd_controller(500.0, 108.0)
    w = np.logspace(-1, 3, 50)
    r = st.convergence_ratio(w, P, C, st.learning_gain(0.0, 0.0), st.PAPER_Q)
    np.testing.assert_array_equal(r, np.ones_like(w))


def test_ratio_of_a_first_order_plant_by_hand():
    # P = 1/(s + 1), C = 0, K = 1, Q = 1: E_i/E_{i-1} = (s + 1)/(s + 2).
    P, C, K, Q = TF((1.0,), (1.0, 1.0)), TF((0.0,), (1.0,)), TF((1.0,), (1.0,)), TF((1.0,),
                                                                                  (1.0,))
    r = st.convergence_ratio(np.array([1.0, 2.0]), P, C, K, Q)
    np.testing.assert_allclose(np.abs(r), [np.sqrt(2 / 5), np.sqrt(5 / 8)], rtol=1e-12)
    m = st.gamma(P, C, K, Q, (0.1, 10.0))
    # |(jw + 1)/(jw + 2)| increases with w: the supremum is at the band's top.
    assert m.gamma == pytest.approx(np.sqrt(101 / 104), rel=1e-6)
    assert m.omega_peak == pytest.approx(10.0, rel=1e-3)
    assert m.epoch_loop_stable and m.converges
    np.testing.assert_allclose(st.epoch_loop_poles(P, C, K, Q), [-2.0])


def test_gamma_finds_an_interior_peak_and_flags_an_unstable_loop():
    # A lightly damped Q: near its resonance (10 rad/s) the ratio exceeds 1.
    P, C, K = TF((1.0,), (1.0, 1.0)), TF((1.0,), (1.0,)), TF((1.0,), (1.0,))
    Q = TF((100.0,), (1.0, 2.0, 100.0))
    m = st.gamma(P, C, K, Q, (0.1, 100.0))
    assert m.gamma > 1.5 and m.omega_peak == pytest.approx(10.0, rel=0.1)
    assert m.epoch_loop_stable and not m.converges  # s^3 + 4 s^2 + 104 s + 300
    # A negative learning gain: the loop within one epoch, (s + 2) - 10, is unstable.
    bad = st.gamma(P, C, K, TF((-10.0,), (1.0,)), (0.1, 100.0))
    assert not bad.epoch_loop_stable and not bad.converges
    np.testing.assert_allclose(st.epoch_loop_poles(P, C, K, TF((-10.0,), (1.0,))), [8.0])


def test_paper_q_is_eq_20():
    assert st.PAPER_Q.num == (12.44, 248.9, 2738.0)
    assert st.PAPER_Q.den == (1.0, 8.93, 180.4, 338.7)
    assert st.PAPER_Q.dc_gain == pytest.approx(2738 / 338.7)
    assert st.PAPER_Q.is_stable
    assert "12.44 s^2 + 248.9 s + 2738" in str(st.PAPER_Q)


def test_k_and_c_are_the_pd_polynomials():
    K = st.learning_gain(20.0, 5.0)
    assert K(2j) == pytest.approx(20 + 10j)
    C = st.pd_controller(500.0, 100.0)
    assert C(0) == pytest.approx(500.0)


def test_zoh_discretisation_matches_scipy():
    for tf in (st.PAPER_Q, TF((45.0,), (1.0, 255.8, 6758.0, 2.464e4)),
               TF((3.0, 1.0), (1.0, 1e3, 1e5, 1e8))):
        num, den = st.zoh_discretize(tf, 1e-3)
        num_ref, den_ref, _ = signal.cont2discrete((tf.num, tf.den), 1e-3, method="zoh")
        np.testing.assert_allclose(num, np.ravel(num_ref), atol=1e-12)
        np.testing.assert_allclose(den, den_ref, atol=1e-12)


def test_plant_from_closed_loop_inverts_closing_the_loop():
    P = TF((31.0,), (1.0, 177.0, 1315.0, 1479.0))
    C = st.pd_controller(500.0, 108.5)
    back = st.plant_from_closed_loop(st.closed_loop(P, C), C)
    np.testing.assert_allclose(back.num, P.num, rtol=1e-9)
    np.testing.assert_allclose(back.den, P.den, rtol=1e-9)
    # The ratio of eq 18 only depends on T = P/(1 + PC): 1/(1 + T K Q).
    w = np.logspace(-1, 2, 20)
    K = st.learning_gain(20.0, 20.0)
    T = st.closed_loop(P, C)
    np.testing.assert_allclose(st.convergence_ratio(w, P, C, K, st.PAPER_Q),
                               1 / (1 + T.freqresp(w) * K.freqresp(w) * st.PAPER_Q.freqresp(w)),
                               rtol=1e-9)


def test_identification_recovers_a_known_third_order_system():
    true = TF((2.0, 30.0, 400.0), (1.0, 10.0, 100.0, 300.0))
    dt = 1e-3
    u = st.band_limited_noise(4001, 50.0, dt, 4, seed=3)
    y = true.simulate(u, dt)
    rng = np.random.default_rng(0)
    y_noisy = y + 0.002 * y.std() * rng.standard_normal(y.shape)
    fit = st.fit_transfer_function(u[:, :2], y_noisy[:, :2], dt, inits=(st.PAPER_Q,))
    np.testing.assert_allclose(fit.tf.num, true.num, rtol=0.03)
    np.testing.assert_allclose(fit.tf.den, true.den, rtol=0.03)
    assert fit.fit_estimation > 99.0
    assert st.fit_percent(y[:, 2:], fit.tf.simulate(u[:, 2:], dt)) > 99.0
    assert fit.tf.is_stable


def test_fit_percent_is_the_nrmse_fit():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert st.fit_percent(y, y) == 100.0
    assert st.fit_percent(y, np.full(4, 1.5)) == pytest.approx(0.0)


def test_our_regression_is_identified_as_a_low_pass_like_eq_20():
    settings = st.RegressionSettings(duration=2.0)
    fit = st.identify_regression(settings, realisations=2)
    assert fit.tf.is_stable and fit.tf.order == 3
    assert fit.fit_validation > 80.0
    # Same structure as eq 20: a finite DC gain of a few units, ~b2/s at high frequency.
    assert 2.0 < fit.tf.dc_gain < 20.0
    assert 5.0 < fit.tf.num[0] < 30.0  # eq 20: 12.44


def test_regression_response_is_linear_in_the_error():
    settings = st.RegressionSettings(duration=1.0)
    eps = st.band_limited_noise(1001, 30.0, 1e-3, 2, seed=1)
    a = st.regression_response(settings, eps)
    b = st.regression_response(settings, 3.0 * eps[:, :1] - eps[:, 1:])
    np.testing.assert_allclose(b[:, 0], 3.0 * a[:, 0] - a[:, 1], atol=1e-9)


@pytest.mark.parametrize("change,key", [
    (dict(band_low=0.0), "stability.band_low"),
    (dict(band_low=10.0, band_high=5.0), "stability.band_high"),
    (dict(axis="w"), "stability.axis"),
    (dict(chirp_f0=5.0, chirp_f1=1.0), "stability.chirp_f1"),
    (dict(amplitude=-1.0), "stability.amplitude"),
])
def test_bad_stability_config_names_the_key(change, key):
    conf = dataclasses.replace(CONF, stability=dataclasses.replace(StabilityConf(), **change))
    with pytest.raises(ConfigError) as err:
        validate(conf)
    assert err.value.key == key


REDUCED = ["stability.chirp_duration=2.0", "stability.chirp_f0=0.5", "task.t_approach=1.0",
           "task.t_insert=0.8", "task.t_hold=0.2", "nthread=1"]


def test_stability_command_writes_fig1_and_the_ratio_table(tmp_path):
    from conftest import run_cmpx

    out = tmp_path / "run"
    done = run_cmpx("stability", *REDUCED, f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out / "stability.csv")
    assert list(table.columns) == ["omega", "ratio_paper_eq20", "ratio_ours_capped",
                                   "ratio_ours_uncapped", "ratio_ours_paper_settings"]
    assert (np.diff(table["omega"]) > 0).all() and table["omega"].iloc[0] == pytest.approx(0.1)
    assert np.isfinite(table.to_numpy()).all() and (table.iloc[:, 1:] > 0).all().all()
    image = mpimg.imread(out / "fig1.png")
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500
    for name in ("q_bode.png", "plant.png", "identification.json", "q_bode.csv"):
        assert (out / name).stat().st_size > 0
    assert "gamma = " in done.stdout and "paper, eq 20" in done.stdout


def test_the_learning_commands_check_is_cheap_at_the_defaults():
    import time

    start = time.perf_counter()
    check = st.check(CONF)
    elapsed = time.perf_counter() - start
    assert np.isfinite(check.margin.gamma) and check.margin.gamma > 0
    assert st.stability_margin(CONF) == check.margin.gamma
    assert (check.warning() is None) == check.margin.converges
    if check.source == "cache":  # else the physics changed: refresh cmpx.stability.CACHE
        assert elapsed < 2.0
