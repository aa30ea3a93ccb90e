"""Regression of kernel weights: the recursive update of eqs 8-10 / 13-14 and batch fits.

The recursive update is one function for both primitives:

* DMP (eqs 8-10): ``err = f_t / s - w_i``, a per-kernel residual.
* TP (eqs 13-14): ``err = epsilon``, the feedback error of eq 15, the same
  for every kernel of a DOF.

Both update the covariance ``P`` first (eq 9 / 14) and then the weight with
the *new* ``P`` (eq 8 / 13: ``w(t+1) = w(t) + psi P(t+1) e(t)``).
"""

from __future__ import annotations

import numpy as np


def covariance_update(P, psi, forgetting):
    """New covariance of eq 9 / eq 14 (not in place).

    Parameters
    ----------
    P : ndarray, shape (..., N, M)
        Covariances, one per kernel and DOF (dimensionless per unit kernel
        activation).
    psi : ndarray, shape (..., N)
        Kernel activations ``psi_i(s)`` of eq 5 (>= 0, not normalised).
    forgetting : float or ndarray broadcastable to P
        Forgetting factor ``lambda`` in (0, 1].

    Returns
    -------
    ndarray, shape (..., N, M)
        ``P(t+1)``.

    Notes
    -----
    ``P_new = (P - P^2 / (lambda / psi + P)) / lambda`` is, for ``psi > 0``,
    algebraically ``P / (lambda + psi P)``. That form is used because it has
    no ``lambda / psi`` (which blows up as ``psi -> 0``) and no cancellation
    ``P - P^2 / (P + small)`` when ``psi P >> lambda``. Its value at
    ``psi = 0`` is the limit of eq 14, ``P / lambda``: an inactive kernel
    only forgets (its covariance grows by ``1 / lambda`` per step) and, as
    ``psi P(t+1) -> 0``, its weight does not move.
    """
    return P / (forgetting + np.asarray(psi)[..., None] * P)


def recursive_update(w, P, psi, err, forgetting, max_covariance=None):
    """One step of the recursive regression of eqs 8-9 (DMP) / 13-14 (TP), IN PLACE.

    ``P <- P / (lambda + psi P)`` (eq 9 / 14, see :func:`covariance_update`),
    then ``w <- w + psi P err`` with the new ``P`` (eq 8 / 13).

    Parameters
    ----------
    w : ndarray, shape (..., N, M), float
        Weights, modified in place.
    P : ndarray, shape (..., N, M), float
        Covariances (one per kernel and DOF), modified in place.
    psi : ndarray, shape (..., N)
        Kernel activations ``psi_i(s)`` of eq 5 (not normalised). ``psi = 0``
        is allowed and gives the limit of eq 14 (``P / lambda``, ``w`` unchanged).
    err : ndarray, broadcastable to (..., N, M)
        DMP: eq 10's per-kernel residual, shape (..., N, M).
        TP: eq 15's per-DOF error, shape (..., 1, M).
    forgetting : float or ndarray broadcastable to (..., N, M)
        Forgetting factor ``lambda`` in (0, 1]. ``lambda = 1`` together with
        ``psi = 0`` leaves both ``w`` and ``P`` unchanged (used to freeze
        chosen batch elements).
    max_covariance : float or None
        Not in the paper. If given, the new ``P`` is capped at this value
        before it is used in the weight update (a guard against covariance
        windup of long-inactive kernels, see ``TorquePrimitive``).

    Returns
    -------
    w, P : ndarray, shape (..., N, M)
        The same arrays, updated.
    """
    psi_ = np.asarray(psi)[..., None]
    P /= forgetting + psi_ * P
    if max_covariance is not None:
        np.minimum(P, max_covariance, out=P)
    w += psi_ * P * err
    return w, P


def weighted_least_squares(psi, target):
    """Locally weighted regression: one weighted least-squares fit per kernel.

    Parameters
    ----------
    psi : ndarray, shape (T, N)
        Kernel activations of eq 5 at the T samples.
    target : ndarray, shape (..., T, M)
        Values to fit, M DOFs, in their own unit (e.g. ``f_t / s`` of eq 7,
        or torques [Nm]).

    Returns
    -------
    w : ndarray, shape (..., N, M)
        Weights, in the unit of ``target``. A kernel with no support (all
        ``psi = 0``) gets weight 0.

    Notes
    -----
    ``w_i = sum_j psi_i(s_j) y_j / sum_j psi_i(s_j)`` minimises
    ``sum_j psi_i(s_j) (y_j - w_i)^2``; it is the exact (lambda = 1,
    uninformative prior) limit of the recursive update with the residual
    of eq 10.
    """
    num = np.einsum("tn,...tm->...nm", psi, target)
    den = psi.sum(axis=0)[:, None]
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def global_least_squares(features, target, ridge=1e-10):
    """Least-squares weights of a linear model ``target_j = sum_i features_ji w_i``.

    All kernels are fitted together, so the fitted model (normalised-kernel
    blend) reproduces the samples, rather than each kernel fitting a local
    average. A small ridge (relative to the mean diagonal of
    ``features^T features``) keeps kernels with little support finite.

    Parameters
    ----------
    features : ndarray, shape (T, N)
        Features at the T samples, e.g. the normalised kernels of eq 12 (or
        of eq 4, times ``s``).
    target : ndarray, shape (..., T, M)
        Values to fit, M DOFs, in their own unit.
    ridge : float
        Ridge, relative to the mean diagonal of ``features^T features``.

    Returns
    -------
    w : ndarray, shape (..., N, M)
        Weights, in the unit of ``target``.
    """
    gram = features.T @ features
    gram = gram + ridge * np.trace(gram) / gram.shape[0] * np.eye(gram.shape[0])
    rhs = np.einsum("tn,...tm->...nm", features, target)
    return np.linalg.solve(gram, rhs)
