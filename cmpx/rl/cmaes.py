"""CMA-ES through pycma, the reference implementation (``cma.CMAEvolutionStrategy``).

A thin wrapper with the same ask/tell interface as :class:`cmpx.rl.pibb.PiBB`:
samples as one (K, D) array, costs as one (K,) array. It takes care of
what a run needs from pycma and does not get by default:

* its own random stream: pycma draws from numpy's global generator unless
  given ``randn``; here each optimisation draws from its own
  :class:`numpy.random.Generator`, so an instance's numbers do not depend on
  the others optimised next to it;
* no files and no console output (pycma writes ``outcmaes/`` and prints by
  default);
* no stop of its own: the caller's budget of rollouts decides (pycma's
  termination criteria are not consulted).
"""

from __future__ import annotations

import numpy as np


class CmaEs:
    """One CMA-ES optimisation with an ask/tell interface.

    Parameters
    ----------
    mean : ndarray, shape (D,)
        The initial mean x0.
    sigma0 : float
        The initial step size (the same in every coordinate).
    population : int
        lambda, the samples per generation (>= 2).
    rng : numpy.random.Generator
        The source of the samples.

    Attributes
    ----------
    es : cma.CMAEvolutionStrategy
        pycma's optimiser.
    """

    def __init__(self, mean: np.ndarray, sigma0: float, population: int,
                 rng: np.random.Generator):
        import cma  # imported on first use: `cmpx --help` and bad input stay fast

        if population < 2:
            raise ValueError(f"population must be >= 2, got {population}")
        if not (np.isfinite(sigma0) and sigma0 > 0):
            raise ValueError(f"sigma0 must be > 0, got {sigma0}")
        self.population = int(population)
        x0 = np.array(mean, dtype=float).ravel()
        options = {
            "popsize": self.population,
            "randn": lambda *shape: rng.standard_normal(shape),
            # NaN: pycma leaves numpy's global generator alone (its samples
            # come from `randn`).
            "seed": float("nan"),
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
        }
        self.es = cma.CMAEvolutionStrategy(x0, float(sigma0), options)

    @property
    def mean(self) -> np.ndarray:
        """The distribution's mean, shape (D,)."""
        return np.array(self.es.mean, dtype=float)

    def ask(self) -> np.ndarray:
        """lambda samples, shape (K, D)."""
        return np.array(self.es.ask(), dtype=float)

    def tell(self, samples: np.ndarray, costs: np.ndarray) -> None:
        """Update the distribution from the samples' costs (finite; lower is better)."""
        self.es.tell(list(np.asarray(samples, dtype=float)),
                     [float(c) for c in np.asarray(costs, dtype=float)])
