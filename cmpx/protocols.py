"""The paper's three protocols (Figs 4 and 5) on top of the learner.

A task instance is a hole of ``task.holes`` with one of ``task.masses`` (the
tool masses) and one of ``task.duration_list`` (the movement durations); with
one mass and one duration, instance k is hole k. "Hole" below means instance.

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

from cmpx.database import Database
from cmpx.learner import EpochReport, HoleResult, Setup, learn_holes
from cmpx.order import spanning_order


class Recorder(Protocol):
    """What a protocol reports to as it runs (cmpx.output.recorder.RunRecorder)."""

    def epoch(self, protocol: str, report: EpochReport) -> None: ...

    def hole_done(self, protocol: str, result: HoleResult, order: int | None = None,
                  gp_std: float | None = None) -> None:
        """``gp_std``: protocol (b) with the GP only, the GP's predictive standard
        deviation of the hole's initial TP (:func:`tp_std`) [Nm]."""
        ...

    def database(self, db: Database) -> None: ...


class NullRecorder:
    """A :class:`Recorder` that keeps nothing: for running a protocol from a
    script or a notebook that only wants its return values."""

    def epoch(self, protocol: str, report: EpochReport) -> None:
        pass

    def hole_done(self, protocol: str, result: HoleResult, order: int | None = None,
                  gp_std: float | None = None) -> None:
        pass

    def database(self, db: Database) -> None:
        pass


