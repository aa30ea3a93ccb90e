"""PI^BB: black-box policy improvement by reward-weighted averaging.

Stulp & Sigaud (2012) reduce PI^2 to a black-box optimiser of a parameter
vector theta (here a torque primitive's weights, eq 12, flattened): every
update samples K vectors from a Gaussian, runs them, turns their costs into
weights and moves the Gaussian there.

With the K samples theta_k ~ N(theta, Sigma) and their costs J_k:

* weights (PI^2's soft-max over normalised costs, eliteness h)::

      P_k = exp(-h (J_k - min J) / (max J - min J)),   P_k <- P_k / sum P

* the mean by reward-weighted averaging::

      theta' = sum_k P_k theta_k

* the covariance adapted the same way, around the old mean (as CMA-ES's
  rank-mu update does), low-pass filtered with rate c and bounded::

      Sigma_est = sum_k P_k (theta_k - theta)(theta_k - theta)^T
      Sigma'    = (1 - c) Sigma + c Sigma_est

Only the diagonal of Sigma is adapted: with K of a few dozen samples in a
175-dimensional space a full reward-weighted estimate has rank < K and
would stop all exploration outside the span of the last samples. Each
variance is bounded below by ``min_relative_variance`` times the largest
one, against the premature convergence of plain reward-weighted averaging
(the lower bound Stulp & Sigaud recommend), and above by the initial
sigma0^2. Without the upper bound the two feed each other: with a high
eliteness the estimate of a variance is nearly one sample's squared
deviation, a chi-square draw, so the largest of 175 of them grows from
update to update and the lower bound lifts every other variance with it;
on the peg-in-hole task the exploration then grew until the mean walked
away (hole 0, seed 0: the best e_p 46 after 9 updates, the population's
median above 300 after 30).

Pure numpy; :class:`PiBB` keeps the state of one optimisation.
"""

from __future__ import annotations

import numpy as np


def cost_weights(costs: np.ndarray, eliteness: float) -> np.ndarray:
    """PI^2's weights of K costs: ``exp(-h (J - min J) / (max J - min J))``, normalised.

    Parameters
    ----------
    costs : ndarray, shape (K,)
        Finite costs; lower is better.
    eliteness : float
        h > 0; the larger, the more the best samples dominate.

    Returns
    -------
    ndarray, shape (K,)
        Non-negative, summing to 1; uniform when every cost is equal.
    """
    costs = np.asarray(costs, dtype=float)
    span = costs.max() - costs.min()
    if not span > 0:
        return np.full(len(costs), 1.0 / len(costs))
    w = np.exp(-eliteness * (costs - costs.min()) / span)
    return w / w.sum()


class PiBB:
    """One PI^BB optimisation with an ask/tell interface.

    Parameters
    ----------
    mean : ndarray, shape (D,)
        The initial mean theta.
    sigma0 : float
        The initial standard deviation of every coordinate (Sigma = sigma0^2 I).
    population : int
        K, the samples per update (>= 2).
    rng : numpy.random.Generator
        The source of the samples.
    eliteness : float
        h of :func:`cost_weights`.
    covariance_rate : float
        c in (0, 1]: 1 takes the reward-weighted estimate as it is.
    min_relative_variance : float
        Lower bound on each variance, relative to the largest one, in [0, 1].

    Attributes
    ----------
    mean : ndarray, shape (D,)
    variance : ndarray, shape (D,)
        The diagonal of Sigma, each in [min_relative_variance * its largest,
        sigma0^2].
    """

    def __init__(self, mean: np.ndarray, sigma0: float, population: int,
                 rng: np.random.Generator, eliteness: float = 10.0,
                 covariance_rate: float = 1.0, min_relative_variance: float = 0.01):
        if population < 2:
            raise ValueError(f"population must be >= 2, got {population}")
        if not (np.isfinite(sigma0) and sigma0 > 0):
            raise ValueError(f"sigma0 must be > 0, got {sigma0}")
        self.mean = np.array(mean, dtype=float).ravel()
        self.max_variance = float(sigma0) ** 2
        self.variance = np.full(self.mean.size, self.max_variance)
        self.population = int(population)
        self.rng = rng
        self.eliteness = float(eliteness)
        self.covariance_rate = float(covariance_rate)
        self.min_relative_variance = float(min_relative_variance)

    def ask(self) -> np.ndarray:
        """K samples of N(mean, diag(variance)), shape (K, D)."""
        z = self.rng.standard_normal((self.population, self.mean.size))
        return self.mean + z * np.sqrt(self.variance)

    def tell(self, samples: np.ndarray, costs: np.ndarray) -> None:
        """Update the mean and the variances from the samples' costs.

        Parameters
        ----------
        samples : ndarray, shape (K, D)
            What :meth:`ask` returned.
        costs : ndarray, shape (K,)
            Their costs, finite.
        """
        samples = np.asarray(samples, dtype=float)
        p = cost_weights(costs, self.eliteness)
        deviation = samples - self.mean
        estimate = p @ (deviation * deviation)
        self.mean = p @ samples
        c = self.covariance_rate
        variance = (1.0 - c) * self.variance + c * estimate
        variance = np.minimum(variance, self.max_variance)
        self.variance = np.maximum(variance, self.min_relative_variance * variance.max())
