"""The required epochs of TP learning: the one rule every count follows.

A hole's TP is learned at the first epoch whose tracking error e_p (eq 21) is
at or below the threshold e_c (Section III-B). A hole that never meets e_c is
counted at the epochs it ran (``learner.max_epochs``, or fewer when its
simulation failed), so a mean over holes that includes such a hole is a lower
bound; the ``converged`` flag says which holes those are.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def epochs_to_threshold(e_p: ArrayLike, e_c: float) -> tuple[np.ndarray, np.ndarray]:
    """The first epoch (1-based) with e_p <= e_c, per curve.

    Parameters
    ----------
    e_p : array_like, shape (E,) or (H, E)
        e_p of eq 21 [m, summed over the steps of one execution] at epochs
        1..E of one hole, or of H holes. NaN (an epoch not run, or a failed
        simulation) never meets e_c.
    e_c : float
        The threshold [m, the same sum].

    Returns
    -------
    epochs : ndarray of int, shape () or (H,)
        The first epoch with e_p <= e_c; E, the epochs run, where none is.
    converged : ndarray of bool, shape () or (H,)
        Whether any epoch met e_c.

    Raises
    ------
    ValueError
        When a curve has no epoch (E = 0) or ``e_p`` is not 1- or 2-dimensional.
    """
    curves = np.asarray(e_p, dtype=float)
    if curves.ndim not in (1, 2) or curves.shape[-1] == 0:
        raise ValueError(f"e_p must have shape (E,) or (H, E) with E >= 1, got {curves.shape}")
    below = curves <= e_c  # NaN compares False
    converged = below.any(axis=-1)
    epochs = np.where(converged, below.argmax(axis=-1) + 1, curves.shape[-1])
    return epochs, converged
