"""The stability check of Section III-C (cmpx.stability) and `cmpx stability`."""

import dataclasses
import json
import logging
import math

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from scipy import signal

from cmpx import stability as st
from cmpx.config import (
    ConfigError,
    default_conf,
    validate,
)
from cmpx.stability import criterion, store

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


def test_zoh_discretisation_matches_scipy_on_the_transfer_function():
    for tf in (st.PAPER_Q, TF((45.0,), (1.0, 255.8, 6758.0, 2.464e4)),
               TF((3.0, 1.0), (1.0, 1e3, 1e5, 1e8)), TF((2.0, 0.5), (1.0, 4.0))):
        num, den = st.zoh_discretize(tf, 1e-3)
        num_ref, den_ref, _ = signal.cont2discrete((tf.num, tf.den), 1e-3, method="zoh")
        np.testing.assert_allclose(num, np.ravel(num_ref), atol=1e-12)
        np.testing.assert_allclose(den, den_ref, atol=1e-12)
    num, den = st.zoh_discretize(TF((3.0,), (2.0,)), 1e-3)  # a static gain
    assert num.tolist() == [1.5] and den.tolist() == [1.0]
    with pytest.raises(ValueError, match="improper"):
        st.zoh_discretize(st.pd_controller(1.0, 1.0), 1e-3)


@pytest.mark.parametrize("poles", [(-173.7, -26.1, -4.33), (-900.0, -300.0, -20.0),
                                   (-1.0, -3.0, -7.0)])
def test_zoh_step_response_is_the_sampled_continuous_one(poles):
    # A step is held exactly by a zero-order hold, so the discretised system's step
    # response is the continuous one at the samples: N/prod(s - p) has
    # y(t) = G(0) + sum_k r_k exp(p_k t), r_k = N / (p_k prod_{j != k} (p_k - p_j)).
    N, dt = 36.0, 1e-3
    t = np.arange(4000) * dt
    exact = np.full_like(t, N / np.prod(-np.asarray(poles)))
    for k, p in enumerate(poles):
        exact += N / (p * np.prod([p - q for j, q in enumerate(poles) if j != k])) * np.exp(p * t)
    y = TF((N,), tuple(np.poly(poles))).simulate(np.ones_like(t), dt)
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-6 * np.max(np.abs(exact)))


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
                               st.ratio_from_closed_loop(T.freqresp(w), w, K, st.PAPER_Q),
                               rtol=1e-9)


@pytest.mark.slow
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
    # the mean is removed per column (realisation): a constant offset of one column
    # does not change that column's fit
    two = np.column_stack([y, y + 100.0])
    assert st.fit_percent(two, np.column_stack([np.full(4, 1.5), np.full(4, 101.5)])) == \
        pytest.approx(0.0, abs=1e-12)
    assert st.fit_percent(y, 2 * y - 1.5) == pytest.approx(0.0, abs=1e-12)


def test_frequency_response_estimate_of_a_first_order_lag():
    # White noise through 20/(s + 20): the H1 estimate follows |G| and its phase
    # below a tenth of the Nyquist frequency (the hold adds a delay of dt/2).
    dt = 1e-3
    G = TF((20.0,), (1.0, 20.0))
    u = np.random.default_rng(4).standard_normal((2 ** 16, 2))
    w, h = st.frequency_response_estimate(u, G.simulate(u, dt), dt, nperseg=4096)
    assert w[0] == pytest.approx(2 * np.pi / (4096 * dt))
    sel = (w > 1.0) & (w < 300.0)
    expected = G.freqresp(w[sel]) * np.exp(-0.5j * w[sel] * dt)
    np.testing.assert_allclose(np.abs(h[sel]), np.abs(expected), rtol=0.03)
    np.testing.assert_allclose(np.angle(h[sel]), np.angle(expected), atol=0.03)


@pytest.mark.slow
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


def test_keys_name_what_the_models_depend_on():
    settings = st.RegressionSettings()
    assert st.regression_key(settings, 50.0) == st.regression_key(st.RegressionSettings(), 50.0)
    assert st.regression_key(settings, 50.0) != st.regression_key(settings, 40.0)
    assert st.regression_key(settings, 50.0) != st.regression_key(
        dataclasses.replace(settings, forgetting=0.99), 50.0)
    key = st.plant_fingerprint(CONF)
    assert key == st.plant_fingerprint(CONF)
    stiffer = dataclasses.replace(CONF, controller=dataclasses.replace(
        CONF.controller, kp_pos=2 * CONF.controller.kp_pos))
    assert st.plant_fingerprint(stiffer) != key
    longer = dataclasses.replace(CONF, stability=dataclasses.replace(
        CONF.stability, chirp_duration=20.0))
    assert st.plant_fingerprint(longer) != key


