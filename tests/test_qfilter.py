"""The robust law: the Q-filter (cmpx.qfilter), its ratio and design (cmpx.stability),
its config keys and its long-run behaviour."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy import signal

from cmpx import stability as st
from cmpx.config import ConfigError, default_conf
from cmpx.primitives import PhaseKernels
from cmpx.qfilter import QFilter, magnitude, nyquist, zero_phase_lowpass

ROOT = Path(__file__).resolve().parents[1]
TF = st.TransferFunction
DT = 0.001
T_GRID = np.arange(4001) * DT  # a 4 s epoch at 1 kHz


def _gain_and_phase(x, y, omega, t, keep):
    """y's amplitude ratio and phase shift [rad] against x at omega, by least squares
    on the samples ``keep``."""
    A = np.c_[np.sin(omega * t), np.cos(omega * t)][keep]
    (a, b), (c, d) = (np.linalg.lstsq(A, v[keep], rcond=None)[0] for v in (x, y))
    ratio = complex(c, d) / complex(a, b)
    return abs(ratio), np.angle(ratio)


@pytest.mark.parametrize("omega", [1.5, 4.0])
def test_a_sinusoid_below_the_cutoff_passes_unchanged_without_phase(omega):
    cutoff = 14.6
    x = 0.7 * np.sin(omega * T_GRID + 0.4)
    y = zero_phase_lowpass(x, cutoff, 2, DT)
    inner = (T_GRID > 0.5) & (T_GRID < 3.5)  # away from the ends' extension
    gain, phase = _gain_and_phase(x, y, omega, T_GRID, inner)
    assert abs(gain - 1.0) < 0.01
    assert gain == pytest.approx(magnitude(omega, cutoff, 2, DT), abs=2e-3)
    assert abs(phase) < 1e-3  # zero phase: a 1 ms shift alone would be 1.5e-3 rad at 1.5 rad/s
    np.testing.assert_allclose(y[inner], x[inner], atol=0.01 * 0.7)


def test_a_sinusoid_above_the_cutoff_is_attenuated_as_the_squared_butterworth():
    cutoff, omega = 14.6, 40.0
    x = np.sin(omega * T_GRID)
    y = zero_phase_lowpass(x, cutoff, 2, DT)
    inner = (T_GRID > 0.5) & (T_GRID < 3.5)
    gain, _ = _gain_and_phase(x, y, omega, T_GRID, inner)
    expected = 1.0 / (1.0 + (omega / cutoff) ** 4)  # the analogue |H|^2, 0.0176
    assert gain == pytest.approx(expected, rel=0.02) and gain < 0.02


def test_magnitude_is_scipys_butterworth_squared():
    w = np.array([0.5, 5.0, 14.6, 50.0, 1000.0])
    sos = signal.butter(3, 14.6 / nyquist(DT), output="sos")
    _, h = signal.sosfreqz(sos, worN=w * DT)
    np.testing.assert_allclose(magnitude(w, 14.6, 3, DT), np.abs(h) ** 2, rtol=1e-9)
    assert magnitude(14.6, 14.6, 3, DT) == pytest.approx(0.5)


def test_the_filter_on_a_tp_is_the_filter_on_its_torque_refitted():
    # 25 kernels over 4 s are 0.167 s apart (evenly in time): they carry up to
    # ~19 rad/s, so a 12 rad/s part (where eq 18's ratio peaks) can be in a TP.
    kernels = PhaseKernels(n_kernels=25, alpha_s=2.0)
    s = np.exp(-2.0 * T_GRID / 4.0)
    features = kernels.normalized(s)
    qf = QFilter(cutoff=14.6, order=2, dt=DT, features=features)
    from cmpx.primitives.regression import global_least_squares

    slow = np.sin(1.6 * T_GRID + 0.3)
    fast = 0.5 * np.sin(12.0 * T_GRID)
    w = global_least_squares(features, np.stack([slow + fast, slow], axis=1))[None]
    before, after = qf.torque(w)[0], qf.torque(qf.apply(w))[0]
    inner = (T_GRID > 0.5) & (T_GRID < 3.5)
    g_fast, p_fast = _gain_and_phase(before[:, 0] - before[:, 1], after[:, 0] - after[:, 1],
                                     12.0, T_GRID, inner)
    assert g_fast == pytest.approx(magnitude(12.0, 14.6, 2, DT), rel=0.03)  # 0.687
    assert abs(p_fast) < 0.02
    g_slow, p_slow = _gain_and_phase(before[:, 1], after[:, 1], 1.6, T_GRID, inner)
    assert abs(g_slow - 1) < 0.01 and abs(p_slow) < 1e-3
    change = np.abs(after[:, 1] - before[:, 1])
    assert change[inner].max() < 0.005 and change.max() < 0.02  # the ends: the extension


def test_ratio_configured_of_a_first_order_case_by_hand():
    # P = 1/(s + 1), C = 0, K = 1, Q = 1: eq 18 is (s + 1)/(s + 2); a first-order
    # filter at 2 rad/s multiplies it by 1/(1 + (tan(w dt/2)/tan(dt))^2).
    P, C, K, Q = TF((1.0,), (1.0, 1.0)), TF((0.0,), (1.0,)), TF((1.0,), (1.0,)), TF((1.0,),
                                                                                  (1.0,))
    F = lambda w: magnitude(w, 2.0, 1, DT)  # noqa: E731
    w = np.array([1.0, 2.0, 4.0])
    by_hand = [math.sqrt(2 / 5) / (1 + (math.tan(x * DT / 2) / math.tan(DT)) ** 2) for x in w[:1]]
    by_hand += [math.sqrt(5 / 8) * 0.5]  # at the cutoff F = 1/2 exactly
    by_hand += [math.sqrt(17 / 20) / (1 + (math.tan(2 * DT) / math.tan(DT)) ** 2)]
    got = st.configured_ratio(w, P, C, K, Q, F)
    np.testing.assert_allclose(np.abs(got), by_hand, rtol=1e-12)
    np.testing.assert_array_equal(st.configured_ratio(w, P, C, K, Q),
                                  st.convergence_ratio(w, P, C, K, Q))
    # gamma over 0.1-10 rad/s: |(jw+1)/(jw+2)| / (1 + w^2/4) peaks where
    # d/dw of its log is 0, i.e. near w = 0.58; checked against a dense grid.
    m = st.gamma(P, C, K, Q, (0.1, 10.0), filter_gain=F)
    dense = np.linspace(0.1, 10.0, 200001)
    r = np.sqrt((dense**2 + 1) / (dense**2 + 4)) / (1 + (np.tan(dense * DT / 2)
                                                          / math.tan(DT)) ** 2)
    assert m.gamma == pytest.approx(r.max(), rel=1e-6)
    assert m.omega_peak == pytest.approx(dense[np.argmax(r)], abs=1e-3)


def test_the_design_puts_the_configured_ratio_at_its_target():
    # The lightly damped Q of test_stability: eq 18's ratio > 1 near 10 rad/s.
    P, C, K = TF((1.0,), (1.0, 1.0)), TF((1.0,), (1.0,)), TF((1.0,), (1.0,))
    Q = TF((100.0,), (1.0, 2.0, 100.0))
    band = (0.1, 100.0)
    assert st.gamma(P, C, K, Q, band).gamma > 1.5
    d = st.design_cutoff(P, C, K, Q, band, order=2, dt=DT, target=0.9)
    F = lambda w: magnitude(w, d.cutoff, 2, DT)  # noqa: E731
    assert st.gamma(P, C, K, Q, band, filter_gain=F).gamma == pytest.approx(0.9, abs=1e-3)
    F_higher = lambda w: magnitude(w, 1.05 * d.cutoff, 2, DT)  # noqa: E731
    assert st.gamma(P, C, K, Q, band, filter_gain=F_higher).gamma > 0.9
    # Eq 18's ratio (jw + 1)/(jw + 2) of the first-order case stays below 0.99 up
    # to 10 rad/s: no filter is needed there.
    first_order = (TF((1.0,), (1.0, 1.0)), TF((0.0,), (1.0,)), K, TF((1.0,), (1.0,)))
    assert math.isinf(st.design_cutoff(*first_order, (0.1, 10.0), 2, DT, 0.99).cutoff)


def test_the_robust_configs_cutoff_is_the_committed_design():
    conf = default_conf(["learner=robust"])
    record = json.loads((ROOT / "results/robust/stability/identification.json").read_text())
    design = record["q_filter_design"]
    assert design["order"] == conf.learner.q_filter_order
    # Rounded down to 0.1 rad/s (configs/learner/robust.yaml).
    assert conf.learner.q_filter_cutoff == math.floor(10 * design["cutoff"]) / 10
    configured = record["gamma_configured"]
    assert configured["q_filter_cutoff"] == conf.learner.q_filter_cutoff
    assert configured["gamma"] < 1 and configured["gamma_measured_T"] < 1
    # The same number from the committed models, recomputed here.
    P, C = (TF.from_dict(record["plant"][k]) for k in ("plant", "controller"))
    Q = TF.from_dict(record["q"]["ours_capped"])
    K = st.learning_gain(conf.learner.alpha_t, conf.learner.beta_t)
    m = st.gamma(P, C, K, Q, tuple(record["band"]), filter_gain=st.filter_gain(conf))
    assert m.gamma == pytest.approx(configured["gamma"], rel=1e-9)


def test_the_default_law_has_no_filter_and_the_robust_one_differs_only_by_it():
    # ... and by the orientation channel of its feedback error
    default, robust = (yaml.safe_load((ROOT / f"configs/learner/{n}.yaml").read_text())
                       for n in ("default", "robust"))
    assert default["q_filter_cutoff"] is None
    assert default["alpha_r"] == default["beta_r"] == 0.0
    assert set(robust) - {"defaults"} == {"q_filter_cutoff", "q_filter_order", "alpha_r",
                                          "beta_r"}
    assert st.filter_gain(default_conf()) is None and st.law_name(default_conf()) == ""
    assert "Q-filtered" in st.law_name(default_conf(["learner=robust"]))


@pytest.mark.parametrize("override, key", [
    ("learner.q_filter_cutoff=0", "learner.q_filter_cutoff"),
    ("learner.q_filter_cutoff=-3", "learner.q_filter_cutoff"),
    ("learner.q_filter_cutoff=3141.6", "learner.q_filter_cutoff"),  # pi/dt = 3141.59
    ("learner.q_filter_order=0", "learner.q_filter_order"),
])
def test_a_bad_filter_value_is_named(override, key):
    with pytest.raises(ConfigError) as err:
        default_conf(["learner=robust", override])
    assert err.value.key == key


def test_a_bad_filter_value_exits_2_with_one_line_before_any_output(cmpx):
    # One run of the command line (each costs an interpreter); the other bad values
    # go through the same validate() above.
    done = cmpx("learn", "learner=robust", "learner.q_filter_cutoff=1e4", "hydra.run.dir=out")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "learner.q_filter_cutoff" in lines[0]
    assert not (cmpx.cwd / "out").exists()


@pytest.mark.slow
def test_a_reduced_long_run_stays_below_e_c_once_converged():
    # 3 holes, a 2 s movement, learning on past e_c. At e_c = 5 (a mean error of
    # 2.5 mm) the default law climbs back above it within 30 epochs at hole 0.
    from cmpx.learner import Setup, learn_holes

    conf = default_conf(["experiment=quick", "learner=robust", "learner.stop_at_e_c=false",
                         "learner.max_epochs=14", "learner.e_c=5", "nthread=1"])
    setup = Setup.from_conf(conf)
    holes = list(conf.task.only)
    zero = np.zeros((len(holes), conf.learner.n_kernels, setup.model.nu))
    results = learn_holes(setup, holes, zero, "zero")
    for r in results:
        curve = np.array(r.e_p)
        assert len(curve) == 14 and r.converged and not r.failed
        after = curve[r.epochs - 1:]
        assert (after <= conf.learner.e_c).all(), (r.hole, curve.round(2))
        assert curve[-1] <= 1.1 * curve.min() + 1.0  # no growth at the end


def test_the_committed_robust_readme_and_checks_are_what_the_library_writes():
    from cmpx.analysis import robust
    from cmpx.analysis.robust_readme import readme

    out = ROOT / "results" / "robust"
    for law in robust.LAWS:
        long = pd.read_csv(out / f"long_run_{law}.csv")
        committed = pd.read_csv(out / "long_run_checks.csv")
        pd.testing.assert_frame_equal(
            robust.checks(long, law).reset_index(drop=True),
            committed[committed.law == law].reset_index(drop=True), rtol=1e-5)
    paper = ROOT / "results" / "stability" / "cmpx_stability" / "identification.json"
    assert (out / "README.md").read_text() == readme(out, paper)
