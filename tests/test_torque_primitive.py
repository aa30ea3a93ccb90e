"""Torque primitive (eq 12), its learning (eqs 13-15) and the shared recursive regression."""

import numpy as np
import pytest

from cmpx.primitives import (
    PhaseKernels,
    TorquePrimitive,
    covariance_update,
    feedback_error,
    recursive_update,
)

DT = 1e-3
V = 2.0


def eq14_as_printed(P, psi, lam):
    return (P - P**2 / (lam / psi + P)) / lam


# ------------------------------------------------------------ recursive_update
def test_recursive_update_hand_computed():
    w = np.zeros((1, 1))
    P = np.ones((1, 1))
    recursive_update(w, P, np.array([0.5]), 2.0, 0.9)
    # P = 1 / (0.9 + 0.5) = 5/7; w = 0.5 * 5/7 * 2 = 5/7
    assert P[0, 0] == pytest.approx(5 / 7, rel=1e-14)
    assert w[0, 0] == pytest.approx(5 / 7, rel=1e-14)
    recursive_update(w, P, np.array([1.0]), 1.0, 0.9)
    # P = (5/7) / (0.9 + 5/7) = 50/113; w = 5/7 + 50/113 (the new P weighs the error, eq 8/13)
    assert P[0, 0] == pytest.approx(50 / 113, rel=1e-14)
    assert w[0, 0] == pytest.approx(5 / 7 + 50 / 113, rel=1e-14)


def test_covariance_update_equals_eq14_as_printed():
    rng = np.random.default_rng(0)
    P = rng.uniform(0.01, 100.0, (4, 6, 3))
    psi = rng.uniform(1e-3, 1.0, (4, 6))
    for lam in (0.9, 0.995, 1.0):
        np.testing.assert_allclose(covariance_update(P, psi, lam),
                                   eq14_as_printed(P, psi[..., None], lam), rtol=1e-10)


def test_psi_to_zero_limit_is_finite():
    lam = 0.995
    w = np.full((3, 2), 0.7)
    P = np.array([[1.0, 2.0], [1e3, 1e-3], [5.0, 5.0]])
    psi = np.array([0.0, 1e-300, 1e-12])
    w0, P0 = w.copy(), P.copy()
    # the printed lambda / psi divides by zero here; the implemented form must not
    with np.errstate(all="raise"):
        recursive_update(w, P, psi, 10.0, lam)
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(w))
    np.testing.assert_array_equal(P[0], P0[0] / lam)  # limit psi -> 0: P / lambda
    np.testing.assert_array_equal(w[0], w0[0])  # ... and the weight does not move
    np.testing.assert_allclose(P[1:], P0[1:] / lam, rtol=1e-8)
    np.testing.assert_allclose(w, w0, atol=1e-9)


def test_recursive_update_vectorised_equals_scalar_loop():
    rng = np.random.default_rng(1)
    B, N, M = 3, 5, 4
    w = rng.normal(size=(B, N, M))
    P = rng.uniform(0.1, 2.0, (B, N, M))
    psi = rng.uniform(0.0, 1.0, (B, N))
    err = rng.normal(size=(B, 1, M))  # TP: one error per DOF, for all kernels
    w_loop, P_loop = w.copy(), P.copy()
    for b in range(B):
        for i in range(N):
            for j in range(M):
                P_loop[b, i, j] = eq14_as_printed(P[b, i, j], psi[b, i], 0.98)
                w_loop[b, i, j] = w[b, i, j] + psi[b, i] * P_loop[b, i, j] * err[b, 0, j]
    w_out, P_out = recursive_update(w, P, psi, err, 0.98)
    assert w_out is w and P_out is P  # in place
    np.testing.assert_allclose(P, P_loop, rtol=1e-12)
    np.testing.assert_allclose(w, w_loop, rtol=1e-12)


# ------------------------------------------------------------------- predict
def movement_phase(kernels):
    t = np.arange(int(round(V / DT)) + 1) * DT
    return t, kernels.phase(t, V)


