"""The paper's three protocols (Figs 4 and 5) on top of the learner.

(a) ``learn``: every selected hole from an empty database (initial TP zero),
    all in one batch.
(b) ``loo``: every selected hole from the generalizer's estimate (eq 23) of
    the *other* holes' TPs learned under (a), all in one batch.
(c) ``expand``: the database starts empty; holes are learned one after the
    other in ``task.order``, each from the estimate of the database so far
    (zero while it is empty), and each converged TP is added (Fig. 2).

Protocols return their results and report every epoch to a recorder; they do
no I/O of their own beyond what the recorder does.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from cmpx.config import spanning_order
from cmpx.database import Database
from cmpx.learner import EpochReport, HoleResult, Setup, learn_holes


class Recorder(Protocol):
    """What a protocol reports to as it runs (cmpx.output.recorder.RunRecorder)."""

    def epoch(self, protocol: str, report: EpochReport) -> None: ...

    def hole_done(self, protocol: str, result: HoleResult, order: int | None = None) -> None:
        ...

    def database(self, db: Database) -> None: ...


def selected_holes(setup: Setup) -> list[int]:
    """The holes to run: ``task.only``, or every hole of ``task.holes``.

    Returns
    -------
    list of int
        Indices into ``task.holes``.
    """
    only = setup.conf.task.only
    return list(range(len(setup.holes))) if only is None else list(only)


def expansion_order(setup: Setup) -> list[int]:
    """Protocol (c)'s learning order.

    Returns
    -------
    list of int
        ``task.order`` (default: :func:`cmpx.config.spanning_order` of the
        selected holes) restricted to ``task.only``; selected holes missing
        from an explicit order go last, by index.
    """
    chosen = selected_holes(setup)
    order = setup.conf.task.order
    if order is None:
        order = spanning_order(setup.holes[chosen].tolist())
        return [chosen[i] for i in order]
    head = [k for k in order if k in chosen]
    return head + [k for k in chosen if k not in head]


def new_database(setup: Setup) -> Database:
    """An empty database H (eq 22) for this run's TPs, its settings in the metadata."""
    c = setup.conf
    return Database(
        n_kernels=c.learner.n_kernels, n_dofs=setup.model.nu, query_dim=2,
        metadata={"task": c.task.name, "kernel_width": c.learner.kernel_width,
                  "alpha_s": c.task.dmp.alpha_s, "controller": c.controller.name,
                  "e_c": c.learner.e_c, "seed": c.seed})


def add_results(setup: Setup, db: Database, results: list[HoleResult], protocol: str) -> None:
    """Add the converged holes' TPs (eq 22: query, w_tau, w_q) to ``db``.

    Parameters
    ----------
    db : Database
        Changed in place.
    results : list of HoleResult
        Holes that did not converge, or failed, are left out.
    protocol : str
        Recorded with each entry.
    """
    for r in results:
        if r.converged and not r.failed:
            db.add(setup.holes[r.hole], r.weights, setup.dmp_weights[r.hole], hole=r.hole,
                   epochs=r.epochs, protocol=protocol)


def generalizer(setup: Setup):
    """The generalizer F of eq 23 that ``database.generalizer`` names, unfitted."""
    from cmpx.database.generalize import make_generalizer  # scikit-learn, on first use

    d = setup.conf.database
    params = {"gpr": {"n_restarts_optimizer": d.gpr_restarts, "random_state": setup.conf.seed},
              "lwr": {"bandwidth": d.lwr_bandwidth}, "mean": {}}[d.generalizer]
    return make_generalizer(d.generalizer, **params)


def zeros(setup: Setup, n: int) -> np.ndarray:
    """n zero TPs, (n, N, M) [Nm]: the initial TP without a database."""
    return np.zeros((n, setup.conf.learner.n_kernels, setup.model.nu))


