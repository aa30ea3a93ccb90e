"""The Q-filter's cutoff designed from the identified P and Q (the robust law).

The rule. With the paper's law the error of epoch i is that of epoch i - 1
times ``r(omega) = |(1 + PC)/(1 + PC + PKQ)|`` (eq 18); the robust law
multiplies it by the gain ``F(omega)`` of the between-epoch zero-phase
Butterworth (:func:`cmpx.stability.lti.configured_ratio`,
:func:`cmpx.qfilter.magnitude`). Pick a target ``rho < 1`` for the configured
ratio ``F r``; at every frequency of the band where ``r > rho`` the filter
must then satisfy ``F(omega) <= rho / r(omega)``, which for
``F = 1/(1 + x^(2n))``, ``x = tan(omega dt/2)/tan(cutoff dt/2)``, is

    cutoff <= (2/dt) atan( tan(omega dt/2) (r(omega)/rho - 1)^(-1/(2n)) ).

The designed cutoff is the smallest of these bounds over the band: the
highest cutoff (the least attenuation of what is to be learned, so the
lowest residual error) whose configured ratio stays <= rho everywhere, with
equality at the binding frequency. No trial run is involved.

``rho`` = :data:`DESIGN_TARGET` = 0.9 leaves 10 % for the models' errors:
the identified T and Q fit 89-92 % of held-out data
(``identification.json``), and a ratio from the models that is 0.9 stays
below 1 if the true loop differs from them by less than about 10 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmpx.stability.lti import TransferFunction, band_grid, convergence_ratio

#: The configured ratio the design aims at, < 1 by a margin for model error.
DESIGN_TARGET = 0.9


@dataclass(frozen=True)
class CutoffDesign:
    """The outcome of :func:`design_cutoff`.

    Attributes
    ----------
    cutoff : float
        The designed cutoff [rad/s]; inf when ``r <= target`` over the whole
        band (no filter needed).
    omega_binding : float
        Where the bound is reached [rad/s] (nan when none binds).
    ratio_at_binding : float
        ``r`` of eq 18 there.
    target, order, dt :
        The design's inputs.
    """

    cutoff: float
    omega_binding: float
    ratio_at_binding: float
    target: float
    order: int
    dt: float


def design_cutoff(P: TransferFunction, C: TransferFunction, K: TransferFunction,
                  Q: TransferFunction, band: tuple[float, float], order: int, dt: float,
                  target: float = DESIGN_TARGET, n: int = 4000) -> CutoffDesign:
    """The highest Q-filter cutoff that keeps the configured ratio <= target over the band.

    Parameters
    ----------
    P, C, K, Q : TransferFunction
        The blocks of the loop (:mod:`cmpx.stability.lti`).
    band : (float, float)
        The band Omega [rad/s].
    order : int
        The Butterworth order of one pass.
    dt : float
        The sampling interval of the filter [s].
    target : float
        rho, in (0, 1).
    n : int
        The size of the band's log grid.

    Returns
    -------
    CutoffDesign
    """
    if not 0 < target < 1:
        raise ValueError(f"target must be in (0, 1), got {target}")
    w = band_grid(band, n)
    r = np.abs(convergence_ratio(w, P, C, K, Q))
    over = r > target
    if not over.any():
        return CutoffDesign(math.inf, math.nan, math.nan, target, order, dt)
    wo, ro = w[over], r[over]
    bound = (2.0 / dt) * np.arctan(np.tan(0.5 * wo * dt) * (ro / target - 1.0) ** (-0.5 / order))
    k = int(np.argmin(bound))
    return CutoffDesign(float(bound[k]), float(wo[k]), float(ro[k]), target, order, dt)