def smooth_profiles(t, B, M, seed=0):
    """Known torque profiles tau*(t), (B, T, M) [Nm]: offsets plus up to 1.5 sine periods."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(1.0, 5.0, (B, 1, M))
    freq = rng.uniform(0.5, 1.5, (B, 1, M))
    phase = rng.uniform(0.0, 2 * np.pi, (B, 1, M))
    offset = rng.uniform(-3.0, 3.0, (B, 1, M))
    return offset + amp * np.sin(2 * np.pi * freq * t[None, :, None] / V + phase)


def test_initial_state_and_shapes():
    tp = TorquePrimitive(batch_size=4)
    assert tp.weights.shape == tp.covariance.shape == (4, 25, 7)
    assert np.all(tp.weights == 0) and np.all(tp.covariance == 1)
    assert tp.forgetting == 0.995 and tp.s_eps == pytest.approx(np.exp(-2.0))
    assert tp.predict(np.full(4, 0.5)).shape == (4, 7)
    assert tp.predict(0.5).shape == (4, 7)


def test_predict_is_eq12():
    rng = np.random.default_rng(2)
    tp = TorquePrimitive(n_kernels=6, n_joints=2, batch_size=3)
    tp.weights = rng.normal(size=(3, 6, 2))
    s = np.array([0.95, 0.5, 0.2])
    k = tp.kernels
    for b in range(3):
        psi = np.exp(-k.widths * (s[b] - k.centers) ** 2)
        np.testing.assert_allclose(tp.predict(s)[b], psi @ tp.weights[b] / psi.sum(), rtol=1e-12)


def test_hold_below_s_eps():
    rng = np.random.default_rng(3)
    tp = TorquePrimitive(batch_size=2)
    tp.weights = rng.normal(size=tp.weights.shape)
    s_eps = tp.s_eps
    at_end = tp.predict(np.full(2, s_eps))
    for s in (s_eps * 0.999, 0.05, 1e-9, 0.0):
        np.testing.assert_array_equal(tp.predict(np.full(2, s)), at_end)
    # Updates in the hold change nothing (neither w nor P), so the hold keeps tau_f(s_eps).
    w0, P0 = tp.weights.copy(), tp.covariance.copy()
    for s in (s_eps * 0.999, 0.05):
        tp.update(np.full(2, s), rng.normal(size=(2, 7)))
    np.testing.assert_array_equal(tp.weights, w0)
    np.testing.assert_array_equal(tp.covariance, P0)
    np.testing.assert_array_equal(tp.predict(np.full(2, 0.01)), at_end)
    # Mixed batch: only the simulation still moving (s >= s_eps) is updated.
    tp.update(np.array([0.5, 0.05]), np.ones((2, 7)))
    assert not np.array_equal(tp.weights[0], w0[0])
    np.testing.assert_array_equal(tp.weights[1], w0[1])
    np.testing.assert_array_equal(tp.covariance[1], P0[1])


def test_custom_s_eps_hold():
    tp = TorquePrimitive(n_joints=1, s_eps=0.4)
    tp.weights = np.linspace(0, 1, 25)[None, :, None]
    np.testing.assert_array_equal(tp.predict(0.2), tp.predict(0.4))
    assert not np.array_equal(tp.predict(0.41), tp.predict(0.4))


def test_update_is_eqs_13_14():
    rng = np.random.default_rng(4)
    tp = TorquePrimitive(n_kernels=8, n_joints=3, batch_size=2)
    tp.weights = rng.normal(size=(2, 8, 3))
    tp.covariance = rng.uniform(0.2, 3.0, (2, 8, 3))
    w0, P0 = tp.weights.copy(), tp.covariance.copy()
    s = np.array([0.8, 0.3])
    eps = rng.normal(size=(2, 3))
    tp.update(s, eps)
    psi = tp.kernels.kernels(s)[..., None]
    P1 = eq14_as_printed(P0, psi, 0.995)
    np.testing.assert_allclose(tp.covariance, P1, rtol=1e-12)
    # eq 13 as printed: the same epsilon_j for every kernel of joint j, no residual
    np.testing.assert_allclose(tp.weights, w0 + psi * P1 * eps[:, None, :], rtol=1e-12)


# ------------------------------------------------------------------ learning
def present(tp, s, tau, gain):
    """One presentation (epoch), perfect plant: epsilon = gain (tau* - tau_f); RMS (B, M)."""
    tp.reset_covariance()
    sq = np.zeros((tau.shape[0], tau.shape[2]))
    for j, s_j in enumerate(s):
        tau_f = tp.predict(s_j)
        error = tau[:, j] - tau_f
        sq += error**2
        tp.update(s_j, gain * error)
    return np.sqrt(sq / len(s))


def test_learns_known_profile_by_eqs_13_14():
    kernels = PhaseKernels()
    t, s = movement_phase(kernels)
    tau = smooth_profiles(t, B=3, M=7)
    span = tau.max(axis=1) - tau.min(axis=1)  # (B, M)
    tp = TorquePrimitive(batch_size=3, kernels=kernels)
    errors = [(present(tp, s, tau, gain=0.3) / span).max() for _ in range(4)]
    # measured: 0.293, 0.066, 0.018, 0.012 (worst joint of 3 x 7 profiles)
    assert np.all(np.diff(errors) < 0), errors
    assert errors[0] > 0.2
    assert errors[-1] < 0.02, errors
    # what was learned is the TP itself, not just the on-line error
    learned = np.stack([tp.predict(s_j) for s_j in s], axis=1)
    assert (np.sqrt(((learned - tau) ** 2).mean(axis=1)) / span).max() < 0.02


@pytest.mark.slow
def test_max_covariance_guard_keeps_learning_stable():
    """Literal eqs 13-14 creep after a few epochs (covariance windup); the opt-in cap does not."""
    kernels = PhaseKernels()
    t, s = movement_phase(kernels)
    tau = smooth_profiles(t, B=1, M=2, seed=5)
    span = tau.max(axis=1) - tau.min(axis=1)
    literal = TorquePrimitive(batch_size=1, n_joints=2, kernels=kernels)
    capped = TorquePrimitive(batch_size=1, n_joints=2, kernels=kernels, max_covariance=1.0)
    err_lit = [(present(literal, s, tau, 0.3) / span).max() for _ in range(10)]
    err_cap = [(present(capped, s, tau, 0.3) / span).max() for _ in range(10)]
    assert np.all(capped.covariance <= 1.0)
    assert max(err_cap[3:]) < 0.02, err_cap
    assert err_lit[-1] > 2 * min(err_lit), err_lit  # documents the creep of the literal rule


def test_fit_reproduces_profile_and_ignores_hold():
    kernels = PhaseKernels()
    t, s = movement_phase(kernels)
    tau = smooth_profiles(t, B=2, M=7, seed=6)
    span = tau.max(axis=1) - tau.min(axis=1)
    # samples past the end of the movement (in the hold) carry junk and must be ignored
    s_ext = np.concatenate([s, kernels.phase(np.linspace(2.1, 3.0, 50), V)])
    tau_ext = np.concatenate([tau, np.full((2, 50, 7), 1e3)], axis=1)
    for method, tol in (("lstsq", 0.005), ("lwr", 0.05)):
        tp = TorquePrimitive(batch_size=2, kernels=kernels).fit(s_ext, tau_ext, method=method)
        pred = np.stack([tp.predict(s_j) for s_j in s], axis=1)
        assert (np.sqrt(((pred - tau) ** 2).mean(axis=1)) / span).max() < tol
    # one profile (T, M) is broadcast to every TP of the batch
    tp = TorquePrimitive(batch_size=3, kernels=kernels).fit(s, tau[0])
    np.testing.assert_array_equal(tp.weights[0], tp.weights[2])


def test_weights_settable_and_reset():
    tp = TorquePrimitive(batch_size=3)
    initial = np.random.default_rng(7).normal(size=(25, 7))
    tp.weights = initial  # e.g. an initial TP from the database, broadcast to the batch
    np.testing.assert_array_equal(tp.weights[1], initial)
    with pytest.raises(ValueError, match="weights"):
        tp.weights = np.zeros((24, 7))
    tp.update(np.full(3, 0.7), np.ones((3, 7)))
    assert not np.all(tp.covariance == 1)
    tp.reset_covariance()
    assert np.all(tp.covariance == 1)


# ------------------------------------------------------------ feedback error
@pytest.mark.parametrize("K", [3, 6])
def test_feedback_error_matches_loop(K):
    rng = np.random.default_rng(8)
    B, M = 5, 7
    J = rng.normal(size=(B, K, M))
    p_d, p, pd_dot, p_dot = (rng.normal(size=(B, K)) for _ in range(4))
    alpha_t = rng.uniform(10, 30, K)  # per-axis gains broadcast too
    beta_t = 5.0
    eps = feedback_error(J, p_d, p, pd_dot, p_dot, alpha_t, beta_t)
    assert eps.shape == (B, M)
    for b in range(B):
        expected = J[b].T @ (alpha_t * (p_d[b] - p[b]) + beta_t * (pd_dot[b] - p_dot[b]))
        np.testing.assert_allclose(eps[b], expected, rtol=1e-12)
    single = feedback_error(J[0], p_d[0], p[0], pd_dot[0], p_dot[0], alpha_t, beta_t)
    np.testing.assert_allclose(single, eps[0], rtol=1e-12)


def test_feedback_error_orientation_channel_by_hand():
    # one revolute joint about z at the origin, the tip at (l, 0, 0): the
    # geometric Jacobian's linear column is z x (l, 0, 0) = (0, l, 0), its
    # angular column z
    l = 0.4
    J = np.array([[0.0], [l], [0.0], [0.0], [0.0], [1.0]])
    e_p, v_e = np.array([0.0, 0.002, 0.0]), np.array([0.0, -0.01, 0.0])
    e_o, omega_e = np.array([0.0, 0.0, 0.015]), np.array([0.0, 0.0, -0.3])
    eps = feedback_error(J, e_p, np.zeros(3), v_e, np.zeros(3), 20.0, 20.0, e_o=e_o,
                         omega_e=omega_e, alpha_r=1.2, beta_r=1.2)
    # l (20 * 0.002 + 20 * -0.01) + (1.2 * 0.015 + 1.2 * -0.3)
    np.testing.assert_allclose(eps, [0.4 * (0.04 - 0.2) + (0.018 - 0.36)], rtol=1e-14)
    assert abs(eps[0] - (-0.406)) < 1e-14
    # zero rates: the position channel alone, as eq 15 prints it
    plain = feedback_error(J[:3], e_p, np.zeros(3), v_e, np.zeros(3), 20.0, 20.0)
    np.testing.assert_allclose(feedback_error(J, e_p, np.zeros(3), v_e, np.zeros(3), 20.0, 20.0,
                                              e_o=e_o, omega_e=omega_e), plain, rtol=1e-15)
    with pytest.raises(ValueError, match="omega_e"):
        feedback_error(J, e_p, np.zeros(3), v_e, np.zeros(3), 20.0, 20.0, e_o=e_o)


# ------------------------------------------------------------------- invalid
@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"n_joints": 0}, "n_joints"),
        ({"batch_size": 0}, "batch_size"),
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.01}, "forgetting"),
        ({"s_eps": 0.0}, "s_eps"),
        ({"s_eps": 1.5}, "s_eps"),
        ({"max_covariance": -1.0}, "max_covariance"),
        ({"n_kernels": 1}, "n_kernels"),
        ({"alpha_s": -2.0}, "alpha_s"),
        ({"width": 0.0}, "width"),
    ],
)
def test_invalid_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TorquePrimitive(**kwargs)


def test_invalid_fit_arguments():
    tp = TorquePrimitive(n_joints=2)
    s = np.linspace(1.0, 0.2, 50)
    with pytest.raises(ValueError, match="method"):
        tp.fit(s, np.zeros((50, 2)), method="gp")
    with pytest.raises(ValueError, match="joints"):
        tp.fit(s, np.zeros((50, 3)))
    with pytest.raises(ValueError, match="s_eps"):
        tp.fit(np.full(50, 0.01), np.zeros((50, 2)))


def test_phase_features_and_the_gain_schedule_are_remembered_by_their_inputs():
    """Every epoch of a run has the same phases and starts from the same P: both
    tables are computed once (read-only, shared), and other inputs miss."""
    s = np.exp(-2.0 * np.linspace(0, 1.1, 500))
    a = TorquePrimitive(batch_size=2, s_eps=float(np.exp(-2.0)), max_covariance=1.0)
    first = a.phase_features(s)
    again = a.phase_features(s.copy())
    assert all(x is y for x, y in zip(first, again, strict=True))
    assert not first[0].flags.writeable
    gains, final = a.gain_schedule(first[1], first[2])
    assert a.gain_schedule(first[1], first[2])[0] is gains
    a.reset_covariance(0.5)  # another start: another schedule, as computed afresh
    half, _ = a.gain_schedule(first[1], first[2])
    assert half is not gains and not np.array_equal(half, gains)
    fresh = TorquePrimitive(batch_size=2, s_eps=float(np.exp(-2.0)), max_covariance=1.0)
    fresh.reset_covariance(0.5)
    from cmpx.primitives import torque_primitive
    torque_primitive._CACHE.clear()
    np.testing.assert_array_equal(fresh.gain_schedule(*fresh.phase_features(s)[1:])[0], half)
    other = a.phase_features(s[:-1])  # other phases: computed, not the cached ones
    assert other[0].shape[0] == 499
