"""The Q-filter of robust iterative learning control, applied to a torque primitive.

With the paper's law the TP learned in epoch i is the next epoch's starting
TP. The robust law (``configs/learner/robust.yaml``) low-pass filters it in
between, ``u_{i+1} = F[u_i]`` (Bristow, Tharayil & Alleyne, "A survey of
iterative learning control", IEEE Control Systems Magazine 26(3), 2006: the
update ``u_{k+1} = Q(u_k + L e_k)`` converges monotonically if
``|Q(j omega)(1 - L P)(j omega)| < 1`` at every frequency). Here ``F`` plays
the role of their Q: in this project Q names the paper's regression (eq 17).

F is a Butterworth low-pass of order ``n`` run forwards and backwards over the
epoch's time grid (:func:`scipy.signal.sosfiltfilt`): zero phase, magnitude
``|H|^2``. The TP is a blend of N kernels on the phase (eq 12), so filtering
it means: evaluate it on the epoch's steps, filter that torque in time, and
refit the weights by least squares through the normalised kernels
(:func:`cmpx.primitives.regression.global_least_squares`). A torque already in
the kernels' span and well below the cutoff comes back unchanged.

Only numpy and scipy; nothing here imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmpx.primitives.regression import global_least_squares


def nyquist(dt: float) -> float:
    """The Nyquist frequency [rad/s] of a sampling interval ``dt`` [s], ``pi / dt``."""
    return math.pi / dt


def magnitude(omega, cutoff: float, order: int, dt: float) -> np.ndarray:
    """``|H(e^{j omega dt})|^2``: the gain of the forward-backward filter.

    scipy's digital Butterworth is the bilinear transform of the analogue one
    with the cutoff pre-warped, so its squared magnitude is, exactly,
    ``1 / (1 + (tan(omega dt / 2) / tan(cutoff dt / 2))^(2 n))``; well below
    the Nyquist frequency this is the analogue ``1 / (1 + (omega/cutoff)^(2n))``.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s], in [0, Nyquist).
    cutoff : float
        The -3 dB frequency of one pass [rad/s] (-6 dB of the two passes).
    order : int
        The Butterworth order n of one pass.
    dt : float
        The sampling interval [s].

    Returns
    -------
    ndarray, shape of ``omega``
        In (0, 1], real: the filter has no phase.
    """
    x = np.tan(0.5 * np.asarray(omega, dtype=float) * dt) / math.tan(0.5 * cutoff * dt)
    return 1.0 / (1.0 + x ** (2 * order))


def _sos(cutoff: float, order: int, dt: float) -> np.ndarray:
    from scipy import signal  # imported when needed: ~0.3 s

    if not 0 < cutoff < nyquist(dt):
        raise ValueError(f"cutoff must be in (0, {nyquist(dt):g}) rad/s, got {cutoff}")
    return signal.butter(order, cutoff / nyquist(dt), btype="low", output="sos")


def zero_phase_lowpass(x: np.ndarray, cutoff: float, order: int, dt: float,
                       axis: int = -1) -> np.ndarray:
    """Forward-backward Butterworth low-pass of a sampled signal.

    Parameters
    ----------
    x : ndarray, shape (..., T, ...)
        The signal, sampled every ``dt`` along ``axis`` (T >= 2).
    cutoff : float
        [rad/s], in (0, pi/dt).
    order : int
        Of one pass (>= 1).
    dt : float
        [s].
    axis : int
        The time axis.

    Returns
    -------
    ndarray, shape of ``x``
        Filtered with zero phase and gain :func:`magnitude`. Both ends are
        extended by the signal's odd reflection about its end value (scipy's
        ``padtype="odd"``) over as many samples as there are, so that a slow
        signal keeps its end values and slopes.
    """
    from scipy import signal

    x = np.asarray(x, dtype=float)
    n = x.shape[axis]
    return signal.sosfiltfilt(_sos(cutoff, order, dt), x, axis=axis, padtype="odd",
                              padlen=n - 1)


@dataclass(frozen=True)
class QFilter:
    """The between-epoch Q-filter of a TP: filter in time, refit onto the kernels.

    Parameters
    ----------
    cutoff : float
        [rad/s] (``learner.q_filter_cutoff``).
    order : int
        Of one pass (``learner.q_filter_order``).
    dt : float
        The epoch's timestep [s].
    features : ndarray, shape (T, N)
        The normalised kernels of eq 12 at the epoch's T steps
        (:meth:`cmpx.primitives.PhaseKernels.normalized` of the phase).
    """

    cutoff: float
    order: int
    dt: float
    features: np.ndarray

    def torque(self, weights: np.ndarray) -> np.ndarray:
        """The TPs on the epoch's steps: ``tau_f`` of eq 12, shape (B, T, M) [Nm],
        from weights (B, N, M) [Nm]."""
        return np.einsum("tn,bnm->btm", self.features, np.asarray(weights, dtype=float))

    def apply(self, weights: np.ndarray) -> np.ndarray:
        """F[TP]: the TPs filtered in time and refitted onto the kernels.

        Parameters
        ----------
        weights : ndarray, shape (B, N, M)
            [Nm].

        Returns
        -------
        ndarray, shape (B, N, M)
            The filtered TPs' weights [Nm] (a new array).
        """
        tau = zero_phase_lowpass(self.torque(weights), self.cutoff, self.order, self.dt,
                                 axis=1)
        return global_least_squares(self.features, tau)