def selected_holes(setup: Setup) -> list[int]:
    """The instances to run: those of the holes ``task.only`` (default every hole
    of ``task.holes``), at every tool mass and duration.

    Returns
    -------
    list of int
        Instance indices (into ``setup.holes``): hole by hole in ``task.only``'s
        order, mass after mass, duration after duration; with one of each,
        indices into ``task.holes``.
    """
    only = setup.conf.task.only
    n = len(setup.conf.task.positions)
    holes = list(range(n)) if only is None else list(only)
    return [m * n + h for m in range(len(setup.holes) // n) for h in holes]


def expansion_order(setup: Setup) -> list[int]:
    """Protocol (c)'s learning order, or its candidates' order.

    Returns
    -------
    list of int
        Instance indices, the holes' order once per tool mass (and
        duration), in ``task.masses``' order (durations outermost). The
        holes' order: ``task.order`` null or ``spanning``,
        :func:`cmpx.order.spanning_order` of the selected holes;
        ``random``, a permutation drawn from ``seed``; a list, that list
        restricted to ``task.only``, selected holes missing from it last, by
        index. With ``uncertainty`` this is the spanning order, from
        which :func:`expand` picks the most uncertain instance each time.
    """
    n = len(setup.conf.task.positions)
    only = setup.conf.task.only
    chosen = list(range(n)) if only is None else list(only)
    order = setup.conf.task.order
    if order is None or isinstance(order, str) and order in ("spanning", "uncertainty"):
        holes = [chosen[i] for i in spanning_order(np.asarray(setup.conf.task.positions)[chosen]
                                                   .tolist())]
    elif isinstance(order, str):  # "random": a permutation drawn from the run's seed
        rng = np.random.default_rng([setup.conf.seed, _ORDER_STREAM])
        holes = [chosen[i] for i in rng.permutation(len(chosen))]
    else:
        head = [k for k in order if k in chosen]
        holes = head + [k for k in chosen if k not in head]
    # Mass after mass, each in the holes' order.
    return [m * n + h for m in range(len(setup.holes) // n) for h in holes]


#: Stream id of the seeded random learning order (task.order=random).
_ORDER_STREAM = 0x0D3E


def most_uncertain(setup: Setup, db: Database, candidates: list[int]) -> int:
    """The candidate instance with the largest GP predictive standard deviation.

    A GP (eq 23, ``database.gpr_restarts``) is fitted to the TPs of ``db`` and
    each candidate scored by the mean over the TP's weights of its predictive
    standard deviation [Nm]; ties (e.g. a database of one entry, whose
    standard deviation is zero everywhere) go to the earlier candidate.

    Parameters
    ----------
    db : Database
        The database so far, at least one entry.
    candidates : list of int
        Instances not learned yet, in :func:`expansion_order`.

    Returns
    -------
    int
        One of ``candidates``.
    """
    from cmpx.database.generalize import GPRGeneralizer

    d = setup.conf.database
    scale = query_scale(setup, db)
    gp = GPRGeneralizer(n_restarts_optimizer=d.gpr_restarts, random_state=setup.conf.seed,
                        query_scale=None if scale is None else scale.tolist())
    gp.fit(db.queries, db.flat_weights()[1])
    _, std = gp.predict(setup.queries[candidates], return_std=True)
    return candidates[int(np.argmax(np.round(std.mean(axis=1), 12)))]


def new_database(setup: Setup) -> Database:
    """An empty database H (eq 22) for this run's TPs, its settings in the metadata
    and the arm it learns on in its ``robot`` record
    (:func:`cmpx.sim.fingerprint.robot_identity`, which a later run's
    ``database.path=`` is checked against)."""
    from cmpx.layout import query_units
    from cmpx.sim.fingerprint import robot_identity

    c = setup.conf
    return Database(
        n_kernels=c.learner.n_kernels, n_dofs=setup.model.nu, query_dim=len(setup.query_names),
        query_names=setup.query_names,
        query_units=query_units(setup.query_names),
        metadata={"task": c.task.name, "kernel_width": c.learner.kernel_width,
                  "alpha_s": c.task.dmp.alpha_s, "controller": c.controller.name,
                  "e_c": c.learner.e_c, "seed": c.seed},
        robot=robot_identity(c.robot))


def seeded_database(setup: Setup, seed: Database, source: str | None = None) -> Database:
    """This run's database (:func:`new_database`: its settings, its robot) holding
    the entries of ``seed``, which protocol (c) then grows.

    A copy of the seed itself would carry the seed's header into the run's file:
    the controller, e_c, seed and robot dynamics of the run that learned it.

    Parameters
    ----------
    seed : Database
        The given database (checked against this run's robot and queries).
    source : str, optional
        Where it came from (``database.path``), recorded as ``seeded_from``.
    """
    db = new_database(setup)
    for entry in seed:
        db.add(entry.query, entry.w_tau, entry.w_q if seed.has_dmp else None, **entry.meta)
    db.metadata["seeded_from"] = {"path": source, "entries": len(seed),
                                  "metadata": seed.metadata}
    return db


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
            add_entry(setup, db, r.hole, r.weights, r.epochs, protocol)


def add_entry(setup: Setup, db: Database, instance: int, weights: np.ndarray, epochs: int,
              protocol: str) -> None:
    """Add one instance's learned TP (N, M) [Nm] to ``db`` at its query (eq 22)."""
    db.add(setup.queries[instance], weights, setup.dmp_weights[instance],
           **entry_meta(setup, instance), epochs=int(epochs), protocol=protocol)


def entry_meta(setup: Setup, instance: int) -> dict:
    """What every database entry records of its instance: the hole (its index into
    ``task.holes``), the tool mass [kg] and, when the task has set
    ``task.durations``, the duration [s] (a database of the defaults keeps the
    entries it always had)."""
    meta = {"hole": int(setup.hole_of[instance]), "tool_mass": float(setup.tool_mass[instance])}
    if setup.conf.task.durations is not None:
        meta["duration"] = float(setup.duration[instance])
    return meta


def query_scale(setup: Setup, db: Database) -> np.ndarray | None:
    """How the generalizers scale each query component, (Dc,), or None for (x, y).

    The positions stay in metres; every other component (``tool_mass``,
    ``duration``) is
    divided by the ratio of its spread over the database to the positions'
    mean spread, so that it spans the layout's extent in metres and the GP's
    length-scale bounds and the LWR bandwidth, set for metres, fit it too.
    A component that does not vary (or positions that do not) is left
    unscaled. For (x, y) alone nothing is scaled: the Fig. 5 numbers stay.
    """
    names = setup.query_names
    if names == ("x", "y"):
        return None
    C = np.asarray(db.queries)
    spread = C.std(axis=0) if len(C) > 1 else np.zeros(len(names))
    position = [i for i, name in enumerate(names) if name in ("x", "y")]
    metres = float(np.mean(spread[position])) if position else 0.0
    scale = np.ones(len(names))
    for i, name in enumerate(names):
        if name not in ("x", "y") and spread[i] > 0 and metres > 0:
            scale[i] = spread[i] / metres
    return scale


def generalizer(setup: Setup, db: Database | None = None):
    """The generalizer F of eq 23 that ``database.generalizer`` names, unfitted,
    its query scaling (:func:`query_scale`) from ``db`` (the database it will fit).

    The name is looked up in :data:`cmpx.registry.GENERALIZERS` (or imported,
    a ``module:Class`` of your own), and the class builds itself from the
    ``database`` section (``from_conf``)."""
    from cmpx.registry import GENERALIZERS  # the class: scikit-learn, on first use

    scale = None if db is None else query_scale(setup, db)
    return GENERALIZERS.load(setup.conf.database.generalizer).from_conf(
        setup.conf.database, seed=setup.conf.seed, query_scale=scale)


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
            add_entry(setup, db, int(hole), weights, int(report.epochs[0]), "learn")
        if report.learned:
            recorder.database(db)

    new = learn_holes(setup, holes, zeros(setup, len(holes)), "zero", on_epoch=on_epoch,
                      on_done=lambda r: recorder.hole_done("learn", r))
    recorder.database(db)
    done.update({r.hole: r for r in new})
    return [done[k] for k in selected_holes(setup)], db


def leave_one_out_initial(setup: Setup, db: Database, instances: list[int],
                          return_std: bool = False):
    """Protocol (b)'s initial TPs: for each instance the estimate (eq 23) of the
    entries of ``db`` that are not at its own query (same hole, tool mass and
    duration).

    Parameters
    ----------
    db : Database
        Its queries are the setup's (:attr:`cmpx.learner.Setup.query_names`).
    instances : list of int
        Indices into the setup's instances.
    return_std : bool
        Also return each estimate's standard deviation, from the same fit.

    Returns
    -------
    initial : ndarray, shape (n, N, M)
        The initial TPs [Nm]; zero where ``db`` holds no other entry.
    std : ndarray, shape (n,)
        Only with ``return_std``: the generalizer's predictive standard
        deviation of each initial TP, averaged over its N x M weights [Nm]
        (:func:`tp_std`); zero where ``db`` holds fewer than two other entries.
    """
    from cmpx.database.generalize import estimate_initial

    initial = zeros(setup, len(instances))
    std = np.zeros(len(instances))
    for i, k in enumerate(instances):
        others = db.subset([j for j in range(len(db))
                            if not np.allclose(db.queries[j], setup.queries[k])])
        if len(others):
            estimate = estimate_initial(others, setup.queries[k], generalizer(setup, others),
                                        parts=("w_tau",))
            initial[i], std[i] = estimate.w_tau, tp_std(estimate.w_tau_std)
    return (initial, std) if return_std else initial


def tp_std(w_tau_std: np.ndarray) -> float:
    """One number for the uncertainty of a TP estimate: the mean over its N x M
    weights of their predictive standard deviation [Nm].

    With ``normalize_y`` (:class:`cmpx.database.generalize.GPRGeneralizer`)
    every weight shares the GP's normalised posterior standard deviation at
    the query, times the weight's own spread over the database, so for one
    fit this mean orders queries as the normalised deviation does. It is the
    score ``task.order=uncertainty`` ranks by (:func:`most_uncertain`).

    Parameters
    ----------
    w_tau_std : ndarray, shape (..., N, M)
        The estimate's standard deviation per weight [Nm].

    Returns
    -------
    float or ndarray, shape (...)
    """
    std = np.asarray(w_tau_std, dtype=float)
    return std.reshape(*std.shape[:-2], -1).mean(axis=-1)


def loo(setup: Setup, recorder: Recorder, db: Database,
        done: dict[int, HoleResult] | None = None) -> list[HoleResult]:
    """Protocol (b): each hole from the estimate (eq 23) of the other holes' TPs.

    Parameters
    ----------
    recorder : Recorder
    db : Database
        Protocol (a)'s TPs, or any database whose queries are the setup's; an
        entry at the instance's own query (same hole and same tool mass) is
        left out of that instance's estimate.
    done : dict of int to HoleResult, optional
        Holes already finished (when resuming).

    Returns
    -------
    list of HoleResult
        One per selected hole, in index order.
    """
    done = dict(done or {})
    holes = [k for k in selected_holes(setup) if k not in done]
    name = setup.conf.database.generalizer
    initial, std = leave_one_out_initial(setup, db, holes, return_std=True)
    # The GP's own uncertainty of each initial TP, from the fit that gave it.
    gp_std = dict(zip(holes, std.tolist(), strict=True)) if name == "gpr" else {}

    def done_hole(r: HoleResult) -> None:
        if r.hole in gp_std:
            recorder.hole_done("loo", r, gp_std=gp_std[r.hole])
        else:
            recorder.hole_done("loo", r)

    new = learn_holes(setup, holes, initial, name if len(db) > 1 else "zero",
                      on_epoch=lambda r: recorder.epoch("loo", r), on_done=done_hole)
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
    order = expansion_order(setup)
    dynamic = setup.conf.task.order == "uncertainty"
    if dynamic:  # the finished first (resuming), the rest chosen one by one
        order = [k for k in order if k in done] + [k for k in order if k not in done]
    results = []
    for position in range(1, len(order) + 1):
        k = order[position - 1]
        if k in done:
            results.append(done[k])
            continue
        if dynamic and len(db):
            k = most_uncertain(setup, db, order[position - 1:])
            order.remove(k)
            order.insert(position - 1, k)
        if len(db):
            initial = estimate_initial(db, setup.queries[k], generalizer(setup, db),
                                       parts=("w_tau",)).w_tau[None]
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
