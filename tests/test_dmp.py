"""DMP of eqs 2-4 fitted by eqs 7-10 or batch least squares (cmpx.primitives.dmp)."""

import numpy as np
import pytest

from cmpx.primitives import DMP, PhaseKernels

DT = 1e-3
DURATION = 2.0
Y0 = np.array([0.42, 0.0, 0.42])
DISPLACEMENT = np.array([0.2, 0.2, -0.1])  # |.| = 0.3 m
AMPLITUDE = float(np.linalg.norm(DISPLACEMENT))


def minimum_jerk(t, y0, goal):
    x = (t / t[-1])[:, None]
    return y0 + (goal - y0) * (10 * x**3 - 15 * x**4 + 6 * x**5)


@pytest.fixture(scope="module")
def demo():
    t = np.arange(int(round(DURATION / DT)) + 1) * DT
    return t, minimum_jerk(t, Y0, Y0 + DISPLACEMENT)


def rms(e):
    return float(np.sqrt((e**2).sum(-1).mean()))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"method": "lwr"},
        pytest.param({"method": "lstsq"}, marks=pytest.mark.slow),
        # eqs 8-10; lambda per sample, 0.999 = ~1 s memory at 1 kHz (see the next test for 0.99)
        {"method": "recursive", "forgetting": 0.999},
        pytest.param({"method": "recursive", "forgetting": 0.999, "n_passes": 3},
                     marks=pytest.mark.slow),
    ],
)
def test_reproduces_minimum_jerk(demo, kwargs):
    t, y = demo
    dmp = DMP(**kwargs).fit(t, y)
    assert dmp.weights_.shape == (3, 25)
    assert dmp.duration_ == pytest.approx(DURATION)
    tt, p, pd, pdd = dmp.rollout(DT)
    assert tt.shape == (2001,) and p.shape == pd.shape == pdd.shape == (2001, 3)
    assert rms(p - y) < 0.01 * AMPLITUDE
    assert np.linalg.norm(p[-1] - y[-1]) < 1e-3
    # and it settles on the goal after the movement
    _, p_long, _, _ = dmp.rollout(DT, duration=2 * DURATION)
    assert np.linalg.norm(p_long[-1] - y[-1]) < 1e-4


def test_recursive_paper_forgetting_lags(demo):
    """lambda = 0.99 at 1 kHz: usable, but the forgetting lags the fit (measured 1.4 %)."""
    t, y = demo
    p = DMP(method="recursive", forgetting=0.99).fit(t, y).rollout(DT)[1]
    err = rms(p - y) / AMPLITUDE
    assert 0.01 < err < 0.025
    assert np.linalg.norm(p[-1] - y[-1]) < 1e-3


@pytest.mark.parametrize("forgetting, n_passes", [(1.0, 1), (1.0, 2), (0.99, 1), (0.995, 2)])
def test_recursive_fit_is_exact_solution_of_eqs_8_to_10(demo, forgetting, n_passes):
    """RLS, P0 = 1, w0 = 0: exponentially weighted mean of f_t/s, prior weight lambda^T."""
    t, y = demo
    t, y = t[::10], y[::10]  # keep the loop short
    dmp = DMP(method="recursive", forgetting=forgetting, n_passes=n_passes).fit(t, y)
    f_t, s = dmp.forcing_target(t, y)
    x = np.tile(f_t / s[:, None], (n_passes, 1))  # (T * passes, D)
    psi = np.tile(dmp.kernels.kernels(s), (n_passes, 1))  # (T * passes, N)
    n = x.shape[0]
    decay = forgetting ** np.arange(n - 1, -1, -1)
    w = (decay[:, None] * psi).T @ x / (forgetting**n + (decay[:, None] * psi).sum(0))[:, None]
    np.testing.assert_allclose(dmp.weights_, w.T, rtol=1e-9, atol=1e-9 * np.abs(w).max())


def test_forcing_target_sign_matches_rollout():
    """Eq 7 evaluated on a DMP's own rollout returns the eq 4 forcing term it was driven by."""
    rng = np.random.default_rng(1)
    dmp = DMP(method="lstsq")
    t = np.linspace(0, 1.5, 1501)
    dmp.fit(t, minimum_jerk(t, np.zeros(2), np.ones(2)))
    dmp.weights_ = rng.normal(0.0, 50.0, dmp.weights_.shape)
    tt, p, pd, pdd = dmp.rollout(1e-3)
    f_t, s = dmp.forcing_target(tt, p, pd, pdd)
    # fit() sets the goal to the last sample, rollout ran with the demo goal: align them
    f_t += dmp.alpha_z * dmp.beta_z * (p[-1] - dmp.goal_)
    np.testing.assert_allclose(f_t, dmp.forcing_term(s), atol=1e-9 * np.abs(f_t).max())
    np.testing.assert_allclose(s, dmp.kernels.phase(tt, 1.5), rtol=1e-12)


def test_step_loop_equals_rollout(demo):
    t, y = demo
    dmp = DMP().fit(t, y)
    _, p, pd, pdd = dmp.rollout(DT)
    state = dmp.start()
    for k in range(p.shape[0]):
        d = dmp.step(state, DT)
        np.testing.assert_array_equal(d.p, p[k])
        np.testing.assert_array_equal(d.pd, pd[k])
        np.testing.assert_array_equal(d.pdd, pdd[k])
    assert state.t == pytest.approx(DURATION + DT)


