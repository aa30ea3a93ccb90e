"""The optimisers ``rl.method`` names, each built from the ``rl`` section.

Each function here is an entry of :data:`cmpx.registry.RL_METHODS`:
``(rl, mean, rng) -> optimiser``, the optimiser's ``ask()`` giving a
generation's samples (K, D) and ``tell(samples, costs)`` taking their costs
(K,). A method of your own is a function of the same signature, named by
``rl.method=<module>:<function>``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cmpx.rl.cmaes import CmaEs
from cmpx.rl.pibb import PiBB

if TYPE_CHECKING:
    from cmpx.config import RlConf


def cmaes(rl: RlConf, mean: np.ndarray, rng: np.random.Generator) -> CmaEs:
    """CMA-ES (pycma) at ``mean`` (D,) [Nm], ``rl.sigma0`` and ``rl.population``.

    Parameters
    ----------
    rl : RlConf
        The config's ``rl`` section.
    mean : ndarray, shape (D,)
        The initial mean: a TP's weights flattened [Nm].
    rng : numpy.random.Generator
        The optimisation's own random stream.

    Returns
    -------
    CmaEs
    """
    return CmaEs(mean, rl.sigma0, rl.population, rng)


def pibb(rl: RlConf, mean: np.ndarray, rng: np.random.Generator) -> PiBB:
    """PI^BB at ``mean`` (D,) [Nm], with ``rl``'s sigma0, population and
    ``pibb_*`` settings (parameters as :func:`cmaes`).

    Returns
    -------
    PiBB
    """
    return PiBB(mean, rl.sigma0, rl.population, rng,
                eliteness=rl.pibb_eliteness, covariance_rate=rl.pibb_covariance_rate,
                min_relative_variance=rl.pibb_min_relative_variance)
