"""Phase variable (eq 6) and Gaussian kernels (eq 5) shared by DMPs and TPs.

One :class:`PhaseKernels` object describes the phase of a movement and the
kernels laid over it. The DMP (eqs 2-4) and the torque primitive (eq 12) of a
compliant movement primitive use the *same* phase, so they should be built
from the same object (or from equal parameters).

Conventions
-----------
* Phase ``s`` is dimensionless, ``s(0) = 1`` and decays to ``exp(-alpha_s)``
  at ``t = v``: closed form of eq 6, ``v ds/dt = -alpha_s s``.
* Centres ``c_i = exp(-alpha_s (i - 1) / (N - 1))``, ``i = 1..N``: equally
  spaced in time over ``[0, v]``.
* Widths: eq 5 prints one constant ``d`` (= 1 in the paper). On
  ``s in [exp(-2), 1]`` a width of 1 makes every kernel almost flat and
  learning does not converge (variant ``width_d1`` in
  results/deviations/deviations.csv), so by default (``width=None``)
  each kernel gets ``h_i = 1 / (c_{i+1} - c_i)^2``: a kernel has fallen to
  ``exp(-1)`` at its neighbour's centre. The last kernel reuses the previous
  spacing. A float ``width`` gives eq 5's constant ``d`` exactly.
"""

from __future__ import annotations

import numpy as np


class PhaseKernels:
    """Phase of eq 6 and the Gaussian kernels of eq 5.

    Parameters
    ----------
    n_kernels : int
        Number of kernels ``N`` (>= 2). Paper: 25.
    alpha_s : float
        Phase decay constant of eq 6 (> 0). Paper: 2.
    width : float or None
        ``None``: widths tied to the centre spacing,
        ``h_i = 1 / (c_{i+1} - c_i)^2``. A float: the constant ``d`` of
        eq 5 for every kernel (> 0).

    Attributes
    ----------
    centers : ndarray, shape (N,)
        Kernel centres ``c_i`` in phase, decreasing from 1 to ``exp(-alpha_s)``.
    widths : ndarray, shape (N,)
        Kernel widths ``h_i`` (1 / phase^2).

    Raises
    ------
    ValueError
        If ``n_kernels`` is not an integer >= 2, or ``alpha_s`` or ``width``
        is not > 0.
    """

    def __init__(self, n_kernels: int = 25, alpha_s: float = 2.0, width: float | None = None):
        if isinstance(n_kernels, bool) or int(n_kernels) != n_kernels or n_kernels < 2:
            raise ValueError(f"n_kernels must be an integer >= 2, got {n_kernels!r}")
        if not np.isfinite(alpha_s) or alpha_s <= 0:
            raise ValueError(f"alpha_s must be > 0, got {alpha_s!r}")
        if width is not None and (not np.isfinite(width) or width <= 0):
            raise ValueError(f"width must be > 0 (or None), got {width!r}")
        self.n_kernels = int(n_kernels)
        self.alpha_s = float(alpha_s)
        self.width = None if width is None else float(width)
        self.centers = np.exp(-self.alpha_s * np.arange(self.n_kernels) / (self.n_kernels - 1))
        if self.width is None:
            spacing = np.abs(np.diff(self.centers))
            spacing = np.append(spacing, spacing[-1])
            self.widths = 1.0 / spacing**2
        else:
            self.widths = np.full(self.n_kernels, self.width)

    def __repr__(self) -> str:
        return (f"PhaseKernels(n_kernels={self.n_kernels}, alpha_s={self.alpha_s}, "
                f"width={self.width})")

    @property
    def final_phase(self) -> float:
        """Phase at ``t = v``, ``exp(-alpha_s)``: the end of a learned movement."""
        return float(np.exp(-self.alpha_s))

    def phase(self, t, v):
        """Phase ``s(t) = exp(-alpha_s t / v)``, closed form of eq 6.

        Parameters
        ----------
        t : array_like
            Time since the start of the movement [s].
        v : array_like
            Time constant of the movement [s] (the movement's duration);
            broadcast against ``t``.

        Returns
        -------
        s : ndarray, the broadcast shape of ``t`` and ``v``
            Phase (dimensionless); ``s(0) = 1``.
        """
        return np.exp(-self.alpha_s * np.asarray(t, dtype=float) / np.asarray(v, dtype=float))

    def phase_step(self, s, dt, v):
        """Advance the phase by ``dt``: exact discretisation of eq 6.

        Parameters
        ----------
        s : array_like
            Phase now (dimensionless).
        dt : float
            Time step [s].
        v : array_like
            Time constant of the movement [s]; broadcast against ``s``.

        Returns
        -------
        ndarray, the broadcast shape of ``s`` and ``v``
            Phase ``dt`` later.

        Notes
        -----
        Multiplying by ``exp(-alpha_s dt / v)`` keeps a stepped phase equal
        to :meth:`phase` (no Euler drift), so a DMP and a TP stepped in a
        control loop see the same ``s`` as a closed-form rollout.
        """
        return np.asarray(s, dtype=float) * np.exp(-self.alpha_s * dt / np.asarray(v, dtype=float))

    def _log_kernels(self, s):
        s = np.asarray(s, dtype=float)
        return -self.widths * (s[..., None] - self.centers) ** 2

    def kernels(self, s):
        """Gaussian kernels ``psi_i(s) = exp(-h_i (s - c_i)^2)`` of eq 5.

        Parameters
        ----------
        s : array_like, any shape
            Phase (dimensionless).

        Returns
        -------
        psi : ndarray, shape ``s.shape + (N,)``
            Kernel activations, values in (0, 1] (0 where they underflow).
        """
        return np.exp(self._log_kernels(s))

    def normalized(self, s):
        """Normalised kernels ``psi_i(s) / sum_k psi_k(s)`` (the weighting of eqs 4 and 12).

        Parameters
        ----------
        s : array_like, any shape
            Phase (dimensionless).

        Returns
        -------
        ndarray, shape ``s.shape + (N,)``
            Each row sums to 1.

        Notes
        -----
        Computed with the largest exponent subtracted first, so the result
        is finite (sums to 1) even where every kernel underflows, e.g. for
        narrow kernels far past the last centre.
        """
        log_psi = self._log_kernels(s)
        psi = np.exp(log_psi - log_psi.max(axis=-1, keepdims=True))
        return psi / psi.sum(axis=-1, keepdims=True)