@pytest.mark.parametrize("change,key", [
    (dict(band_low=0.0), "stability.band_low"),
    (dict(band_low=10.0, band_high=5.0), "stability.band_high"),
    (dict(axis="w"), "stability.axis"),
    (dict(amplitude_rot=0.0), "stability.amplitude_rot"),
    (dict(chirp_f0=5.0, chirp_f1=1.0), "stability.chirp_f1"),
    (dict(amplitude=-1.0), "stability.amplitude"),
])
def test_bad_stability_config_names_the_key(change, key):
    conf = dataclasses.replace(CONF, stability=dataclasses.replace(CONF.stability, **change))
    with pytest.raises(ConfigError) as err:
        validate(conf)
    assert err.value.key == key


# ------------------------------------------------------------ the disk cache
# An identification made up from known models (the simulation is the slow part,
# and what is tested here is where its result goes).
T_KNOWN = TF((36.0,), (1.0, 204.0, 5400.0, 19670.0))
C_KNOWN = st.pd_controller(500.0, 108.5)
Q_KNOWN = TF((12.3, 191.2, 3700.0), (1.0, 15.4, 164.6, 601.5))


def _known_plant(conf):
    return st.PlantIdentification(
        axis="z", closed_loop=st.Fit(T_KNOWN, 91.5, 88.9),
        plant=st.plant_from_closed_loop(T_KNOWN, C_KNOWN), controller=C_KNOWN,
        task_inertia=5.9, t=np.zeros(2), u=np.zeros((2, 3)), y=np.zeros((2, 3)),
        fingerprint=st.plant_fingerprint(conf))