def learn(setup: Setup, recorder: Recorder, done: dict[int, HoleResult] | None = None,
          db: Database | None = None) -> tuple[list[HoleResult], Database]:
    """Protocol (a): every selected hole from a zero TP, in one batch.

    Each TP enters the database (saved at once) in the epoch its hole
    converges, so a stopped run keeps every TP it learned.

    Parameters
    ----------
    recorder : Recorder
    done : dict of int to HoleResult, optional
        Holes already finished (when resuming).
    db : Database, optional
        The database holding their TPs.

    Returns
    -------
    results : list of HoleResult
        One per selected hole, in index order.
    db : Database
        The learned database H (eq 22).
    """
    done = dict(done or {})
    holes = [k for k in selected_holes(setup) if k not in done]
    db = db if db is not None else new_database(setup)

    def on_epoch(report: EpochReport) -> None:
        recorder.epoch("learn", report)
        for hole, weights in report.learned.items():
            db.add(setup.holes[hole], weights, setup.dmp_weights[hole], hole=int(hole),
                   epochs=int(report.epochs[0]), protocol="learn")
        if report.learned:
            recorder.database(db)

    new = learn_holes(setup, holes, zeros(setup, len(holes)), "zero", on_epoch=on_epoch,
                      on_done=lambda r: recorder.hole_done("learn", r))
    recorder.database(db)
    done.update({r.hole: r for r in new})
    return [done[k] for k in selected_holes(setup)], db


def loo(setup: Setup, recorder: Recorder, db: Database,
        done: dict[int, HoleResult] | None = None) -> list[HoleResult]:
    """Protocol (b): each hole from the estimate (eq 23) of the other holes' TPs.

    Parameters
    ----------
    recorder : Recorder
    db : Database
        Protocol (a)'s TPs; an entry at the hole's own position is left out
        of that hole's estimate.
    done : dict of int to HoleResult, optional
        Holes already finished (when resuming).

    Returns
    -------
    list of HoleResult
        One per selected hole, in index order.
    """
    from cmpx.database.generalize import estimate_initial

    done = dict(done or {})
    holes = [k for k in selected_holes(setup) if k not in done]
    name = setup.conf.database.generalizer
    initial = zeros(setup, len(holes))
    for i, k in enumerate(holes):
        others = db.subset([j for j in range(len(db))
                            if not np.allclose(db.queries[j], setup.holes[k])])
        if len(others):
            initial[i] = estimate_initial(others, setup.holes[k], generalizer(setup)).w_tau
    new = learn_holes(setup, holes, initial, name if len(db) > 1 else "zero",
                      on_epoch=lambda r: recorder.epoch("loo", r),
                      on_done=lambda r: recorder.hole_done("loo", r))
    done.update({r.hole: r for r in new})
    return [done[k] for k in selected_holes(setup)]


def expand(setup: Setup, recorder: Recorder, done: dict[int, HoleResult] | None = None,
           db: Database | None = None) -> tuple[list[HoleResult], Database]:
    """Protocol (c): one hole after the other in :func:`expansion_order`.

    Each starts from the estimate (eq 23) of the database so far (zero while
    it is empty), and its converged TP is added (the paper's Fig. 2).

    Parameters
    ----------
    recorder : Recorder
    done : dict of int to HoleResult, optional
        Holes already finished (when resuming).
    db : Database, optional
        The database they built.

    Returns
    -------
    results : list of HoleResult
        In learning order.
    db : Database
        The grown database.
    """
    from cmpx.database.generalize import estimate_initial

    done = done or {}
    db = db if db is not None else new_database(setup)
    results = []
    for position, k in enumerate(expansion_order(setup), start=1):
        if k in done:
            results.append(done[k])
            continue
        if len(db):
            initial = estimate_initial(db, setup.holes[k], generalizer(setup)).w_tau[None]
            source = setup.conf.database.generalizer
        else:
            initial, source = zeros(setup, 1), "zero"
        (result,) = learn_holes(setup, [k], initial, source,
                                on_epoch=lambda r: recorder.epoch("expand", r))
        results.append(result)
        # The database first: a summary row means its TP is already stored.
        add_results(setup, db, [result], "expand")
        recorder.database(db)
        recorder.hole_done("expand", result, position)
    return results, db
