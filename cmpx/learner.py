"""Learning torque primitives epoch by epoch (Section III-B), many holes at once.

Each epoch every hole still learning executes its DMP under the compliant
controller with its current TP as tau_f (eq 11); during the execution the TP
is updated online by eqs 13-14 with the feedback error of eq 15; at the end
e_p (eq 21) decides: e_p <= e_c, converged (the TP as it stands at the end of
that execution is the learned one), else another epoch, up to max_epochs.
With ``learner.stop_at_e_c`` false a converged hole learns on to max_epochs
(its epochs still counted to the first e_p <= e_c).

The robust law (``learner=robust``, ``learner.q_filter_cutoff`` set) low-pass
filters each TP between epochs (:mod:`cmpx.qfilter`), in numpy after the
execution; the 1 kHz loop is the same for both laws.

Holes that do not depend on each other run in one lockstep batch; a hole that
converges leaves the batch, which is rebuilt for the next epoch from the holes
still learning (a hole's numbers do not depend on its batch-mates: the tests
check batched == alone bit for bit).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from cmpx.config import CmpxConf
from cmpx.control import ImpedanceGains
from cmpx.convergence import epochs_to_threshold
from cmpx.execution import Execution, LearningGains, execute
from cmpx.primitives import TorquePrimitive
from cmpx.qfilter import QFilter
from cmpx.sim.batch import SceneBatch
from cmpx.sim.scene import compile_scene
from cmpx.tasks.peg_in_hole import Reference, hole_reference, impedance_gains

#: Stream id of the per-seed friction draw (sensor noise uses (seed, hole, epoch)).
_FRICTION_STREAM = 0xF41C


@dataclass
class HoleResult:
    """The outcome of learning one hole.

    Attributes
    ----------
    hole : int
        Index into ``task.holes``.
    epochs : int
        The required epochs (:func:`~cmpx.convergence.epochs_to_threshold`):
        up to and including the first execution with e_p <= e_c, or the number
        run if none met it.
    converged : bool
        Whether one did.
    e_p : list of float
        e_p of eq 21 [m, summed over steps] of every execution run: ``epochs``
        of them, or ``max_epochs`` with ``learner.stop_at_e_c`` false.
    weights : ndarray, shape (N, M)
        The TP [Nm] at the end of the first execution with e_p <= e_c, or of
        the last one if none met it (with the robust law, Q-filtered: the TP
        the next execution would start from).
    initial : str
        Where the initial TP came from.
    failed, reason
        The simulation diverged, and why.
    """

    hole: int
    epochs: int
    converged: bool
    e_p: list[float]
    weights: np.ndarray
    initial: str
    failed: bool = False
    reason: str = ""


@dataclass
class EpochReport:
    """One epoch of a batch, for the output writers.

    Attributes
    ----------
    holes : ndarray of int, shape (B,)
        The holes executed (indices into ``task.holes``).
    epochs : ndarray of int, shape (B,)
        Their epoch numbers (1-based).
    execution : Execution
        What the B simulations produced.
    converged : ndarray of bool, shape (B,)
        Which of them met e_c for the first time this epoch.
    duration : float
        [s] of one execution.
    learned : dict of int to ndarray (N, M)
        hole -> the TP of each that converged this epoch (so a database can
        take them at once).
    index : ndarray of int, shape (B,)
        Each simulation's position in the ``holes`` given to :func:`learn_holes`
        (a hole may be there more than once).
    """

    holes: np.ndarray
    epochs: np.ndarray
    execution: Execution
    converged: np.ndarray
    duration: float
    learned: dict[int, np.ndarray] = field(default_factory=dict)
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


@dataclass
class Setup:
    """Everything the protocols share, built once per run from the config."""

    conf: CmpxConf
    model: mujoco.MjModel
    holes: np.ndarray  # (H, 2) [m], all of task.holes
    reference: Reference  # (H, T, 3)
    gains: ImpedanceGains
    learning: LearningGains
    log_stride: int
    dmp_weights: np.ndarray  # (H, 3, N_dmp), each hole's position DMP (w_q of eq 22)
    friction: np.ndarray  # (n,) [Nm], this seed's joint friction loss
    nthread: int = 0
    engine: str = "auto"  # the loop implementation, see cmpx.execution.execute

    @classmethod
    def from_conf(cls, conf: CmpxConf) -> Setup:
        holes = np.asarray(conf.task.holes, dtype=float)
        dt = conf.robot.timestep
        reference, dmp = hole_reference(conf.task, holes, dt)
        stride = max(1, int(round(1.0 / (conf.log.rate_hz * dt))))
        model = compile_scene(conf.robot, conf.task)
        # One robot per seed: its joints' friction drawn once (not per hole).
        spread = conf.noise.friction_spread
        draw = np.random.default_rng([conf.seed, _FRICTION_STREAM]).standard_normal(model.nv)
        friction = model.dof_frictionloss * np.maximum(0.0, 1.0 + spread * draw)
        return cls(conf=conf, model=model, holes=holes,
                   reference=reference, gains=impedance_gains(conf.controller),
                   dmp_weights=np.array(dmp.weights_), friction=friction,
                   learning=LearningGains(conf.learner.alpha_t, conf.learner.beta_t),
                   log_stride=stride, nthread=conf.nthread, engine=conf.engine)

    def sensor_noise(self, holes: list[int], epoch: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Position and velocity noise (T, B, 3) for these holes in this epoch, each
        from its own generator seeded by (seed, hole, epoch); None when noiseless."""
        nc = self.conf.noise
        if nc.position_std == 0 and nc.velocity_std == 0:
            return None
        T = self.reference.n_steps
        draws = [np.random.default_rng([self.conf.seed, int(h), epoch]).standard_normal((2, T, 3))
                 for h in holes]
        d = np.stack(draws, axis=2)  # (2, T, B, 3)
        return nc.position_std * d[0], nc.velocity_std * d[1]

    def scene_batch(self, holes: list[int]) -> SceneBatch:
        return SceneBatch(self.model, self.holes[holes], nthread=self.nthread,
                          frictionloss=np.broadcast_to(self.friction, (len(holes), self.model.nv)))

    def torque_primitive(self, batch_size: int) -> TorquePrimitive:
        lc = self.conf.learner
        return TorquePrimitive(n_kernels=lc.n_kernels, n_joints=self.model.nu,
                               batch_size=batch_size, alpha_s=self.conf.task.dmp.alpha_s,
                               width=lc.kernel_width, forgetting=lc.forgetting,
                               s_eps=float(self.reference.s[-1]),
                               max_covariance=lc.max_covariance)

    def q_filter(self) -> QFilter | None:
        """The between-epoch Q-filter of the robust law (:mod:`cmpx.qfilter`) on this
        run's time grid, or None for the paper's law (``learner.q_filter_cutoff`` null)."""
        lc = self.conf.learner
        if lc.q_filter_cutoff is None:
            return None
        features = self.torque_primitive(1).kernels.normalized(self.reference.s)
        return QFilter(cutoff=lc.q_filter_cutoff, order=lc.q_filter_order,
                       dt=self.conf.robot.timestep, features=np.asarray(features))