def _never(*args, **kwargs):
    raise AssertionError("identified on the learning commands' path")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty user cache directory, and no identification kept in the process."""
    monkeypatch.setenv("CMPX_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(criterion, "_PLANTS", {})
    monkeypatch.setattr(criterion, "_REGRESSIONS", {})
    return tmp_path / "cache"


def _identify_as_known(monkeypatch):
    monkeypatch.setattr(criterion, "identify_plant", _known_plant)
    monkeypatch.setattr(criterion, "identify_regression",
                        lambda settings, bandwidth, seed: st.Fit(Q_KNOWN, 88.0, 91.0))


def _forget_the_process(monkeypatch):
    monkeypatch.setattr(criterion, "_PLANTS", {})
    monkeypatch.setattr(criterion, "_REGRESSIONS", {})
    monkeypatch.setattr(criterion, "identify_plant", _never)
    monkeypatch.setattr(criterion, "identify_regression", _never)


def test_the_check_round_trips_through_the_disk_cache(cache, monkeypatch):
    _identify_as_known(monkeypatch)
    first = st.check(CONF)
    assert first.source == "identified"
    files = sorted(p.name for p in (cache / "stability").iterdir())
    q_key = st.regression_key(st.RegressionSettings.from_conf(CONF), CONF.stability.bandwidth)
    assert files == [f"plant-{st.plant_fingerprint(CONF)}.json", f"regression-{q_key}.json"]
    entry = json.loads((cache / "stability" / files[0]).read_text())
    assert entry["kind"] == "plant" and entry["closed_loop"]["num"] == [36.0]
    assert (cache / "stability" / files[0]).stat().st_mode & 0o077 == 0

    _forget_the_process(monkeypatch)  # a later process: only the files are left
    again = st.cached_check(CONF)
    assert again is not None and again.source == "cache"
    expected = st.gamma(st.plant_from_closed_loop(T_KNOWN, C_KNOWN), C_KNOWN,
                        st.learning_gain(CONF.learner.alpha_t, CONF.learner.beta_t), Q_KNOWN,
                        (CONF.stability.band_low, CONF.stability.band_high))
    assert again.margin == first.margin == expected
    assert st.check(CONF).source == "cache"


def test_a_miss_logs_one_line_naming_the_command_and_never_identifies(cache, monkeypatch,
                                                                      caplog):
    _forget_the_process(monkeypatch)
    log = logging.getLogger("cmpx")
    with caplog.at_level(logging.DEBUG, logger="cmpx"):
        assert st.log_cached_check(CONF, log) is None
    assert [(r.levelno, r.getMessage()) for r in caplog.records] == [
        (logging.INFO, st.NOT_CACHED)]
    assert "`cmpx stability`" in st.NOT_CACHED
    with pytest.raises(AssertionError, match="identified"):  # what check() would do
        st.check(CONF)


def test_a_learning_command_reads_the_check_before_anything_else(cache, monkeypatch, caplog,
                                                                  tmp_path):
    from cmpx.commands import protocols
    from cmpx.learner import Setup

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    _forget_the_process(monkeypatch)
    monkeypatch.setattr(Setup, "from_conf", stop)  # what comes after the check
    with caplog.at_level(logging.INFO, logger="cmpx"), pytest.raises(Stop):
        protocols.learn(CONF, tmp_path / "run")
    assert [r.getMessage() for r in caplog.records] == [st.NOT_CACHED]

    _identify_as_known(monkeypatch)
    st.check(CONF)  # as `cmpx stability` leaves the cache
    _forget_the_process(monkeypatch)
    monkeypatch.setattr(Setup, "from_conf", stop)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="cmpx"), pytest.raises(Stop):
        protocols.learn(CONF, tmp_path / "run")
    (record,) = caplog.records
    assert record.getMessage().startswith("stability (eq 19): gamma = ")
    found = st.cached_check(CONF)
    assert (record.levelno == logging.WARNING) == (found.warning() is not None)


@pytest.mark.parametrize("content", [
    b"{not json",
    b"\xff\xfe",
    b"[1, 2, 3]",
    json.dumps({"kind": "plant", "key": "KEY", "closed_loop": {"num": "x"}}).encode(),
    b'{"kind": "plant", "key": "KEY", "closed_loop": {"num": [1.0], "den": [1.0, NaN]}, '
    b'"controller": {"num": [1.0, 2.0], "den": [1.0]}}',
    json.dumps({"kind": "regression", "key": "KEY", "q": T_KNOWN.to_dict()}).encode(),
])
def test_a_malformed_cache_file_is_a_miss_and_is_rewritten(cache, monkeypatch, content):
    key = st.plant_fingerprint(CONF)
    path = cache / "stability" / f"plant-{key}.json"
    path.parent.mkdir(parents=True, mode=0o700)
    path.write_bytes(content.replace(b"KEY", key.encode()))
    path.chmod(0o600)
    _forget_the_process(monkeypatch)
    assert st.cached_plant(CONF) is None
    _identify_as_known(monkeypatch)
    assert st.plant_for(CONF)[2] == "identified"  # as `cmpx stability` does
    _forget_the_process(monkeypatch)
    P, C = st.cached_plant(CONF)
    assert C == C_KNOWN and P == st.plant_from_closed_loop(T_KNOWN, C_KNOWN)


def test_a_cache_others_can_write_is_not_read(cache, monkeypatch, caplog):
    _identify_as_known(monkeypatch)
    st.check(CONF)
    _forget_the_process(monkeypatch)
    (cache / "stability").chmod(0o777)
    with caplog.at_level(logging.WARNING, logger="cmpx"):
        assert st.cached_check(CONF) is None
    assert "writable by group and others" in caplog.text
    assert store.load_regression("0" * 16) is None


# -------------------------------------------------------------- the command
REDUCED = ["stability.chirp_duration=2.0", "stability.chirp_f0=0.5", "task.t_approach=1.0",
           "task.t_insert=0.8", "task.t_hold=0.2", "nthread=1"]


@pytest.mark.slow
def test_stability_command_writes_fig1_and_caches_the_check_for_learn(tmp_path, monkeypatch):
    from conftest import run_cmpx, run_cmpx_here

    env = {"CMPX_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "run"
    # `cmpx stability` identifies whatever this process holds in memory, so it
    # runs here; the learn below is a later process, which only the files reach.
    monkeypatch.setenv("CMPX_CACHE_DIR", env["CMPX_CACHE_DIR"])
    done = run_cmpx_here("stability", *REDUCED, f"hydra.run.dir={out}", cwd=tmp_path)
    monkeypatch.delenv("CMPX_CACHE_DIR")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out / "stability.csv")
    assert list(table.columns) == ["omega", "ratio_paper_eq20", "ratio_ours_capped",
                                   "ratio_ours_uncapped", "ratio_ours_paper_settings",
                                   "ratio_configured"]
    # The defaults select the paper's law with our capped Q: the configured ratio is that one.
    np.testing.assert_array_equal(table["ratio_configured"], table["ratio_ours_capped"])
    assert (np.diff(table["omega"]) > 0).all() and table["omega"].iloc[0] == pytest.approx(0.1)
    assert np.isfinite(table.to_numpy()).all() and (table.iloc[:, 1:] > 0).all().all()
    image = mpimg.imread(out / "fig1.png")
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500
    for name in ("q_bode.png", "plant.png", "q_bode.csv"):
        assert (out / name).stat().st_size > 0
    assert "gamma = " in done.stdout and "paper, eq 20" in done.stdout
    record = json.loads((out / "identification.json").read_text())
    assert record["gamma_configured"]["gamma"] == record["gamma"]["ours_capped"]["gamma"]
    assert record["gamma_configured"]["q_filter_cutoff"] is None
    (fingerprint,) = record["cache"]["plant"]
    (key,) = record["cache"]["regression"]
    cached = tmp_path / "cache" / "stability"
    assert json.loads((cached / f"plant-{fingerprint}.json").read_text())["closed_loop"][
        "num"] == record["plant"]["closed_loop"]["num"]
    assert json.loads((cached / f"regression-{key}.json").read_text())["q"]["den"] == \
        record["q"]["ours_capped"]["den"]
    assert len(list(cached.glob("regression-*.json"))) == 3  # every Q it identified

    # A learn with the same settings reads gamma of the capped Q from there.
    learn = tmp_path / "learn"
    done = run_cmpx("learn", *REDUCED, "task.only=[0]", "learner.max_epochs=1", "engine=numpy",
                    "log.mcap=false", f"hydra.run.dir={learn}", cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    gamma = record["gamma"]["ours_capped"]["gamma"]
    assert f"stability (eq 19): gamma = {gamma:.3f}" in (learn / "learn.log").read_text()
    assert math.isfinite(gamma)


def test_the_check_is_of_the_configured_law_and_the_robust_one_does_not_warn(cache, monkeypatch,
                                                                            caplog):
    robust = default_conf(["learner=robust"])
    _identify_as_known(monkeypatch)
    st.check(CONF)  # as `cmpx stability` leaves the cache; P and Q serve both laws
    _forget_the_process(monkeypatch)
    paper, filtered = st.cached_check(CONF), st.cached_check(robust)
    assert paper.margin.gamma > 1 > filtered.margin.gamma
    P, C = st.plant_from_closed_loop(T_KNOWN, C_KNOWN), C_KNOWN
    K = st.learning_gain(robust.learner.alpha_t, robust.learner.beta_t)
    assert filtered.margin == st.gamma(P, C, K, Q_KNOWN, (0.1, 50.0),
                                       filter_gain=st.filter_gain(robust))
    log = logging.getLogger("cmpx")
    with caplog.at_level(logging.INFO, logger="cmpx"):
        st.log_cached_check(robust, log)
        st.log_cached_check(CONF, log)
    (met, warned) = caplog.records
    assert met.levelno == logging.INFO and "Q-filtered, cutoff 14.6 rad/s" in met.getMessage()
    assert met.getMessage().endswith("the criterion is met")
    assert warned.levelno == logging.WARNING
    assert warned.getMessage().startswith("stability (eq 19): gamma = ")


def test_a_rotation_axis_checks_the_orientation_channel(cache, monkeypatch, caplog):
    # stability.axis=rz: K = alpha_r + beta_r s, named so in the check's line
    conf = default_conf(["learner=robust", "stability.axis=rz"])
    assert st.channel_gains(conf) == (1.2, 1.2, ("alpha_r", "beta_r"))
    assert st.channel_gains(default_conf(["learner=robust"]))[2] == ("alpha_t", "beta_t")
    assert st.plant_fingerprint(conf) != st.plant_fingerprint(default_conf(["learner=robust"]))
    _identify_as_known(monkeypatch)
    found = st.check(conf)
    P = st.plant_from_closed_loop(T_KNOWN, C_KNOWN)
    assert found.margin == st.gamma(P, C_KNOWN, st.learning_gain(1.2, 1.2), Q_KNOWN, (0.1, 50.0),
                                    filter_gain=st.filter_gain(conf))
    assert found.margin != st.check(default_conf(["learner=robust"])).margin
    with caplog.at_level(logging.INFO, logger="cmpx"):
        st.log_cached_check(conf, logging.getLogger("cmpx"))
    (line,) = caplog.records
    assert "rotation rz" in line.getMessage() and "alpha_r = 1.2, beta_r = 1.2" in line.getMessage()