def test_new_goal_moves_end_point_and_keeps_shape(demo):
    t, y = demo
    dmp = DMP().fit(t, y)
    tt, p, _, _ = dmp.rollout(DT)
    dg = np.array([0.05, -0.03, 0.04])
    _, p_new, _, _ = dmp.rollout(DT, goal=y[-1] + dg)
    assert np.linalg.norm(p_new[-1] - (y[-1] + dg)) < 1e-3
    # Eq 2 is linear in (y, g) and f(s) does not depend on g, so the new run is the
    # old one plus the critically damped step response towards the goal shift.
    omega = np.sqrt(dmp.alpha_z * dmp.beta_z) / DURATION
    step_response = 1.0 - (1.0 + omega * tt) * np.exp(-omega * tt)
    deviation = p_new - p - dg * step_response[:, None]
    assert np.abs(deviation).max() < 0.005 * np.linalg.norm(dg)
    # Shape kept: once the step response has settled the path is the old one shifted by dg.
    late = tt > 0.5 * DURATION
    np.testing.assert_allclose(p_new[late] - p[late], np.broadcast_to(dg, p[late].shape), atol=1e-4)
    # The default goal reproduces the original exactly.
    np.testing.assert_array_equal(dmp.rollout(DT, goal=dmp.goal_)[1], p)


def test_temporal_scaling_same_path_half_speed(demo):
    t, y = demo
    dmp = DMP().fit(t, y)
    _, p, pd, pdd = dmp.rollout(DT)
    tt2, p2, pd2, pdd2 = dmp.rollout(DT, v=2 * DURATION)
    assert tt2[-1] == pytest.approx(2 * DURATION)
    assert p2.shape == (4001, 3)
    np.testing.assert_allclose(p2[::2], p, atol=1e-4 * AMPLITUDE)
    np.testing.assert_allclose(2 * pd2[::2], pd, atol=2e-3 * np.abs(pd).max())
    np.testing.assert_allclose(4 * pdd2[::2], pdd, atol=1e-2 * np.abs(pdd).max())
    assert np.abs(pd2).max() == pytest.approx(0.5 * np.abs(pd).max(), rel=1e-2)


@pytest.mark.parametrize("method", ["lwr", "lstsq", "recursive"])
def test_batched_equals_individual(method):
    t = np.arange(501) * 2e-3
    rng = np.random.default_rng(2)
    goals = Y0 + rng.uniform(-0.3, 0.3, (4, 3))
    y = np.stack([minimum_jerk(t, Y0, g) for g in goals])  # (B, T, D)
    y[1] += 0.02 * np.sin(3 * t)[:, None]  # one demo with a different shape
    batched = DMP(method=method).fit(t, y)
    assert batched.weights_.shape == (4, 3, 25)
    _, p_b, pd_b, _ = batched.rollout(2e-3)
    assert p_b.shape == (4, 501, 3)
    for b in range(4):
        single = DMP(method=method).fit(t, y[b])
        np.testing.assert_allclose(batched.weights_[b], single.weights_, rtol=1e-10, atol=1e-10)
        _, p_s, pd_s, _ = single.rollout(2e-3)
        np.testing.assert_allclose(p_b[b], p_s, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(pd_b[b], pd_s, rtol=1e-10, atol=1e-12)


def test_one_dmp_many_goals(demo):
    t, y = demo
    dmp = DMP().fit(t, y)
    goals = y[-1] + np.random.default_rng(3).uniform(-0.05, 0.05, (13, 3))
    state = dmp.start(goal=goals)
    assert state.y.shape == (13, 3) and state.s.shape == (13,)
    _, p, _, _ = dmp.rollout(DT, goal=goals)
    assert p.shape == (13, 2001, 3)
    np.testing.assert_allclose(p[:, -1], goals, atol=1e-3)


def test_shared_kernels_object(demo):
    t, y = demo
    kernels = PhaseKernels(n_kernels=30)
    dmp = DMP(kernels=kernels).fit(t, y)
    assert dmp.kernels is kernels and dmp.weights_.shape == (3, 30)


def test_default_constants():
    dmp = DMP()
    assert (dmp.alpha_z, dmp.beta_z) == (48.0, 12.0)
    assert (dmp.kernels.alpha_s, dmp.kernels.n_kernels) == (2.0, 25)
    assert dmp.forgetting == 0.99


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"alpha_z": 0.0}, "alpha_z"),
        ({"beta_z": -1.0}, "beta_z"),
        ({"method": "gd"}, "method"),
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.5}, "forgetting"),
        ({"n_passes": 0}, "n_passes"),
        ({"n_kernels": 1}, "n_kernels"),
        ({"alpha_s": 0.0}, "alpha_s"),
        ({"width": -1.0}, "width"),
    ],
)
def test_invalid_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DMP(**kwargs)


def test_invalid_calls(demo):
    t, y = demo
    with pytest.raises(RuntimeError, match="fit"):
        DMP().rollout(DT)
    with pytest.raises(ValueError, match="t must"):
        DMP().fit(t[::-1], y)
    with pytest.raises(ValueError, match="y must"):
        DMP().fit(t, y[:-1])
    dmp = DMP().fit(t, y)
    with pytest.raises(ValueError, match="dt"):
        dmp.rollout(0.0)
    with pytest.raises(ValueError, match="v must"):
        dmp.rollout(DT, v=-1.0)
