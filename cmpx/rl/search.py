"""Black-box search for torque primitives, many holes at once, by rollouts alone.

Each hole (an *instance*) has its own optimiser (CMA-ES or PI^BB, ``rl.method``,
:mod:`cmpx.rl.methods`) over its TP weights flattened to a vector of N x M =
175 values [Nm]. Rollout 1 executes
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

Resuming: a hole's search depends on nothing but its own optimiser (seeded
by the seed and the hole) and its own rollouts' e_p (their noise seeded by
the seed, the hole and the rollout's number), not on the holes that share
its batches. So the generations an interrupted run recorded are *replayed*:
the optimiser is asked for its samples again and told the recorded e_p
instead of running them, which puts it, bit for bit, where it was; the
search then goes on as if it had never stopped.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from cmpx.convergence import epochs_to_threshold
from cmpx.learner import Setup
from cmpx.registry import RL_METHODS
from cmpx.rl.rollouts import run_rollouts

#: Stream id of the optimisers' samples (with the seed and the hole).
_SEARCH_STREAM = 0x5EA7


class ReplayError(ValueError):
    """Recorded generations that this search would not have run (another config's)."""


@dataclass
class Generation:
    """One generation of one hole, for the output writers.

    Attributes
    ----------
    hole : int
    generation : int
        0 for the first execution of the initial TP, then 1, 2, ... (the
        hole's own count: the same for every hole searching).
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
    """The outcome of one hole's search, or where it stands.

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
    finished : bool
        Whether the search of this hole is over (it met e_c, with
        ``rl.stop_at_e_c``, or another generation would exceed the budget);
        False in the results reported between generations of a hole still
        searching.
    """

    hole: int
    rollouts: int
    rollouts_to_e_c: int | None
    best_e_p: float
    best_weights: np.ndarray
    e_p: list[float] = field(default_factory=list)
    failed: int = 0
    finished: bool = True

    @property
    def converged(self) -> bool:
        return self.rollouts_to_e_c is not None


def make_optimizer(setup: Setup, initial: np.ndarray, rng: np.random.Generator):
    """The optimiser ``rl.method`` names (:data:`cmpx.registry.RL_METHODS`), its
    mean at ``initial`` (N, M) flattened."""
    rc = setup.conf.rl
    return RL_METHODS.load(rc.method)(rc, initial.ravel(), rng)


class _HoleSearch:
    """One hole's search: its optimiser, its rollouts' e_p and its best TP.

    Parameters
    ----------
    setup : Setup
    hole : int
        Index into ``task.holes``.
    initial : ndarray, shape (N, M)
        The initial TP [Nm]: generation 0's one rollout and the optimiser's mean.
    e_c : float
        The threshold [m, summed over steps].
    """

    def __init__(self, setup: Setup, hole: int, initial: np.ndarray, e_c: float):
        self.rc = setup.conf.rl
        self.hole = hole
        self.initial = initial
        self.e_c = e_c
        self.e_p: list[float] = []
        self.generations = 0  # generations recorded, generation 0 included
        self.best = np.inf
        self.best_w = initial.copy()
        self.optimizer = make_optimizer(setup, initial, np.random.default_rng(
            [setup.conf.seed, hole, _SEARCH_STREAM]))

    def reached(self) -> bool:
        return bool(epochs_to_threshold(self.e_p, self.e_c)[1]) if self.e_p else False

    def finished(self) -> bool:
        """Whether no further generation runs (generation 0 always does)."""
        if self.generations == 0:
            return False
        return (len(self.e_p) + self.rc.population > self.rc.budget
                or (self.rc.stop_at_e_c and self.reached()))

    def samples(self) -> np.ndarray:
        """The next generation's TPs, (K, N x M) [Nm]: the initial TP, then the optimiser's."""
        if self.generations == 0:
            return self.initial.reshape(1, -1)
        return self.optimizer.ask()

    def record(self, samples: np.ndarray, costs: np.ndarray) -> Generation:
        """Take in one generation's e_p (K,), run or replayed, and tell the optimiser."""
        start = len(self.e_p)
        for i, c in enumerate(costs):
            self.e_p.append(float(c))
            if c < self.best:  # NaN compares False
                self.best, self.best_w = float(c), samples[i].reshape(self.initial.shape).copy()
        if self.generations > 0:
            self.optimizer.tell(samples, _ranked_costs(np.asarray(costs, dtype=float)))
        report = Generation(hole=self.hole, generation=self.generations,
                            rollouts=np.arange(start + 1, len(self.e_p) + 1),
                            e_p=np.array(costs, dtype=float),
                            best_so_far=np.fmin.accumulate(np.array(self.e_p))[start:])
        self.generations += 1
        return report

    def replay(self, generations: Sequence[np.ndarray]) -> None:
        """Put the search where an interrupted run left it, without running anything.

        Parameters
        ----------
        generations : sequence of ndarray
            The e_p [m, summed over steps] of the hole's finished generations
            in order: generation 0's one value, then ``rl.population`` each.

        Raises
        ------
        ReplayError
            A generation of the wrong size, or one the search would not have run.
        """
        for costs in generations:
            if self.finished():
                raise ReplayError(f"hole {self.hole}: generation {self.generations} was "
                                 "recorded, but this search stops before it")
            samples = self.samples()
            if len(costs) != len(samples):
                raise ReplayError(f"hole {self.hole}: generation {self.generations} has "
                                 f"{len(costs)} rollouts, not {len(samples)}")
            self.record(samples, np.asarray(costs, dtype=float))

    def result(self) -> SearchResult:
        count, met = epochs_to_threshold(self.e_p, self.e_c) if self.e_p else (0, False)
        return SearchResult(hole=self.hole, rollouts=len(self.e_p),
                            rollouts_to_e_c=int(count) if met else None, best_e_p=self.best,
                            best_weights=self.best_w.copy(), e_p=list(self.e_p),
                            failed=int(np.isnan(self.e_p).sum()), finished=self.finished())


def search(setup: Setup, holes: list[int], initial: np.ndarray,
           on_generation: Callable[[list[Generation], list[SearchResult]], None] | None = None,
           recorded: Mapping[int, Sequence[np.ndarray]] | None = None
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
        Called after every batch with one :class:`Generation` per hole in it
        and every hole's :class:`SearchResult` so far (``finished`` False
        where its search goes on), and once after the replay of ``recorded``
        (no generations then).
    recorded : mapping of int to sequence of ndarray, optional
        An interrupted run's finished generations per hole (see
        :meth:`_HoleSearch.replay`), replayed instead of run; a hole absent
        starts from generation 0.

    Returns
    -------
    list of SearchResult, length n
        In the order of ``holes``.

    Raises
    ------
    ReplayError
        ``recorded`` is not what this search would have run.
    """
    holes = [int(h) for h in holes]
    # cmpx rl runs one duration: every hole's threshold is the same (scaled by
    # its steps when that duration is not the nominal one, as the learner's)
    e_c = float(setup.e_c_of(holes[:1])[0]) if holes else setup.conf.learner.e_c
    initial = np.asarray(initial, dtype=float)
    states = [_HoleSearch(setup, h, initial[k].copy(), e_c) for k, h in enumerate(holes)]
    if recorded is not None:
        for s in states:
            s.replay(recorded.get(s.hole, ()))
        if on_generation is not None:
            on_generation([], [s.result() for s in states])
    shape = initial.shape[1:]
    while True:
        active = [s for s in states if not s.finished()]
        if not active:
            break
        samples = [s.samples() for s in active]
        counts = [len(x) for x in samples]
        numbers = [len(s.e_p) + 1 + i for s, c in zip(active, counts, strict=True)
                   for i in range(c)]
        batch_holes = [s.hole for s, c in zip(active, counts, strict=True) for _ in range(c)]
        weights = np.concatenate(samples).reshape(-1, *shape)
        out = run_rollouts(setup, batch_holes, weights, numbers).e_p
        split = np.split(out, np.cumsum(counts)[:-1])
        reports = [s.record(x, c) for s, x, c in zip(active, samples, split, strict=True)]
        if on_generation is not None:
            on_generation(reports, [s.result() for s in states])
    return [s.result() for s in states]


def _ranked_costs(e_p: np.ndarray) -> np.ndarray:
    """The costs an optimiser is told: e_p, a failed rollout (NaN) as the worst."""
    finite = e_p[np.isfinite(e_p)]
    worst = 2.0 * finite.max() if finite.size else 1.0
    return np.where(np.isfinite(e_p), e_p, worst)