def learn_holes(setup: Setup, holes: list[int], initial: np.ndarray, initial_name: str,
                on_epoch: Callable[[EpochReport], None] | None = None,
                on_done: Callable[[HoleResult], None] | None = None,
                learning: LearningGains | None = None) -> list[HoleResult]:
    """Learn the TPs of some holes together (Section III-B).

    Each epoch every hole still learning executes once and its e_p (eq 21) is
    recorded. With ``learner.stop_at_e_c`` true a hole stops at its first
    e_p <= e_c; with it false every hole learns on to ``learner.max_epochs``
    (the long-run experiments) and all its epochs are recorded. Either way the
    result counts the epochs by :func:`cmpx.convergence.epochs_to_threshold`
    (the first e_p <= e_c; the epochs run if none), and the TP it returns is
    the one at that first e_p <= e_c. A hole whose simulation failed stops there.

    Parameters
    ----------
    setup : Setup
        The run's scene, references and gains.
    holes : list of int, length n
        Indices into ``setup.holes``; one may repeat (e.g. at several learning
        gains).
    initial : ndarray, shape (n, N, M)
        Their initial TP weights [Nm], e.g. zeros or a generalizer's estimate
        (eq 23).
    initial_name : str
        Where ``initial`` came from, for the tables.
    on_epoch : callable, optional
        Called after every epoch with what it produced.
    on_done : callable, optional
        Called with each hole's result as soon as it is finished.
    learning : LearningGains, optional
        alpha_t, beta_t of eq 15, scalars or arrays of shape (n, 1), one row per
        hole; default the config's (``setup.learning``).

    Returns
    -------
    list of HoleResult, length n
        In the order of ``holes``.
    """
    lc = setup.conf.learner
    holes = list(holes)
    n = len(holes)
    learning = setup.learning if learning is None else learning
    per_hole = [np.ndim(g) > 0 for g in (learning.alpha_t, learning.beta_t)]
    weights = np.array(initial, dtype=float, copy=True)
    covariance = np.ones_like(weights)
    e_p: list[list[float]] = [[] for _ in range(n)]
    first_converged = [0] * n
    learned = [None] * n  # weights when e_c was first met
    failed, reasons = [False] * n, [""] * n
    results: list[HoleResult | None] = [None] * n
    active = list(range(n))
    limit = lc.max_epochs
    q_filter = setup.q_filter()
    epoch = 0
    while active:
        epoch += 1
        idx = np.array(active)
        batch_holes = [holes[k] for k in active]
        sim = setup.scene_batch(batch_holes)
        tp = setup.torque_primitive(len(active))
        tp.weights = weights[idx]
        if not lc.reset_covariance:
            tp.covariance = covariance[idx]
        ref = setup.reference.take(batch_holes)
        gains = LearningGains(*(np.asarray(g)[idx] if split else g
                                for g, split in zip((learning.alpha_t, learning.beta_t),
                                                    per_hole, strict=True)))
        ex = execute(sim, ref, setup.gains, tp, gains, setup.log_stride,
                     noise=setup.sensor_noise(batch_holes, epoch), engine=setup.engine)
        # The robust law: the next epoch starts from the filtered TP, u_{i+1} = F[u_i].
        weights[idx] = tp.weights if q_filter is None else q_filter.apply(tp.weights)
        covariance[idx] = tp.covariance
        now_converged = np.zeros(len(active), dtype=bool)
        for b, k in enumerate(active):
            e_p[k].append(float(ex.e_p[b]))
            if ex.failed[b]:
                failed[k], reasons[k] = True, ex.reason[b]
            elif not first_converged[k]:
                count, met = epochs_to_threshold(e_p[k], lc.e_c)
                if met:
                    first_converged[k] = int(count)
                    learned[k] = weights[k].copy()
                    now_converged[b] = True
        if on_epoch is not None:
            on_epoch(EpochReport(holes=np.array([holes[k] for k in active]),
                                 epochs=np.full(len(active), epoch), execution=ex,
                                 converged=now_converged,
                                 duration=float(setup.reference.t[-1]),
                                 learned={holes[k]: learned[k] for b, k in enumerate(active)
                                          if now_converged[b]},
                                 index=idx))
        still = []
        for k in active:
            stop = failed[k] or epoch >= limit or (lc.stop_at_e_c and bool(first_converged[k]))
            if not stop:
                still.append(k)
                continue
            curve = np.array(e_p[k])
            if failed[k]:
                curve[-1] = np.nan  # a failed execution never meets e_c
            count, ok = epochs_to_threshold(curve, lc.e_c)
            results[k] = HoleResult(
                hole=holes[k], epochs=int(count), converged=bool(ok),
                e_p=e_p[k], weights=learned[k] if ok else weights[k].copy(),
                initial=initial_name, failed=failed[k], reason=reasons[k])
            if on_done is not None:
                on_done(results[k])
        active = still
    return results  # every entry is set: a hole leaves `active` only when finished
