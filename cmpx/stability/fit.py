"""Fitting continuous-time models to sampled data, and the test signals.

* :func:`fit_transfer_function` -- output-error least squares of a stable
  model with given numbers of zeros and poles, from rest, input held over
  each sample (zero-order hold);
* :func:`svf_estimate` -- the equation-error (state-variable-filter) estimate
  that starts it;
* :func:`fit_percent` -- the normalised-root-mean-square "fit to data",
  ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` [%], the measure the paper's
  98.8 % for eq 20 presumably is (MATLAB's ``tfest``);
* :func:`frequency_response_estimate` -- the non-parametric H1 estimate
  (Welch), no model assumed;
* :func:`band_limited_noise` -- the random excitations.

Only numpy and scipy; nothing here imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cmpx.stability.lti import TransferFunction


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """The normalised-root-mean-square fit of a model's output to data.

    Parameters
    ----------
    y : ndarray, shape (n,) or (n, R)
        The data, one column per realisation.
    y_hat : ndarray, shape of ``y``
        The model's output.

    Returns
    -------
    float
        ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` [%], the mean taken per
        column (100: exact; 0: no better than the mean; negative: worse).
    """
    from scipy import signal  # imported when needed: ~0.3 s

    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat)
                          / np.linalg.norm(signal.detrend(y, axis=0, type="constant"))))


def _sections(den) -> list[np.ndarray]:
    """A real polynomial as monic first- and second-order factors with positive
    coefficients (its roots reflected into the left half plane)."""
    r = np.roots(np.asarray(den, dtype=float))
    r = -np.abs(r.real) - 1e-6 + 1j * r.imag
    cplx = sorted([z for z in r if z.imag > 1e-9 * max(1.0, abs(z))], key=lambda z: abs(z))
    real = sorted([z.real for z in r if abs(z.imag) <= 1e-9 * max(1.0, abs(z))])
    secs = [np.array([1.0, -2 * z.real, abs(z) ** 2]) for z in cplx]
    while len(real) >= 2:
        r1, r2 = real.pop(), real.pop()
        secs.append(np.array([1.0, -(r1 + r2), r1 * r2]))
    if real:
        secs.append(np.array([1.0, -real[0]]))
    return secs


def _stable_params(den) -> np.ndarray:
    """The log-coefficients of :func:`_sections`: the inverse of :func:`_stable_den`."""
    return np.log(np.concatenate([s[1:] for s in _sections(den)]))


def _stable_den(x: np.ndarray, n: int) -> np.ndarray:
    """A stable monic polynomial of degree n from unconstrained parameters x:
    the product of ``s^2 + e^x[k] s + e^x[k+1]`` (and ``s + e^x[-1]`` for odd n)."""
    x = np.exp(np.clip(x, -40.0, 40.0))
    den = np.array([1.0])
    k = 0
    for _ in range(n // 2):
        den = np.polymul(den, [1.0, x[k], x[k + 1]])
        k += 2
    if n % 2:
        den = np.polymul(den, [1.0, x[k]])
    return den


def _pole_scales(x: np.ndarray, n: int) -> np.ndarray:
    """The log of a bound on each factor's pole magnitudes (see :func:`_stable_den`):
    a second-order factor s^2 + a s + b has |poles| <= max(a, sqrt(b))."""
    x = np.asarray(x, dtype=float)
    scales = [max(x[2 * k], 0.5 * x[2 * k + 1]) for k in range(n // 2)]
    if n % 2:
        scales.append(x[-1])
    return np.asarray(scales)


def svf_estimate(u: np.ndarray, y: np.ndarray, dt: float, n_zeros: int = 2, n_poles: int = 3,
                 bandwidth: float = 30.0) -> TransferFunction:
    """A linear least-squares (equation-error) estimate, by state-variable filters.

    u, y and their derivatives up to the model order are formed through
    ``lambda^n / (s + lambda)^n``, then ``y^(n) = -sum a_k y^(k) + sum b_k
    u^(k)`` is solved by least squares. Biased when y is not exactly of the
    model class: a starting point for :func:`fit_transfer_function`.

    Parameters
    ----------
    u, y : ndarray, shape (n,) or (n, R)
        Input and output sampled every ``dt``, one column per realisation.
    dt : float
        The sampling interval [s].
    n_zeros, n_poles : int
        The model's numbers of zeros and poles.
    bandwidth : float
        ``lambda`` of the filters [rad/s].

    Returns
    -------
    TransferFunction
        Monic denominator; not necessarily stable.
    """
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    filt_den = np.poly(np.full(n_poles, -float(bandwidth)))

    def derivative(k: int, x: np.ndarray) -> np.ndarray:
        num = np.zeros(n_poles + 1)
        num[n_poles - k] = float(bandwidth) ** n_poles
        return TransferFunction(tuple(num), tuple(filt_den)).simulate(x, dt).ravel()

    ys = [derivative(k, y) for k in range(n_poles + 1)]
    us = [derivative(k, u) for k in range(n_zeros + 1)]
    A = np.column_stack([-ys[k] for k in range(n_poles - 1, -1, -1)]
                        + [us[k] for k in range(n_zeros, -1, -1)])
    sol, *_ = np.linalg.lstsq(A, ys[n_poles], rcond=None)
    return TransferFunction(tuple(sol[n_poles:]), (1.0, *sol[:n_poles]))


@dataclass(frozen=True)
class Fit:
    """A fitted model and its fit.

    Attributes
    ----------
    tf : TransferFunction
        The model.
    fit_estimation : float
        :func:`fit_percent` on the estimation data [%].
    fit_validation : float
        :func:`fit_percent` on held-out data [%] (nan if none).
    """

    tf: TransferFunction
    fit_estimation: float
    fit_validation: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """The coefficients, fits, DC gain and poles (as text), for JSON."""
        return {**self.tf.to_dict(), "fit_estimation": self.fit_estimation,
                "fit_validation": self.fit_validation, "dc_gain": self.tf.dc_gain,
                "poles": [str(np.round(p, 4)) for p in self.tf.poles]}


def fit_transfer_function(u: np.ndarray, y: np.ndarray, dt: float, n_zeros: int = 2,
                          n_poles: int = 3, inits: tuple[TransferFunction, ...] = (),
                          svf_bandwidths: tuple[float, ...] = (10.0, 30.0),
                          max_pole: float | None = None) -> Fit:
    """The output-error least-squares fit of a stable continuous-time model.

    The denominator is parameterised as a product of first- and second-order
    factors with positive (log-parameterised) coefficients, so every iterate
    is stable; the simulated response (exact zero-order-hold discretisation)
    is fitted to y by :func:`scipy.optimize.least_squares` from each starting
    point, the given ``inits`` and the :func:`svf_estimate` at each of
    ``svf_bandwidths``; the best fit is kept.

    Parameters
    ----------
    u, y : ndarray, shape (n,) or (n, R)
        Input and output sampled every ``dt`` from rest, the input held over
        each sample; R realisations are fitted together.
    dt : float
        The sampling interval [s].
    n_zeros, n_poles : int
        The model's numbers of zeros and poles (monic denominator).
    inits : tuple of TransferFunction
        Starting points (those of another order are skipped).
    svf_bandwidths : tuple of float
        Filter bandwidths [rad/s] of further starting points.
    max_pole : float, optional
        A bound on the poles' magnitude [rad/s] (default ``1/dt``).

    Returns
    -------
    Fit
        The model and its ``fit_estimation`` (no validation).

    Raises
    ------
    RuntimeError
        When no starting point has the model's order.
    """
    max_pole = float(max_pole) if max_pole is not None else 1.0 / dt
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    scale = float(np.std(y)) or 1.0
    starts = list(inits)
    for bw in svf_bandwidths:
        try:
            starts.append(svf_estimate(u, y, dt, n_zeros, n_poles, bw))
        except (np.linalg.LinAlgError, ValueError):
            continue
    bad = np.full(y.size, 1e3)
    # Sampled at dt a faster pole is meaningless; the bound also keeps the
    # matrix exponential well scaled and fast.
    log_limit = math.log(max_pole)

    def residual(x: np.ndarray) -> np.ndarray:
        if np.max(_pole_scales(x[n_zeros + 1:], n_poles)) > log_limit:
            return bad
        tf = TransferFunction(tuple(x[:n_zeros + 1]), tuple(_stable_den(x[n_zeros + 1:],
                                                                        n_poles)))
        try:
            r = ((tf.simulate(u, dt) - y) / scale).ravel()
        except (np.linalg.LinAlgError, ValueError):
            return bad
        return r if np.all(np.isfinite(r)) else bad

    best: Fit | None = None
    for start in starts:
        if start.order != n_poles or not np.all(np.isfinite(start.den)):
            continue
        start = start.monic()
        num0 = np.zeros(n_zeros + 1)
        k = min(len(start.num), n_zeros + 1)
        num0[n_zeros + 1 - k:] = start.num[-k:]
        x0 = np.concatenate([num0, _stable_params(start.den)])
        from scipy import optimize  # imported when needed: a learning command's check may not
        sol = optimize.least_squares(residual, x0, x_scale="jac", max_nfev=100)
        tf = TransferFunction(tuple(sol.x[:n_zeros + 1]),
                              tuple(_stable_den(sol.x[n_zeros + 1:], n_poles)))
        fit = fit_percent(y, tf.simulate(u, dt))
        if best is None or fit > best.fit_estimation:
            best = Fit(tf, fit)
    if best is None:
        raise RuntimeError("no starting point for the transfer-function fit")
    return best


def frequency_response_estimate(u: np.ndarray, y: np.ndarray, dt: float,
                                nperseg: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """The H1 estimate of a frequency response from input and output, no model.

    Parameters
    ----------
    u, y : ndarray, shape (n,) or (n, R)
        Input and output sampled every ``dt``, R realisations.
    dt : float
        The sampling interval [s].
    nperseg : int
        Welch's segment length (at most n).

    Returns
    -------
    omega : ndarray, shape (m,)
        Frequencies [rad/s], DC left out.
    H : ndarray, complex, shape (m,)
        ``sum_R S_uy / sum_R S_uu``, Welch's averaged (cross-)periodograms
        (:func:`scipy.signal.welch`, :func:`scipy.signal.csd`).
    """
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    nperseg = min(int(nperseg), len(u))
    from scipy import signal  # imported when needed: ~0.3 s

    f, puu = signal.welch(u, 1 / dt, nperseg=nperseg, axis=0)
    _, puy = signal.csd(u, y, 1 / dt, nperseg=nperseg, axis=0)
    h = puy.sum(axis=1) / puu.sum(axis=1)
    return 2 * np.pi * f[1:], h[1:]


def band_limited_noise(n: int, bandwidth: float, dt: float, realisations: int = 1,
                       seed: int = 0) -> np.ndarray:
    """Gaussian white noise through a 4th-order Butterworth low-pass.

    Parameters
    ----------
    n : int
        The number of samples.
    bandwidth : float
        The low-pass' cut-off [rad/s] (capped just below Nyquist).
    dt : float
        The sampling interval [s].
    realisations : int
        The number of independent columns.
    seed : int
        Of :func:`numpy.random.default_rng`.

    Returns
    -------
    ndarray, shape (n, realisations)
        Unit standard deviation per column.
    """
    rng = np.random.default_rng(seed)
    wn = min(float(bandwidth) * dt / math.pi, 0.99)
    from scipy import signal  # imported when needed: ~0.3 s

    sos = signal.butter(4, wn, output="sos")
    x = signal.sosfilt(sos, rng.standard_normal((n, realisations)), axis=0)
    return x / x.std(axis=0, keepdims=True)
