"""The stability check of Section III-C: the convergence ratio of eqs 18-19 (Fig. 1).

The paper's iteration (eqs 16-17), on a one-degree-of-freedom loop::

    U_i  = U'_i + C E_i                  (16)  the control signal of epoch i
    U'_i = U'_{i-1} + K Q E_i            (17)  the torque primitive, updated online
    E_i / E_{i-1} = (1 + PC) / (1 + PC + PKQ)            (18)
    || (1 + PC) / (1 + PC + PKQ) ||_inf,Omega <= gamma < 1 (19)

How each block maps onto this project (the 1-DOF loop is one Cartesian axis of
the peg tip, ``stability.axis``, z by default: the insertion axis):

* **C**, the controller's PD: ``C(s) = K_p + K_d s`` on the position error
  [N/m], with ``K_p = controller.kp_pos`` and ``K_d`` the axis' diagonal entry
  of the critically damped task-space damping eq 11 uses at the start pose
  (:func:`cmpx.control.critical_damping`).
* **K**, the gains of eq 15: ``K(s) = alpha_t + beta_t s`` [N/m]. Eq 15 is
  ``epsilon = J^T (alpha_t e + beta_t e_dot)``: a Cartesian force ``K E``
  mapped to joint torques by ``J^T``. Every joint's regression (eqs 13-14) is
  the same linear operator Q (the covariances do not depend on epsilon), so
  ``tau_f = Q[J^T K E] = J^T Q[K E]`` for the Jacobian of the linearisation
  point, and the task-space force of that torque is ``Jbar^T J^T Q[K E] =
  Q[K E]`` (``Jbar^T J^T = I`` for the dynamically consistent inverse; a
  torque of the form ``J^T f`` has no null-space part). So in the Cartesian
  1-DOF loop the Jacobian cancels: ``K`` is ``alpha_t + beta_t s`` in N/m and
  ``Q`` is dimensionless (Nm -> Nm, identically N -> N), with no scaling.
* **Q**, the recursive regression (eqs 12-14) as a transfer function from
  the error epsilon it is driven with to the torque tau_f it outputs during
  the same movement (the "current regression update" of eq 17): either the
  paper's identified eq 20 (:data:`PAPER_Q`) or the same identification run on
  our regression (:func:`identify_regression`).
* **P**, the mechanism: from the total control signal U (the task-space force
  along the axis, feedback plus feed-forward) to the tip position Y along the
  axis. It is identified FROM THE SIMULATED ROBOT (:func:`identify_plant`): the
  compliant controller holds the start pose while a known feed-forward force
  U' (the role tau_f plays, applied as ``J^T F`` like the TP's torque) is
  swept along the axis (a logarithmic chirp and a random force); Y is
  recorded. What such an experiment measures is the closed loop
  ``T = Y/U' = P/(1 + PC)``; a third-order continuous-time model of T (3
  poles, no zeros: force -> position has relative degree 2, the third pole
  takes the lag of the loop and friction) is fitted by output-error least
  squares, validated on a held-out random force, and ``P = T/(1 - CT)`` with
  the known C, a third-order all-pole mechanism. (The ratio of eq 18 is
  ``1/(1 + T K Q)``: it depends on P and C only through T, the measured
  quantity, so the split into P and C is for reporting; the command also
  evaluates it with T's measured frequency response, no model assumed.)
  Identifying P takes a few seconds, so :func:`check` uses :data:`CACHE`.

The band Omega (``stability.band_low`` .. ``band_high``, default 0.1-50 rad/s):
the lower edge is well below the slowest content of a 4 s movement (1.6 rad/s);
the upper edge sits above the highest frequency the 25 kernels of a 4 s TP can
represent (their spacing, 0.17 s, gives a Nyquist of ~19 rad/s) and above every
peak of the ratio seen here (5-25 rad/s); the 1 kHz sampling's Nyquist (3142
rad/s) is far above anything the models describe. Q is strictly proper, so the
ratio tends to 1 (0 dB) as omega grows, from above wherever P K Q lags by more
than 90 degrees (a force -> position mechanism, a double integrator, does): gamma
can therefore never be far below 1 on a wide band, and the criterion is decided
by the peak in the mid band, not by the band's edges. The command's CSV runs
to 500 rad/s so this is visible.

Fit quality: ``fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` [%], the
normalised-root-mean-square "fit to data" the paper's 98.8 % presumably is
(MATLAB's tfest), computed on the estimation data and on held-out data.

This module is numpy/scipy (and the pure-numpy :mod:`cmpx.primitives`); only
:func:`identify_plant`, :func:`plant_fingerprint` and what calls them
(:func:`plant_for`, :func:`check`) import MuJoCo, lazily.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import linalg, optimize

if TYPE_CHECKING:
    from cmpx.config import CmpxConf

AXES = {"x": 0, "y": 1, "z": 2}
#: Seed of the identification's random excitations (fixed: they are test
#: signals of the nominal model, not the run's randomness, so one identified
#: P and Q serve every ``seed``).
SIGNAL_SEED = 0


# --------------------------------------------------------------------------
# Transfer functions
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferFunction:
    """A continuous-time SISO transfer function num(s)/den(s), coefficients
    highest power first (scipy's convention). Improper ones (a PD) are allowed
    for evaluation; :meth:`simulate` needs a proper one."""

    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self) -> None:
        num = np.trim_zeros(np.atleast_1d(np.asarray(self.num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(self.den, dtype=float)), "f")
        if den.size == 0:
            raise ValueError("the denominator is zero")
        num = num if num.size else np.zeros(1)
        object.__setattr__(self, "num", tuple(float(v) for v in num))
        object.__setattr__(self, "den", tuple(float(v) for v in den))

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def freqresp(self, omega) -> np.ndarray:
        """The complex response at s = j omega, omega [rad/s]."""
        return self(1j * np.asarray(omega, dtype=float))

    def monic(self) -> TransferFunction:
        """The same function with the denominator's leading coefficient 1."""
        lead = self.den[0]
        return TransferFunction(np.divide(self.num, lead), np.divide(self.den, lead))

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num)

    @property
    def dc_gain(self) -> float:
        """num(0)/den(0) (inf for a pole at the origin)."""
        return float(self.num[-1] / self.den[-1]) if self.den[-1] != 0 else math.inf

    @property
    def order(self) -> int:
        return len(self.den) - 1

    @property
    def is_stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    def simulate(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Response to u (T,) or (T, R) sampled every dt [s], input held over each
        sample (zero-order hold), zero initial state."""
        numd, dend = zoh_discretize(self, dt)
        from scipy import signal  # imported when needed: ~0.3 s
        return signal.lfilter(numd, dend, np.asarray(u, dtype=float), axis=0)

    def to_dict(self) -> dict[str, list[float]]:
        return {"num": list(self.num), "den": list(self.den)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransferFunction:
        return cls(tuple(d["num"]), tuple(d["den"]))

    def __str__(self) -> str:
        return f"({_poly_str(self.num)}) / ({_poly_str(self.den)})"


def _poly_str(c) -> str:
    n = len(c) - 1
    terms = []
    for k, v in enumerate(c):
        p = n - k
        if v == 0 and len(c) > 1:
            continue
        mag = f"{abs(v):.4g}"
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        body = var if (mag == "1" and var) else f"{mag}{' ' if var else ''}{var}"
        terms.append(("- " if v < 0 else "+ ") + body)
    text = " ".join(terms) if terms else "0"
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


#: The paper's identified recursive regression, eq 20 (N = 25, d = 1, lambda = 0.995).
PAPER_Q = TransferFunction((12.44, 248.9, 2738.0), (1.0, 8.93, 180.4, 338.7))


def pd_controller(kp: float, kd: float) -> TransferFunction:
    """C(s) = K_p + K_d s."""
    return TransferFunction((kd, kp), (1.0,))


def learning_gain(alpha_t: float, beta_t: float) -> TransferFunction:
    """K(s) = alpha_t + beta_t s, the gains of eq 15 on the position error."""
    return TransferFunction((beta_t, alpha_t), (1.0,))


def plant_from_closed_loop(T: TransferFunction, C: TransferFunction) -> TransferFunction:
    """P = T / (1 - C T): the open-loop mechanism from the closed loop T = P/(1 + PC)
    (C a polynomial, a PD)."""
    if len(C.den) != 1:
        raise ValueError("C must be a polynomial (a PD)")
    c = np.asarray(C.num) / C.den[0]
    return TransferFunction(T.num, tuple(np.polysub(T.den, np.polymul(T.num, c)))).monic()


def closed_loop(P: TransferFunction, C: TransferFunction) -> TransferFunction:
    """T = P / (1 + P C) for a polynomial C."""
    if len(C.den) != 1:
        raise ValueError("C must be a polynomial (a PD)")
    c = np.asarray(C.num) / C.den[0]
    return TransferFunction(P.num, tuple(np.polyadd(P.den, np.polymul(P.num, c)))).monic()


# --------------------------------------------------------------------------
# The criterion, eqs 18-19
# --------------------------------------------------------------------------


def convergence_ratio(omega, P: TransferFunction, C: TransferFunction, K: TransferFunction,
                      Q: TransferFunction) -> np.ndarray:
    """E_i / E_{i-1} of eq 18 at s = j omega: (1 + PC) / (1 + PC + PKQ), complex."""
    s = 1j * np.asarray(omega, dtype=float)
    # Written as 1/(1 + PKQ/(1 + PC)), the same, so that K = 0 gives exactly 1.
    return 1.0 / (1.0 + P(s) * K(s) * Q(s) / (1.0 + P(s) * C(s)))


def band_grid(band: tuple[float, float], n: int = 4000) -> np.ndarray:
    """n log-spaced frequencies [rad/s] over the band (low, high)."""
    lo, hi = float(band[0]), float(band[1])
    if not 0 < lo < hi:
        raise ValueError(f"band must be 0 < low < high, got {band}")
    return np.logspace(np.log10(lo), np.log10(hi), n)


@dataclass(frozen=True)
class Margin:
    """gamma of eq 19 over a band: the supremum of |E_i/E_{i-1}|, the frequency
    [rad/s] where it is reached, and whether the loop within one epoch (the
    poles of P/(1 + PC + PKQ)) is stable, which eq 19's reading assumes."""

    gamma: float
    omega_peak: float
    epoch_loop_stable: bool

    @property
    def converges(self) -> bool:
        return self.gamma < 1.0 and self.epoch_loop_stable


def gamma(P: TransferFunction, C: TransferFunction, K: TransferFunction, Q: TransferFunction,
          band: tuple[float, float], n: int = 4000) -> Margin:
    """sup over the band of |(1 + PC)/(1 + PC + PKQ)| (eq 19), on a dense log grid
    refined around its maximum."""
    w = band_grid(band, n)
    mag = np.abs(convergence_ratio(w, P, C, K, Q))
    k = int(np.argmax(mag))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, n - 1)]
    if hi > lo:
        res = optimize.minimize_scalar(
            lambda x: -abs(convergence_ratio(np.array([x]), P, C, K, Q)[0]),
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * hi})
        if -res.fun > mag[k]:
            return Margin(float(-res.fun), float(res.x), epoch_loop_stable(P, C, K, Q))
    return Margin(float(mag[k]), float(w[k]), epoch_loop_stable(P, C, K, Q))


