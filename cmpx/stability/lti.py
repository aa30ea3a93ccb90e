"""Continuous-time SISO transfer functions and the criterion of eqs 18-19.

Conventions
-----------
* Coefficients are listed highest power first (scipy's convention).
* Frequencies ``omega`` are in rad/s; ``s = j omega``.
* The blocks of the paper's loop: ``P`` (mechanism, force [N] -> position
  [m]), ``C`` (the controller's PD [N/m]), ``K`` (the learning gains of eq 15
  [N/m]) and ``Q`` (the recursive regression, dimensionless).

Only numpy and scipy; nothing here imports MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TransferFunction:
    """A continuous-time SISO transfer function ``num(s) / den(s)``.

    Improper functions (a PD) may be evaluated; :meth:`simulate` needs a
    proper one.

    Parameters
    ----------
    num, den : tuple of float
        Polynomial coefficients, highest power first. Leading zeros are
        dropped; an empty numerator is 0.

    Raises
    ------
    ValueError
        When the denominator is zero.
    """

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
        """The value at complex frequencies ``s`` (any shape), complex."""
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def freqresp(self, omega) -> np.ndarray:
        """The frequency response.

        Parameters
        ----------
        omega : array_like
            Frequencies [rad/s].

        Returns
        -------
        ndarray, complex, shape of ``omega``
            The value at ``s = j omega``.
        """
        return self(1j * np.asarray(omega, dtype=float))

    def monic(self) -> TransferFunction:
        """The same function with the denominator's leading coefficient 1."""
        lead = self.den[0]
        return TransferFunction(np.divide(self.num, lead), np.divide(self.den, lead))

    @property
    def poles(self) -> np.ndarray:
        """The roots of the denominator, complex, shape (order,)."""
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        """The roots of the numerator, complex."""
        return np.roots(self.num)

    @property
    def dc_gain(self) -> float:
        """``num(0) / den(0)`` (inf for a pole at the origin)."""
        return float(self.num[-1] / self.den[-1]) if self.den[-1] != 0 else math.inf

    @property
    def order(self) -> int:
        """The degree of the denominator."""
        return len(self.den) - 1

    @property
    def is_stable(self) -> bool:
        """True when every pole lies in the open left half plane."""
        return bool(np.all(self.poles.real < 0))

    def simulate(self, u: np.ndarray, dt: float) -> np.ndarray:
        """The response to a sampled input, held over each sample, from rest.

        Parameters
        ----------
        u : ndarray, shape (n,) or (n, R)
            The input, one column per realisation.
        dt : float
            The sampling interval [s].

        Returns
        -------
        ndarray, shape of ``u``
            The output at the sampling instants (exact zero-order-hold
            discretisation, :func:`zoh_discretize`).
        """
        numd, dend = zoh_discretize(self, dt)
        from scipy import signal  # imported when needed: ~0.3 s

        return signal.lfilter(numd, dend, np.asarray(u, dtype=float), axis=0)

    def to_dict(self) -> dict[str, list[float]]:
        """``{"num": [...], "den": [...]}``, for JSON."""
        return {"num": list(self.num), "den": list(self.den)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransferFunction:
        """The inverse of :meth:`to_dict`.

        Raises
        ------
        KeyError, TypeError, ValueError
            When ``d`` does not hold two lists of finite numbers.
        """
        num, den = (np.asarray(d[k], dtype=float) for k in ("num", "den"))
        if num.ndim != 1 or den.ndim != 1 or not (np.isfinite(num).all()
                                                  and np.isfinite(den).all()):
            raise ValueError(f"not a transfer function: {d!r}")
        return cls(tuple(num), tuple(den))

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


def zoh_discretize(tf: TransferFunction, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold discretisation of a proper transfer function.

    Parameters
    ----------
    tf : TransferFunction
        Proper (degree of ``num`` <= degree of ``den``).
    dt : float
        The sampling interval [s].

    Returns
    -------
    num_z, den_z : ndarray, shape (order + 1,)
        Coefficients in ``z^-1`` for :func:`scipy.signal.lfilter`
        (``den_z[0] = 1``): :func:`scipy.signal.cont2discrete` of a scaled
        controllable canonical realisation, back to a transfer function by
        :func:`scipy.signal.ss2tf`.

    Raises
    ------
    ValueError
        For an improper transfer function.
    """
    den = np.asarray(tf.den, dtype=float)
    n = len(den) - 1
    if len(tf.num) > n + 1:
        raise ValueError(f"improper transfer function {tf}")
    if n == 0:  # a static gain
        return np.array([tf.num[-1] / den[0]]), np.array([1.0])
    from scipy import signal  # imported when needed: ~0.3 s

    a = den / den[0]
    b = np.zeros(n + 1)
    b[n + 1 - len(tf.num):] = np.asarray(tf.num) / den[0]
    # The controllable canonical form scaled by diag(rho^-k), rho a bound on the
    # poles' magnitude, so that every entry is ~rho: the realisation
    # cont2discrete would build itself (tf2ss) is unscaled, and the
    # coefficients it returns differ in the last digits, which the
    # output-error fits of :mod:`cmpx.stability.fit` amplify.
    rho = max(max(abs(a[k]) ** (1.0 / k) for k in range(1, n + 1)), 1e-12)
    scale = rho ** -np.arange(n)
    A = np.zeros((n, n))
    A[0, :] = -a[1:] * scale
    A[1:, :-1] = np.eye(n - 1) * rho
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = ((b[1:] - b[0] * a[1:]) * scale)[None, :]
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, np.array([[b[0]]])), dt, method="zoh")
    num_z, den_z = signal.ss2tf(Ad, Bd, Cd, Dd)
    return np.ravel(num_z), np.asarray(den_z, dtype=float)


def pd_controller(kp: float, kd: float) -> TransferFunction:
    """The controller's PD on one axis, ``C(s) = K_p + K_d s`` [N/m].

    Parameters
    ----------
    kp : float
        Stiffness ``K_p`` [N/m].
    kd : float
        Damping ``K_d`` [N s/m].
    """
    return TransferFunction((kd, kp), (1.0,))


def learning_gain(alpha_t: float, beta_t: float) -> TransferFunction:
    """The gains of eq 15 on the position error, ``K(s) = alpha_t + beta_t s``.

    Parameters
    ----------
    alpha_t : float
        The gain on the position error [N/m].
    beta_t : float
        The gain on its rate [N s/m].
    """
    return TransferFunction((beta_t, alpha_t), (1.0,))


def _polynomial(C: TransferFunction) -> np.ndarray:
    if len(C.den) != 1:
        raise ValueError("C must be a polynomial (a PD)")
    return np.asarray(C.num) / C.den[0]


def plant_from_closed_loop(T: TransferFunction, C: TransferFunction) -> TransferFunction:
    """The mechanism from the closed loop: ``P = T / (1 - C T)``.

    Parameters
    ----------
    T : TransferFunction
        The closed loop ``T = P / (1 + P C)``.
    C : TransferFunction
        A polynomial (a PD).

    Returns
    -------
    TransferFunction
        P, monic denominator.
    """
    c = _polynomial(C)
    return TransferFunction(T.num, tuple(np.polysub(T.den, np.polymul(T.num, c)))).monic()


def closed_loop(P: TransferFunction, C: TransferFunction) -> TransferFunction:
    """The loop closed by a polynomial controller: ``T = P / (1 + P C)``.

    Parameters
    ----------
    P : TransferFunction
        The mechanism.
    C : TransferFunction
        A polynomial (a PD).

    Returns
    -------
    TransferFunction
        T, monic denominator.
    """
    c = _polynomial(C)
    return TransferFunction(P.num, tuple(np.polyadd(P.den, np.polymul(P.num, c)))).monic()


def convergence_ratio(omega, P: TransferFunction, C: TransferFunction, K: TransferFunction,
                      Q: TransferFunction) -> np.ndarray:
    """``E_i / E_{i-1}`` of eq 18, ``(1 + PC) / (1 + PC + PKQ)``.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s].
    P, C, K, Q : TransferFunction
        The blocks of the loop (module docstring).

    Returns
    -------
    ndarray, complex, shape of ``omega``
        The ratio at ``s = j omega``.
    """
    s = 1j * np.asarray(omega, dtype=float)
    # Written as 1/(1 + PKQ/(1 + PC)), the same, so that K = 0 gives exactly 1.
    return 1.0 / (1.0 + P(s) * K(s) * Q(s) / (1.0 + P(s) * C(s)))


def ratio_from_closed_loop(T_values: np.ndarray, omega: np.ndarray, K: TransferFunction,
                           Q: TransferFunction) -> np.ndarray:
    """Eq 18 written with the closed loop ``T = P/(1 + PC)``: ``1 / (1 + T K Q)``.

    Parameters
    ----------
    T_values : ndarray, complex, shape (m,)
        T at ``j omega`` (e.g. a measured frequency response).
    omega : ndarray, shape (m,)
        Their frequencies [rad/s].
    K, Q : TransferFunction
        The learning gain and the regression.

    Returns
    -------
    ndarray, complex, shape (m,)
    """
    return 1.0 / (1.0 + np.asarray(T_values) * K.freqresp(omega) * Q.freqresp(omega))


def band_grid(band: tuple[float, float], n: int = 4000) -> np.ndarray:
    """Log-spaced frequencies over a band.

    Parameters
    ----------
    band : (float, float)
        ``(low, high)`` [rad/s], ``0 < low < high``.
    n : int
        The number of frequencies.

    Returns
    -------
    ndarray, shape (n,)
        [rad/s], from ``low`` to ``high``.
    """
    lo, hi = float(band[0]), float(band[1])
    if not 0 < lo < hi:
        raise ValueError(f"band must be 0 < low < high, got {band}")
    return np.logspace(np.log10(lo), np.log10(hi), n)


@dataclass(frozen=True)
class Margin:
    """gamma of eq 19 over a band.

    Attributes
    ----------
    gamma : float
        The supremum of ``|E_i / E_{i-1}|`` over the band.
    omega_peak : float
        Where it is reached [rad/s].
    epoch_loop_stable : bool
        Whether the loop within one epoch (the poles of
        ``P / (1 + PC + PKQ)``, :func:`epoch_loop_poles`) is stable, which
        eq 19's reading assumes.
    """

    gamma: float
    omega_peak: float
    epoch_loop_stable: bool

    @property
    def converges(self) -> bool:
        """gamma < 1 and the loop within one epoch is stable."""
        return self.gamma < 1.0 and self.epoch_loop_stable


def configured_ratio(omega, P: TransferFunction, C: TransferFunction, K: TransferFunction,
                     Q: TransferFunction, filter_gain: Callable | None = None) -> np.ndarray:
    """The epoch-to-epoch ratio of the law a configuration selects.

    With a between-epoch filter F on the learned TP (the robust law,
    :mod:`cmpx.qfilter`) epoch i starts from ``F U'_{i-1}`` and eq 17
    becomes ``U'_i = F U'_{i-1} + K Q E_i``. Eliminating ``U'`` as for eq 18::

        E_i = F (1 + PC)/(1 + PC + PKQ) E_{i-1} + (1 - F) R/(1 + PC + PKQ)

    so the ratio is F times that of eq 18 (Bristow et al.'s ``Q (1 - L P)``)
    and the second term, zero for F = 1, is the error the filter leaves.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s].
    P, C, K, Q : TransferFunction
        The blocks of the loop (module docstring).
    filter_gain : callable or None
        ``omega -> F(j omega)`` (complex or real, shape of ``omega``); None:
        F = 1, the paper's law, and the result is :func:`convergence_ratio`.

    Returns
    -------
    ndarray, complex, shape of ``omega``
    """
    ratio = convergence_ratio(omega, P, C, K, Q)
    return ratio if filter_gain is None else filter_gain(np.asarray(omega, dtype=float)) * ratio


def gamma(P: TransferFunction, C: TransferFunction, K: TransferFunction, Q: TransferFunction,
          band: tuple[float, float], n: int = 4000,
          filter_gain: Callable | None = None) -> Margin:
    """gamma of eq 19: ``sup |(1 + PC) / (1 + PC + PKQ)|`` over the band.

    Parameters
    ----------
    P, C, K, Q : TransferFunction
        The blocks of the loop.
    band : (float, float)
        The band Omega, ``(low, high)`` [rad/s].
    n : int
        The size of the log grid; the maximum found on it is refined by a
        bounded scalar search between its neighbours.
    filter_gain : callable or None
        A between-epoch filter (:func:`configured_ratio`); None: eq 18 itself.

    Returns
    -------
    Margin
    """
    def ratio(x):
        return np.abs(configured_ratio(x, P, C, K, Q, filter_gain))

    w = band_grid(band, n)
    mag = ratio(w)
    k = int(np.argmax(mag))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, n - 1)]
    stable = epoch_loop_stable(P, C, K, Q)
    if hi > lo:
        from scipy import optimize  # imported when needed: a learning command's check may not
        res = optimize.minimize_scalar(lambda x: -ratio(np.array([x]))[0],
                                       bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-6 * hi})
        if -res.fun > mag[k]:
            return Margin(float(-res.fun), float(res.x), stable)
    return Margin(float(mag[k]), float(w[k]), stable)


def epoch_loop_poles(P: TransferFunction, C: TransferFunction, K: TransferFunction,
                     Q: TransferFunction) -> np.ndarray:
    """The poles of the loop closed within one epoch by the controller and the update.

    Parameters
    ----------
    P, Q : TransferFunction
        The mechanism and the regression.
    C, K : TransferFunction
        Polynomials (the PD and the gains of eq 15).

    Returns
    -------
    ndarray, complex
        The roots of ``D_P D_Q + N_P N_C D_Q + N_P N_K N_Q``.
    """
    c, k = _polynomial(C), _polynomial(K)
    char = np.polyadd(np.polymul(np.polyadd(P.den, np.polymul(P.num, c)), Q.den),
                      np.polymul(np.polymul(P.num, k), Q.num))
    return np.roots(np.trim_zeros(char, "f"))


def epoch_loop_stable(P: TransferFunction, C: TransferFunction, K: TransferFunction,
                      Q: TransferFunction) -> bool:
    """True when every pole of :func:`epoch_loop_poles` lies in the left half plane."""
    return bool(np.all(epoch_loop_poles(P, C, K, Q).real < 0))
