"""Phase (eq 6) and kernels (eq 5) of cmpx.primitives.basis."""

import numpy as np
import pytest

from cmpx.primitives import PhaseKernels


def test_centres_equally_spaced_in_time():
    k = PhaseKernels(n_kernels=25, alpha_s=2.0)
    assert k.centers.shape == (25,)
    assert k.centers[0] == pytest.approx(1.0)
    assert k.centers[-1] == pytest.approx(np.exp(-2.0))
    # c_i = s(t_i) with t_i = (i-1)/(N-1) v: equal steps in log phase.
    np.testing.assert_allclose(np.diff(np.log(k.centers)), -2.0 / 24, rtol=1e-12)


def test_default_width_tied_to_spacing():
    k = PhaseKernels(n_kernels=25, alpha_s=2.0)
    spacing = k.centers[:-1] - k.centers[1:]
    np.testing.assert_allclose(k.widths[:-1], 1.0 / spacing**2, rtol=1e-12)
    assert k.widths[-1] == pytest.approx(k.widths[-2])
    # Each kernel has fallen to exp(-1) at its right-hand neighbour's centre.
    psi_at_next = np.array([k.kernels(k.centers[i + 1])[i] for i in range(24)])
    np.testing.assert_allclose(psi_at_next, np.exp(-1.0), rtol=1e-12)


def test_constant_width_is_eq5():
    k = PhaseKernels(n_kernels=5, alpha_s=2.0, width=3.0)
    s = np.array([0.9, 0.3])
    expected = np.exp(-3.0 * (s[:, None] - k.centers) ** 2)
    np.testing.assert_allclose(k.kernels(s), expected, rtol=1e-14)


def test_paper_width_one_is_nearly_flat():
    """Why the default is not d = 1: on the movement's phase range every kernel barely varies."""
    k = PhaseKernels(width=1.0)
    s = np.linspace(np.exp(-2.0), 1.0, 200)
    psi = k.kernels(s)
    assert (psi.min(axis=0) / psi.max(axis=0)).min() > 0.45
    narrow = PhaseKernels().kernels(s)
    assert (narrow.min(axis=0) / narrow.max(axis=0)).max() < 1e-3


def test_phase_closed_form_and_ode():
    k = PhaseKernels(alpha_s=2.0)
    v = 2.0
    t = np.linspace(0.0, 3.0, 3001)
    s = k.phase(t, v)
    assert s[0] == 1.0
    assert k.phase(v, v) == pytest.approx(np.exp(-2.0))
    # v ds/dt = -alpha_s s (eq 6), checked by central differences.
    ds = np.gradient(s, t)
    np.testing.assert_allclose(v * ds[1:-1], -2.0 * s[1:-1], rtol=1e-5)


def test_phase_step_matches_closed_form():
    k = PhaseKernels(alpha_s=2.0)
    s = np.ones(3)
    v = np.array([1.0, 2.0, 4.0])
    for _ in range(2000):
        s = k.phase_step(s, 1e-3, v)
    np.testing.assert_allclose(s, k.phase(2.0, v), rtol=1e-12)


def test_kernel_shapes_and_normalisation():
    k = PhaseKernels(n_kernels=10)
    s = np.random.default_rng(0).uniform(0.1, 1.0, (4, 3))
    psi = k.kernels(s)
    psi_n = k.normalized(s)
    assert psi.shape == psi_n.shape == (4, 3, 10)
    np.testing.assert_allclose(psi_n.sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(psi_n, psi / psi.sum(-1, keepdims=True), rtol=1e-12)
    assert k.kernels(0.5).shape == (10,)


def test_normalized_finite_where_kernels_underflow():
    k = PhaseKernels(n_kernels=400)  # very narrow kernels
    s = np.array([1e-6, 0.0])
    assert np.all(k.kernels(s) == 0.0)  # every kernel underflows here ...
    psi_n = k.normalized(s)  # ... but the normalised blend stays defined
    assert np.all(np.isfinite(psi_n))
    np.testing.assert_allclose(psi_n.sum(-1), 1.0)
    assert np.all(psi_n.argmax(-1) == 399)  # nearest centre dominates


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"n_kernels": 1}, "n_kernels"),
        ({"n_kernels": 2.5}, "n_kernels"),
        ({"alpha_s": 0.0}, "alpha_s"),
        ({"alpha_s": -1.0}, "alpha_s"),
        ({"width": 0.0}, "width"),
        ({"width": -2.0}, "width"),
    ],
)
def test_invalid_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PhaseKernels(**kwargs)