def epoch_loop_poles(P: TransferFunction, C: TransferFunction, K: TransferFunction,
                     Q: TransferFunction) -> np.ndarray:
    """Roots of D_P D_Q + N_P N_C D_Q + N_P N_K N_Q (C, K polynomials): the poles
    of the loop closed within one epoch by the controller and the online update."""
    c = np.asarray(C.num) / C.den[0]
    k = np.asarray(K.num) / K.den[0]
    char = np.polyadd(np.polymul(np.polyadd(P.den, np.polymul(P.num, c)), Q.den),
                      np.polymul(np.polymul(P.num, k), Q.num))
    return np.roots(np.trim_zeros(char, "f"))


def epoch_loop_stable(P, C, K, Q) -> bool:
    return bool(np.all(epoch_loop_poles(P, C, K, Q).real < 0))


# --------------------------------------------------------------------------
# Identification: third-order continuous-time models by least squares
# --------------------------------------------------------------------------


def zoh_discretize(tf: TransferFunction, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(num_z, den_z) of the zero-order-hold discretisation of a proper tf (exact:
    the matrix exponential of its controllable canonical form)."""
    den = np.asarray(tf.den, dtype=float)
    n = len(den) - 1
    if len(tf.num) > n + 1:
        raise ValueError(f"improper transfer function {tf}")
    if n == 0:
        return np.array([tf.num[-1] / den[0]]), np.array([1.0])
    a = den / den[0]
    b = np.zeros(n + 1)
    b[n + 1 - len(tf.num):] = np.asarray(tf.num) / den[0]
    # Controllable canonical form scaled by T = diag(rho^-k) (rho a bound on the
    # poles' magnitude), so every entry is ~rho and the exponential well scaled.
    rho = max(max(abs(a[k]) ** (1.0 / k) for k in range(1, n + 1)), 1e-12)
    scale = rho ** -np.arange(n)
    A = np.zeros((n, n))
    A[0, :] = -a[1:] * scale
    A[1:, :-1] = np.eye(n - 1) * rho
    Cm = ((b[1:] - b[0] * a[1:]) * scale)[None, :]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A * dt
    aug[0, n] = dt
    E = linalg.expm(aug)
    Ad, Bd = E[:n, :n], E[:n, n:]
    den_z = np.real(np.poly(Ad))
    num_z = np.real(np.poly(Ad - Bd @ Cm)) - den_z + b[0] * den_z
    return num_z, den_z


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """100 (1 - ||y - y_hat|| / ||y - mean(y)||), means per column (realisation)."""
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat)
                          / np.linalg.norm(y - y.mean(axis=0))))


def _sections(den) -> list[np.ndarray]:
    """A stable real polynomial as monic first- and second-order factors with
    positive coefficients (roots reflected into the left half plane)."""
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
    return np.log(np.concatenate([s[1:] for s in _sections(den)]))


def _stable_den(x: np.ndarray, n: int) -> np.ndarray:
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
    """log of a bound on each factor's pole magnitudes (see :func:`_stable_den`):
    a second-order factor s^2 + a s + b has |poles| <= max(a, sqrt(b))."""
    x = np.asarray(x, dtype=float)
    scales = [max(x[2 * k], 0.5 * x[2 * k + 1]) for k in range(n // 2)]
    if n % 2:
        scales.append(x[-1])
    return np.asarray(scales)


def svf_estimate(u: np.ndarray, y: np.ndarray, dt: float, n_zeros: int = 2, n_poles: int = 3,
                 bandwidth: float = 30.0) -> TransferFunction:
    """Linear least-squares (equation-error) estimate of a continuous-time model
    with the state-variable-filter method: u and y and their derivatives up to
    the model order are formed through lambda^n/(s + lambda)^n, then
    y^(n) = -sum a_k y^(k) + sum b_k u^(k) is solved by least squares. A starting
    point for :func:`fit_transfer_function` (biased when y is not exactly of
    the model class)."""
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
    """A fitted model and its fit [%] on the estimation and on held-out data."""

    tf: TransferFunction
    fit_estimation: float
    fit_validation: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {**self.tf.to_dict(), "fit_estimation": self.fit_estimation,
                "fit_validation": self.fit_validation, "dc_gain": self.tf.dc_gain,
                "poles": [str(np.round(p, 4)) for p in self.tf.poles]}


def fit_transfer_function(u: np.ndarray, y: np.ndarray, dt: float, n_zeros: int = 2,
                          n_poles: int = 3, inits: tuple[TransferFunction, ...] = (),
                          svf_bandwidths: tuple[float, ...] = (10.0, 30.0),
                          max_pole: float | None = None) -> Fit:
    """Output-error least-squares fit of a STABLE continuous-time transfer function
    (n_zeros zeros, n_poles poles, monic denominator) to input u and output y,
    sampled every dt [s] with the input held over each sample, from rest.

    u, y: (T,) or (T, R) for R realisations fitted together. The denominator is
    parameterised as a product of first/second-order factors with positive
    (log-parameterised) coefficients, so every iterate is stable; the
    simulated response (exact ZOH discretisation) is fitted to y by
    Levenberg-Marquardt-type least squares (scipy.optimize.least_squares) from
    each starting point: the given ``inits`` and state-variable-filter
    equation-error estimates at ``svf_bandwidths`` [rad/s]; the best is kept.
    Poles are kept below ``max_pole`` [rad/s] (default: 1/dt).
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
    # No pole faster than max_pole [rad/s] (sampled at dt such a model is
    # meaningless; it also keeps the matrix exponential well scaled and fast).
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
    """(omega [rad/s], H(j omega)) from input u and output y, (T,) or (T, R): the H1
    estimator sum_R S_uy / sum_R S_uu with Welch's averaged periodograms; DC left out."""
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    nperseg = min(int(nperseg), len(u))
    from scipy import signal  # imported when needed: ~0.3 s
    f, puu = signal.welch(u, 1 / dt, nperseg=nperseg, axis=0)
    _, puy = signal.csd(u, y, 1 / dt, nperseg=nperseg, axis=0)
    h = puy.sum(axis=1) / puu.sum(axis=1)
    return 2 * np.pi * f[1:], h[1:]


def ratio_from_closed_loop(T_values: np.ndarray, omega: np.ndarray, K: TransferFunction,
                           Q: TransferFunction) -> np.ndarray:
    """Eq 18 written with T = P/(1 + PC): 1/(1 + T K Q), T given by its values at
    j omega (e.g. a measured frequency response)."""
    return 1.0 / (1.0 + np.asarray(T_values) * K.freqresp(omega) * Q.freqresp(omega))


def band_limited_noise(n: int, bandwidth: float, dt: float, realisations: int = 1,
                       seed: int = 0) -> np.ndarray:
    """Gaussian white noise through a 4th-order Butterworth low-pass at
    ``bandwidth`` [rad/s], unit standard deviation per column, (n, realisations)."""
    rng = np.random.default_rng(seed)
    wn = min(float(bandwidth) * dt / math.pi, 0.99)
    from scipy import signal  # imported when needed: ~0.3 s
    sos = signal.butter(4, wn, output="sos")
    x = signal.sosfilt(sos, rng.standard_normal((n, realisations)), axis=0)
    return x / x.std(axis=0, keepdims=True)


# --------------------------------------------------------------------------
# Q: the recursive regression, identified as the paper did
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class RegressionSettings:
    """What the regression's transfer function depends on: eqs 12-14 and the
    movement (its duration [s] at the timestep dt [s]; the phase runs from 1 to
    exp(-alpha_s) over it)."""

    n_kernels: int = 25
    forgetting: float = 0.995
    kernel_width: float | None = None
    max_covariance: float | None = 1.0
    alpha_s: float = 2.0
    duration: float = 4.0
    dt: float = 0.001

    @classmethod
    def from_conf(cls, conf: CmpxConf, **changes) -> RegressionSettings:
        t, lc, dt = conf.task, conf.learner, conf.robot.timestep
        steps = sum(int(round(d / dt)) for d in (t.t_approach, t.t_insert, t.t_hold))
        base = cls(n_kernels=lc.n_kernels, forgetting=lc.forgetting,
                   kernel_width=lc.kernel_width, max_covariance=lc.max_covariance,
                   alpha_s=t.dmp.alpha_s, duration=steps * dt, dt=dt)
        return RegressionSettings(**{**asdict(base), **changes})


def regression_response(settings: RegressionSettings, epsilon: np.ndarray) -> np.ndarray:
    """Run the TP's online update (eqs 13-14 from w = 0, P = 1) over one movement
    with the error ``epsilon`` (n, R), one column per independent joint, and
    return its output tau_f (n, R) as the execution loop sees it: at every step
    tau_f = predict(s) with the weights so far, then update(s, epsilon)."""
    from cmpx.primitives import TorquePrimitive

    epsilon = np.asarray(epsilon, float)
    n, R = epsilon.shape
    t = np.arange(n) * settings.dt
    s = np.exp(-settings.alpha_s * t / settings.duration)
    tp = TorquePrimitive(n_kernels=settings.n_kernels, n_joints=R, batch_size=1,
                         alpha_s=settings.alpha_s, width=settings.kernel_width,
                         forgetting=settings.forgetting, s_eps=float(s[-1]),
                         max_covariance=settings.max_covariance)
    out = np.empty_like(epsilon)
    for j in range(n):
        out[j] = tp.predict(s[j])[0]
        tp.update(s[j], epsilon[j][None])
    return out


def identify_regression(settings: RegressionSettings, bandwidth: float = 50.0,
                        realisations: int = 4, seed: int = SIGNAL_SEED) -> Fit:
    """Q of eq 17 for our regression, identified as the paper did for eq 20: the
    update is driven over one movement by a known error signal (band-limited
    Gaussian noise, ``bandwidth`` [rad/s]) and a third-order transfer function
    (2 zeros, 3 poles) is fitted from epsilon to tau_f. ``realisations``
    independent signals are fitted together; as many others are held out."""
    n = int(round(settings.duration / settings.dt)) + 1
    eps = band_limited_noise(n, bandwidth, settings.dt, 2 * realisations, seed)
    tau = regression_response(settings, eps)
    est, val = slice(0, realisations), slice(realisations, 2 * realisations)
    fit = fit_transfer_function(eps[:, est], tau[:, est], settings.dt, inits=(PAPER_Q,),
                                svf_bandwidths=(30.0,))
    return Fit(fit.tf, fit.fit_estimation,
               fit_percent(tau[:, val], fit.tf.simulate(eps[:, val], settings.dt)))


# --------------------------------------------------------------------------
# P: the mechanism, identified from the simulated robot
# --------------------------------------------------------------------------


@dataclass
class PlantIdentification:
    """T = Y/U' (closed loop, fitted), P = T/(1 - CT) (the mechanism), C (the
    controller's PD on the axis) and the data: t (n,), u and y (n, 3) [N, m]:
    column 0 the chirp and column 1 a random force (estimation), column 2
    another random force (held out, validation)."""

    axis: str
    closed_loop: Fit
    plant: TransferFunction
    controller: TransferFunction
    task_inertia: float  # Lambda of the axis at the start pose [kg]
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    seconds: float = 0.0
    fingerprint: str = ""

    def measured_response(self, nperseg: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """(omega [rad/s], T(j omega)): the non-parametric estimate of T from the
        two random forces (Welch, H1 = sum S_uy / sum S_uu), no model assumed."""
        return frequency_response_estimate(self.u[:, 1:], self.y[:, 1:],
                                           float(self.t[1] - self.t[0]), nperseg)

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "fingerprint": self.fingerprint,
                "closed_loop": self.closed_loop.to_dict(), "plant": self.plant.to_dict(),
                "plant_poles": [str(np.round(p, 4)) for p in self.plant.poles],
                "controller": self.controller.to_dict(), "task_inertia": self.task_inertia,
                "seconds": self.seconds}


def _stability_section(conf: CmpxConf):
    from cmpx.config import StabilityConf

    return getattr(conf, "stability", None) or StabilityConf()


def plant_fingerprint(conf: CmpxConf, model=None) -> str:
    """A hash of everything the identified P depends on: the compiled MuJoCo scene
    (masses, joints, damping, friction, the start keyframe: any change of the
    physics), the controller's gains and the identification's settings."""
    import mujoco

    from cmpx.sim.scene import compile_scene
    from cmpx.tasks.peg_in_hole import scene_params

    model = model if model is not None else compile_scene(scene_params(conf))
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    st = _stability_section(conf)
    keys = {"controller": asdict(conf.controller), "tool_mass": conf.task.tool_mass,
            "axis": st.axis, "amplitude": st.amplitude, "bandwidth": st.bandwidth,
            "chirp": [st.chirp_duration, st.chirp_f0, st.chirp_f1],
            "mujoco": mujoco.__version__, "method": PLANT_METHOD}
    h = hashlib.sha256(buf.tobytes())
    h.update(json.dumps(keys, sort_keys=True).encode())
    return h.hexdigest()[:16]


#: Bumped when :func:`identify_plant` changes, so a cached P is not reused.
PLANT_METHOD = 1


def identify_plant(conf: CmpxConf, settle: float = 1.0) -> PlantIdentification:
    """Identify T = P/(1 + PC) on the simulated robot and derive P.

    Three simulations of the scene (no contact: the start pose is far above
    the hole) are held at the start pose by the compliant controller of eq 11,
    with the tool's weight fed forward; after ``settle`` s a feed-forward force
    U' along ``stability.axis`` is applied at the tip as tau_f = J^T U' (as the
    TP's torque acts): a logarithmic chirp (``chirp_f0`` .. ``chirp_f1`` Hz
    over ``chirp_duration`` s, amplitude ``amplitude`` N) and two band-limited
    Gaussian forces (``bandwidth`` rad/s, standard deviation amplitude/2,
    seed :data:`SIGNAL_SEED`). Y is the tip position along the axis minus its
    value when the excitation starts. T, third order without zeros (a force
    -> position map has relative degree 2; the third pole takes the lag of
    the 1 kHz loop and the friction), is fitted to the chirp and the first
    random force by output error; the second is held out. Then
    P = T/(1 - CT): a third-order all-pole mechanism. Takes a few seconds.
    """
    from cmpx.control import critical_damping, impedance_torque, orientation_error, task_inertia
    from cmpx.sim.batch import SceneBatch
    from cmpx.sim.scene import PEG_DOWN_MAT, compile_scene
    from cmpx.tasks.peg_in_hole import impedance_gains, scene_params

    start = time.perf_counter()
    st_conf = _stability_section(conf)
    axis = AXES[st_conf.axis]
    model = compile_scene(scene_params(conf))
    gains = impedance_gains(conf.controller)
    dt = float(model.opt.timestep)
    n0, n = int(round(settle / dt)), int(round(st_conf.chirp_duration / dt))
    t = np.arange(n) * dt
    from scipy import signal  # imported when needed: ~0.3 s
    chirp = st_conf.amplitude * signal.chirp(t, f0=st_conf.chirp_f0, t1=t[-1],
                                             f1=st_conf.chirp_f1, method="logarithmic",
                                             phi=-90.0)
    noise = 0.5 * st_conf.amplitude * band_limited_noise(n, st_conf.bandwidth, dt, 2,
                                                         SIGNAL_SEED)
    u = np.column_stack([chirp, noise])
    B = u.shape[1]
    hole = np.asarray(conf.task.holes[(conf.task.only or [0])[0]], dtype=float)
    sim = SceneBatch(model, np.tile(hole, (B, 1)), nthread=conf.nthread)
    sim.reset()
    st = sim.state()
    p_d = st.p.copy()
    Lambda, _ = task_inertia(st.J, st.M)
    kd = float(critical_damping(Lambda, gains.stiffness, gains.damping_ratio)[0, axis, axis])
    weight = np.zeros((B, 3))
    weight[:, 2] = 9.81 * conf.task.tool_mass
    zeros6 = np.zeros((B, 6))
    y = np.zeros((n, B))
    for j in range(n0 + n):
        st = sim.state()
        e = np.concatenate([p_d - st.p, orientation_error(PEG_DOWN_MAT, st.R)], axis=1)
        force = weight.copy()
        if j >= n0:
            force[:, axis] += u[j - n0]
            y[j - n0] = st.p[:, axis]
        tau_f = np.einsum("bki,bk->bi", st.J[:, :3], force)
        out = impedance_torque(gains, st.J, st.M, e, -st.v, zeros6, st.q_dot, tau_f,
                               sim.tau_limit)
        sim.step(out.tau_u)
    if sim.failed.any():
        raise RuntimeError(f"the identification simulation diverged: {sim.reason}")
    y = y - y[0]
    C = pd_controller(gains.kp_pos, kd)
    m = float(Lambda[0, axis, axis])
    # Start: the rigid body under the PD, 1/(Lambda s^2 + K_d s + K_p), with a 300 rad/s lag.
    rigid = closed_loop(TransferFunction((1.0,), (m, 0.0, 0.0)), C)
    rigid = TransferFunction(rigid.num, tuple(np.polymul(rigid.den, [1 / 300, 1.0])))
    fit = fit_transfer_function(u[:, :2], y[:, :2], dt, n_zeros=0, inits=(rigid,),
                                svf_bandwidths=(30.0,))
    fit = Fit(fit.tf, fit.fit_estimation, fit_percent(y[:, 2], fit.tf.simulate(u[:, 2], dt)))
    return PlantIdentification(
        axis=st_conf.axis, closed_loop=fit, plant=plant_from_closed_loop(fit.tf, C),
        controller=C, task_inertia=m, t=t, u=u, y=y, seconds=time.perf_counter() - start,
        fingerprint=plant_fingerprint(conf, model))


# --------------------------------------------------------------------------
# The cheap check for the learning commands
# --------------------------------------------------------------------------

#: What ``cmpx stability`` identified at the default configuration (configs/):
#: the closed loop T and the PD C per :func:`plant_fingerprint`, and our Q per
#: :func:`regression_key`. Not a config: a cache that makes :func:`check` cheap
#: (identifying P takes seconds). A configuration (or a physics change) whose
#: key is not here is identified on first use. ``cmpx stability`` prints whether
#: its results are the cached ones; refresh by copying its identification.json
#: ("cache" entry) here.
CACHE: dict[str, dict[str, dict[str, Any]]] = {
    "plant": {
        # identified 2026-12-13 at the defaults: T fit 91.5 % (88.9 % held out); the same
        # numbers since the scene got its userdata slots (a new fingerprint)
        "e102c414fee48fd5": {
            "closed_loop": {"num": [35.944018802053094],
                            "den": [1.0, 204.20365464554206, 5405.601355050078,
                                    19673.9639578327]},
            "controller": {"num": [108.5389170489445, 500.0], "den": [1.0]},
        },
    },
    "regression": {
        # the defaults: N = 25, lambda = 0.995, widths from the spacing, P capped at 1,
        # a 4 s movement at 1 kHz, alpha_s = 2; fit 88.3 % (91.5 % held out)
        "36d4177e07eca0f6": {
            "num": [12.300330460873825, 191.18423895557396, 3700.4491457004965],
            "den": [1.0, 15.406659990465105, 164.61222971277618, 601.4675118398877],
        },
    },
}

_PLANTS: dict[str, tuple[TransferFunction, TransferFunction]] = {}
_REGRESSIONS: dict[str, TransferFunction] = {}


def regression_key(settings: RegressionSettings, bandwidth: float,
                   seed: int = SIGNAL_SEED) -> str:
    """The cache key of an identified Q: a hash of its settings and the input signal's."""
    text = json.dumps({**asdict(settings), "bandwidth": float(bandwidth), "seed": int(seed),
                       "method": REGRESSION_METHOD}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Bumped when :func:`identify_regression` changes, so a cached Q is not reused.
REGRESSION_METHOD = 1


def plant_for(conf: CmpxConf) -> tuple[TransferFunction, TransferFunction, str]:
    """(P, C, source) for this configuration: from :data:`CACHE` when its
    fingerprint matches ("cache"), else identified now on the simulated robot
    ("identified", a few seconds, remembered for the rest of the process)."""
    key = plant_fingerprint(conf)
    if key in _PLANTS:
        return (*_PLANTS[key], "identified")
    if key in CACHE["plant"]:
        entry = CACHE["plant"][key]
        T = TransferFunction.from_dict(entry["closed_loop"])
        C = TransferFunction.from_dict(entry["controller"])
        return plant_from_closed_loop(T, C), C, "cache"
    ident = identify_plant(conf)
    _PLANTS[key] = (ident.plant, ident.controller)
    return ident.plant, ident.controller, "identified"


def regression_for(settings: RegressionSettings, bandwidth: float = 50.0,
                   seed: int = SIGNAL_SEED) -> tuple[TransferFunction, str]:
    """(Q, source): :func:`identify_regression` from :data:`CACHE` ("cache") or
    identified now (about a second) and remembered for the process."""
    key = regression_key(settings, bandwidth, seed)
    if key in CACHE["regression"]:
        return TransferFunction.from_dict(CACHE["regression"][key]), "cache"
    if key not in _REGRESSIONS:
        _REGRESSIONS[key] = identify_regression(settings, bandwidth, seed=seed).tf
    return _REGRESSIONS[key], "identified"


@dataclass(frozen=True)
class Check:
    """The stability check of a configuration's gains (see :func:`check`)."""

    margin: Margin
    alpha_t: float
    beta_t: float
    band: tuple[float, float]
    source: str  # where P and Q came from: "cache" or "identified"

    def warning(self, threshold: float = 1.0) -> str | None:
        """A one-line warning when gamma >= threshold (1: eq 19 as the paper states
        it) or the loop within an epoch is unstable, else None."""
        if self.margin.gamma < threshold and self.margin.epoch_loop_stable:
            return None
        loop = "" if self.margin.epoch_loop_stable else "; the loop within an epoch is unstable"
        return (f"stability (eq 19): gamma = {self.margin.gamma:.3f} >= {threshold:g} at "
                f"{self.margin.omega_peak:.1f} rad/s for alpha_t = {self.alpha_t:g}, "
                f"beta_t = {self.beta_t:g} (band {self.band[0]:g}-{self.band[1]:g} rad/s"
                f"{loop}): the error is not guaranteed to decrease epoch to epoch")


def check(conf: CmpxConf) -> Check:
    """gamma of eq 19 for the configuration's gains (learner.alpha_t, beta_t), with
    Q identified from OUR regression at the configuration's learner settings
    (covariance cap included) and P from :func:`plant_for`."""
    st = _stability_section(conf)
    P, C, p_source = plant_for(conf)
    Q, q_source = regression_for(RegressionSettings.from_conf(conf), st.bandwidth)
    K = learning_gain(conf.learner.alpha_t, conf.learner.beta_t)
    band = (st.band_low, st.band_high)
    source = p_source if p_source == q_source else f"P {p_source}, Q {q_source}"
    return Check(gamma(P, C, K, Q, band), conf.learner.alpha_t, conf.learner.beta_t, band,
                 source)


def stability_margin(conf: CmpxConf) -> float:
    """gamma of eq 19 for the configuration's gains; >= 1 means the criterion is
    not met (see :func:`check` for the frequency, and ``check(conf).warning()``
    for a message to print)."""
    return check(conf).margin.gamma
