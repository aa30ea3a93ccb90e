"""Black-box search for torque primitives, many holes at once, by rollouts alone.

Each hole (an *instance*) has its own optimiser (CMA-ES or PI^BB) over its TP
weights flattened to a vector of N x M = 175 values [Nm]. Rollout 1 executes
the initial TP (zero, or a generalizer's estimate), as ILC's first epoch
does. Then, generation by generation, every hole still searching asks its
optimiser for ``rl.population`` samples, all holes' samples run as one batch
(:func:`cmpx.rl.rollouts.run_rollouts`) and each optimiser is told its
samples' e_p (eq 21) as their costs. A hole stops when the next generation
would take it past ``rl.budget`` rollouts, or, with ``rl.stop_at_e_c``, at
its first rollout with e_p <= ``learner.e_c``.

The rollouts to e_c are counted by the learner's rule
(:func:`cmpx.convergence.epochs_to_threshold`) over the rollouts in the
order they were numbered, so a count is comparable with ILC's epochs: one
rollout is one execution on the robot. Within a generation the samples are
numbered in the order the optimiser returned them, so the count is exact up
to the order inside the last generation (the whole generation has run).

A failed (diverged) simulation never meets e_c; its optimiser sees it as
the generation's worst cost (twice the largest finite e_p), so that it is
ranked last without an infinite cost in PI^BB's normalisation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cmpx.convergence import epochs_to_threshold
from cmpx.learner import Setup
from cmpx.rl.cmaes import CmaEs
from cmpx.rl.pibb import PiBB
from cmpx.rl.rollouts import run_rollouts

#: Stream id of the optimisers' samples (with the seed and the hole).
_SEARCH_STREAM = 0x5EA7


@dataclass
class Generation:
    """One generation of one hole, for the output writers.

    Attributes
    ----------
    hole : int
    generation : int
        0 for the first execution of the initial TP, then 1, 2, ...
    rollouts : ndarray of int, shape (K,)
        The rollouts' numbers (1-based, per hole).
    e_p : ndarray, shape (K,)
        eq 21 [m, summed over steps]; NaN where the simulation failed.
    best_so_far : ndarray, shape (K,)
        The lowest e_p of the hole's rollouts up to each of these.
    """

    hole: int
    generation: int
    rollouts: np.ndarray
    e_p: np.ndarray
    best_so_far: np.ndarray


@dataclass
class SearchResult:
    """The outcome of one hole's search.

    Attributes
    ----------
    hole : int
    rollouts : int
        The rollouts run (at most ``rl.budget``).
    rollouts_to_e_c : int or None
        The number of the first rollout with e_p <= e_c; None if none met it.
    best_e_p : float
        The lowest e_p of any rollout [m, summed over steps].
    best_weights : ndarray, shape (N, M)
        The TP of that rollout [Nm].
    e_p : list of float
        Every rollout's e_p in order (NaN: failed).
    failed : int
        How many rollouts' simulations failed.
    """

    hole: int
    rollouts: int
    rollouts_to_e_c: int | None
    best_e_p: float
    best_weights: np.ndarray
    e_p: list[float] = field(default_factory=list)
    failed: int = 0

    @property
    def converged(self) -> bool:
        return self.rollouts_to_e_c is not None


def make_optimizer(setup: Setup, initial: np.ndarray, rng: np.random.Generator):
    """The optimiser ``rl.method`` names, its mean at ``initial`` (N, M) flattened."""
    rc = setup.conf.rl
    if rc.method == "cmaes":
        return CmaEs(initial.ravel(), rc.sigma0, rc.population, rng)
    return PiBB(initial.ravel(), rc.sigma0, rc.population, rng,
                eliteness=rc.pibb_eliteness, covariance_rate=rc.pibb_covariance_rate,
                min_relative_variance=rc.pibb_min_relative_variance)


def search(setup: Setup, holes: list[int], initial: np.ndarray,
           on_generation: Callable[[list[Generation]], None] | None = None
           ) -> list[SearchResult]:
    """Optimise the TPs of some holes by rollouts, all holes in one batch per generation.

    Parameters
    ----------
    setup : Setup
        The learner's scene, references, gains and noise; ``setup.conf.rl``
        the method, budget, population and sigma0, ``learner.e_c`` the threshold.
    holes : list of int, length n
        Indices into ``task.holes``, each once.
    initial : ndarray, shape (n, N, M)
        The initial TPs [Nm] (the optimisers' initial means).
    on_generation : callable, optional
        Called after every batch with one :class:`Generation` per hole in it.

    Returns
    -------
    list of SearchResult, length n
        In the order of ``holes``.
    """
    rc = setup.conf.rl
    holes = [int(h) for h in holes]
    # cmpx rl runs one duration: every hole's threshold is the same (scaled by
    # its steps when that duration is not the nominal one, as the learner's)
    e_c = float(setup.e_c_of(holes[:1])[0]) if holes else setup.conf.learner.e_c
    n = len(holes)
    shape = initial.shape[1:]
    initial = np.asarray(initial, dtype=float)
    e_p: list[list[float]] = [[] for _ in range(n)]
    best = [np.inf] * n
    best_w = [initial[k].copy() for k in range(n)]
    optimizers = [make_optimizer(setup, initial[k],
                                 np.random.default_rng([setup.conf.seed, h, _SEARCH_STREAM]))
                  for k, h in enumerate(holes)]

    def run(active: list[int], samples: list[np.ndarray], generation: int) -> list[np.ndarray]:
        """Execute each active hole's samples (K_k, D) in one batch; their e_p per hole."""
        counts = [len(s) for s in samples]
        numbers = [len(e_p[k]) + 1 + i for k, c in zip(active, counts, strict=True)
                   for i in range(c)]
        batch_holes = [holes[k] for k, c in zip(active, counts, strict=True) for _ in range(c)]
        weights = np.concatenate(samples).reshape(-1, *shape)
        out = run_rollouts(setup, batch_holes, weights, numbers).e_p
        split = np.split(out, np.cumsum(counts)[:-1])
        reports = []
        for k, s, costs in zip(active, samples, split, strict=True):
            start = len(e_p[k])
            for i, c in enumerate(costs):
                e_p[k].append(float(c))
                if c < best[k]:  # NaN compares False
                    best[k], best_w[k] = float(c), s[i].reshape(shape).copy()
            so_far = np.fmin.accumulate(np.array(e_p[k]))[start:]
            reports.append(Generation(hole=holes[k], generation=generation,
                                      rollouts=np.arange(start + 1, len(e_p[k]) + 1),
                                      e_p=np.array(costs), best_so_far=so_far))
        if on_generation is not None:
            on_generation(reports)
        return split

    def reached(k: int) -> bool:
        return bool(epochs_to_threshold(e_p[k], e_c)[1])

    run(list(range(n)), [initial[k].reshape(1, -1) for k in range(n)], 0)
    generation = 0
    while True:
        active = [k for k in range(n) if len(e_p[k]) + rc.population <= rc.budget
                  and not (rc.stop_at_e_c and reached(k))]
        if not active:
            break
        generation += 1
        samples = [optimizers[k].ask() for k in active]
        costs = run(active, samples, generation)
        for k, s, c in zip(active, samples, costs, strict=True):
            optimizers[k].tell(s, _ranked_costs(c))

    results = []
    for k in range(n):
        count, met = epochs_to_threshold(e_p[k], e_c)
        results.append(SearchResult(
            hole=holes[k], rollouts=len(e_p[k]), rollouts_to_e_c=int(count) if met else None,
            best_e_p=best[k], best_weights=best_w[k], e_p=e_p[k],
            failed=int(np.isnan(e_p[k]).sum())))
    return results


def _ranked_costs(e_p: np.ndarray) -> np.ndarray:
    """The costs an optimiser is told: e_p, a failed rollout (NaN) as the worst."""
    finite = e_p[np.isfinite(e_p)]
    worst = 2.0 * finite.max() if finite.size else 1.0
    return np.where(np.isfinite(e_p), e_p, worst)
