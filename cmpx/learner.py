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

The task is what the config's ``task.name`` names (:func:`cmpx.task_model.find_task`):
its section's positions are the instances, it gives each instance's reference,
the scene's bodies and the controller's gains; the learner knows no task of
its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from cmpx.config import CmpxConf
from cmpx.control import ImpedanceGains
from cmpx.convergence import epochs_to_threshold
from cmpx.execution import DesiredMotion, Execution, LearningGains, execute
from cmpx.layout import QUERY_UNITS, InstanceLayout, instance_index, steps_of  # noqa: F401
from cmpx.layout import task_query_names as layout_query_names
from cmpx.primitives import TorquePrimitive
from cmpx.qfilter import QFilter
from cmpx.sim.batch import SceneBatch
from cmpx.sim.simulator import Simulator
from cmpx.task_model import TaskModel, find_task


@dataclass
class HoleResult:
    """The outcome of learning one hole.

    Attributes
    ----------
    hole : int
        The instance, an index into :attr:`Setup.holes` (the tables name its
        index into ``task.positions``).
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
    last_weights : ndarray, shape (N, M), or None
        The TP [Nm] after the last execution run (Q-filtered with the robust
        law), the one a further epoch would start from; None for a result
        read back from a run's tables.
    """

    hole: int
    epochs: int
    converged: bool
    e_p: list[float]
    weights: np.ndarray
    initial: str
    failed: bool = False
    reason: str = ""
    last_weights: np.ndarray | None = None


@dataclass
class EpochReport:
    """One epoch of a batch, for the output writers.

    Attributes
    ----------
    holes : ndarray of int, shape (B,)
        The instances executed (indices into :attr:`Setup.holes`).
    epochs : ndarray of int, shape (B,)
        Their epoch numbers (1-based).
    execution : Execution
        What the B simulations produced.
    converged : ndarray of bool, shape (B,)
        Which of them met e_c for the first time this epoch.
    duration : float
        [s] of one execution (the batch shares one duration).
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
    """Everything the protocols share, built once per run from the config: the
    run's context (config, references, gains, noise, learner parts) and its
    :attr:`simulator`, which makes the batches of simulations; the instances
    alone are :attr:`layout`."""

    conf: CmpxConf
    simulator: Simulator
    # (I, D) [m], the position of every task instance (task.positions: a hole's (x, y))
    holes: np.ndarray
    # (I, T, 3): every instance at the first of task.duration_list (with one
    # duration, the reference of every instance); see reference_for
    reference: DesiredMotion
    gains: ImpedanceGains
    learning: LearningGains
    log_stride: int
    dmp_weights: np.ndarray  # (I, 3, N_dmp), each instance's position DMP (w_q of eq 22)
    engine: str = "auto"  # the loop implementation, see cmpx.execution.execute
    # The task instances, positions x tool masses x durations: instance
    # i = (d * M + m) * H + h is position h of task.positions with the m-th of
    # the M task.masses and the d-th of task.duration_list; with one mass and
    # one duration, instance i is position i.
    hole_of: np.ndarray | None = None  # (I,) int, index into task.positions
    tool_mass: np.ndarray | None = None  # (I,) [kg]
    duration: np.ndarray | None = None  # (I,) [s], the movement's total
    query_names: tuple[str, ...] = ("x", "y")  # the database query c of each instance
    # duration [s] -> the reference of every position of task.positions at it (H, T_d, 3)
    references: dict = field(default_factory=dict, repr=False)
    # the task (cmpx.task_model): its scene, references and measurements;
    # default the one task.name names
    task_model: TaskModel | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        n = len(self.holes)
        if self.hole_of is None:
            self.hole_of = np.arange(n)
        if self.tool_mass is None:
            self.tool_mass = np.full(n, float(self.conf.task.tool_mass))
        if self.duration is None:
            self.duration = np.full(n, self.conf.task.nominal_duration)
        if self.task_model is None:
            self.task_model = find_task(self.conf.task)

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled scene (:attr:`Simulator.model`)."""
        return self.simulator.model

    @property
    def friction(self) -> np.ndarray:
        """This seed's joint friction loss (nv,) [Nm] (:attr:`Simulator.friction`)."""
        return self.simulator.friction

    @property
    def nthread(self) -> int:
        """The batches' threads (:attr:`Simulator.nthread`)."""
        return self.simulator.nthread

    @property
    def layout(self) -> InstanceLayout:
        """The run's task instances (:class:`cmpx.layout.InstanceLayout`): indices,
        queries and thresholds, without the simulation."""
        return InstanceLayout(hole_of=self.hole_of, holes=self.holes, tool_mass=self.tool_mass,
                              duration=self.duration, e_c=self.e_c_of(),
                              query_names=self.query_names,
                              position_names=tuple(self.conf.task.position_names))

    def instance_of(self, hole: int, tool_mass: float | None = None,
                    duration: float | None = None) -> int:
        """The instance of position ``hole`` (index into task.positions) at ``tool_mass`` [kg]
        and ``duration`` [s] (None: the first of each), e.g. to read back a run's
        tables (:meth:`cmpx.layout.InstanceLayout.instance_of`)."""
        return self.layout.instance_of(hole, tool_mass, duration)

    @property
    def queries(self) -> np.ndarray:
        """The database query c (eq 23) of every instance, (I, Dc): its position
        (the peg-in-hole's (x, y)) [m], then ``tool_mass`` [kg] and ``duration``
        [s] when :attr:`query_names` has them."""
        return self.layout.queries

    def reference_for(self, instances) -> DesiredMotion:
        """The desired motion of these instances (indices into :attr:`holes`), which
        must share one duration: (n, T, 3), T that duration's steps."""
        instances = np.asarray(instances, dtype=int)
        durations = set(self.duration[instances].tolist())
        if len(durations) > 1:
            raise ValueError(f"one batch runs one duration, got {sorted(durations)} s")
        if not self.references:  # one duration: the instances' own reference
            return self.reference.take(instances)
        (d,) = durations if durations else (float(self.duration[0]),)
        return self.references[d].take(self.hole_of[instances])

    def e_c_of(self, instances=None) -> np.ndarray:
        """The threshold on e_p (eq 21) of each instance, (n,): ``learner.e_c``
        times the instance's steps I over the nominal duration's I_0.

        e_p sums the tracking error over the I steps of an execution, so the
        same tracking at another duration sums to I / I_0 times as much; the
        scaled threshold asks for the same mean tracking error at every
        duration. At the nominal duration the factor is exactly 1.
        """
        instances = np.arange(len(self.holes)) if instances is None else np.asarray(instances)
        dt = self.conf.robot.timestep
        nominal = steps_of(self.conf.task.nominal_duration, dt)
        steps = np.array([steps_of(float(d), dt) for d in self.duration[instances]])
        return self.conf.learner.e_c * (steps / nominal)

    @classmethod
    def from_conf(cls, conf: CmpxConf, query_names: tuple[str, ...] | None = None, *,
                  task_model: TaskModel | None = None) -> Setup:
        """The run's setup.

        Parameters
        ----------
        conf : CmpxConf
        query_names : tuple of str, optional
            The database query's names (:func:`query_names`); default the
            task's own.
        task_model : TaskModel, optional
            The task, which builds the scene, the references and the gains;
            default the one ``task.name`` names (:func:`cmpx.task_model.find_task`).
        """
        task_model = find_task(conf.task) if task_model is None else task_model
        holes = np.asarray(conf.task.positions, dtype=float)
        masses = conf.task.masses
        durations = conf.task.duration_list
        dt = conf.robot.timestep
        layout = InstanceLayout.of(conf.task, conf.learner.e_c, dt, query_names)
        hole_of = layout.hole_of
        references = {}
        if conf.task.durations is None:
            reference, dmp = task_model.reference(conf.task, holes, dt)
        else:
            for d in durations:
                references[d], dmp = task_model.reference(conf.task, holes, dt, duration=d)
            reference = references[durations[0]]
        stride = max(1, int(round(1.0 / (conf.log.rate_hz * dt))))
        # The scene is compiled at the first mass; each simulation of a batch
        # gets its own instance's mass (cmpx.sim.batch.SceneBatch).
        task = conf.task if masses == [conf.task.tool_mass] else replace(
            conf.task, tool_mass=masses[0])
        simulator = Simulator.compile(conf.robot, task, task_model, seed=conf.seed,
                                      friction_spread=conf.noise.friction_spread,
                                      nthread=conf.nthread)
        # The DMP's weights (w_q of eq 22) are the same at every duration: its
        # time constant, not its shape, changes.
        return cls(conf=conf, simulator=simulator, holes=holes[hole_of],
                   reference=reference.take(hole_of),
                   gains=task_model.gains(conf.controller),
                   dmp_weights=np.array(dmp.weights_)[hole_of],
                   learning=LearningGains(conf.learner.alpha_t, conf.learner.beta_t,
                                          conf.learner.alpha_r, conf.learner.beta_r),
                   log_stride=stride, engine=conf.engine,
                   hole_of=hole_of, tool_mass=layout.tool_mass, duration=layout.duration,
                   query_names=layout.query_names, references=references,
                   task_model=task_model)

    def sensor_noise(self, holes: list[int], epoch: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Position and velocity noise (T, B, 3) for these holes in this epoch, each
        from its own generator seeded by (seed, hole, epoch); None when noiseless."""
        nc = self.conf.noise
        if nc.position_std == 0 and nc.velocity_std == 0:
            return None
        T = self.reference_for(holes).n_steps
        # Seeded by the hole, not the instance: a hole's noise is the same at every mass.
        draws = [np.random.default_rng([self.conf.seed, int(self.hole_of[h]), epoch])
                 .standard_normal((2, T, 3)) for h in holes]
        d = np.stack(draws, axis=2)  # (2, T, B, 3)
        return nc.position_std * d[0], nc.velocity_std * d[1]

    def scene_batch(self, holes: list[int]) -> SceneBatch:
        """The simulations of these instances (indices into :attr:`holes`), in one
        batch, each at its own tool mass (:meth:`Simulator.batch`)."""
        return self.simulator.batch(self.holes[holes], self.tool_mass[holes])

    @property
    def compiled_mass(self) -> float:
        """The tool mass [kg] :attr:`model` was compiled with (the first of task.masses)."""
        return self.simulator.compiled_mass

    def torque_primitive(self, batch_size: int, reference: DesiredMotion | None = None
                         ) -> TorquePrimitive:
        """``batch_size`` zero TPs (eq 12) over ``reference``'s phase (default
        :attr:`reference`'s): its final phase is the TP's ``s_eps``."""
        lc = self.conf.learner
        reference = self.reference if reference is None else reference
        return TorquePrimitive(n_kernels=lc.n_kernels, n_joints=self.model.nu,
                               batch_size=batch_size, alpha_s=self.conf.task.dmp.alpha_s,
                               width=lc.kernel_width, forgetting=lc.forgetting,
                               s_eps=float(reference.s[-1]),
                               max_covariance=lc.max_covariance)

    def q_filter(self, reference: DesiredMotion | None = None) -> QFilter | None:
        """The between-epoch Q-filter of the robust law (:mod:`cmpx.qfilter`) on the
        time grid of ``reference`` (default :attr:`reference`), or None for the
        paper's law (``learner.q_filter_cutoff`` null)."""
        lc = self.conf.learner
        if lc.q_filter_cutoff is None:
            return None
        reference = self.reference if reference is None else reference
        features = self.torque_primitive(1, reference).kernels.normalized(reference.s)
        return QFilter(cutoff=lc.q_filter_cutoff, order=lc.q_filter_order,
                       dt=self.conf.robot.timestep, features=np.asarray(features))


def task_query_names(conf: CmpxConf) -> tuple[str, ...]:
    """The database query of the task alone (:func:`cmpx.layout.task_query_names`
    of ``conf.task``)."""
    return layout_query_names(conf.task)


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
        alpha_t, beta_t of eq 15 (and alpha_r, beta_r of its orientation
        channel), scalars or arrays of shape (n, 1), one row per hole; default
        the config's (``setup.learning``).

    Returns
    -------
    list of HoleResult, length n
        In the order of ``holes``.
    """
    lc = setup.conf.learner
    state = LearningState.start(setup, holes, initial, learning)
    n = len(state.holes)
    results: list[HoleResult | None] = [None] * n
    active = list(range(n))
    epoch = 0
    while active:
        epoch += 1
        # One lockstep batch per duration (their executions have different
        # numbers of steps), in the order of the instances' first appearance.
        groups: dict[float, list[int]] = {}
        for k in active:
            groups.setdefault(float(setup.duration[state.holes[k]]), []).append(k)
        for duration, members in groups.items():
            _epoch_of(setup, state, members, epoch, duration, on_epoch)
        still = []
        for k in active:
            stop = (state.failed[k] or epoch >= lc.max_epochs
                    or (lc.stop_at_e_c and bool(state.first_converged[k])))
            if not stop:
                still.append(k)
                continue
            results[k] = state.result(k, initial_name)
            if on_done is not None:
                on_done(results[k])
        active = still
    return results  # every entry is set: a hole leaves `active` only when finished


@dataclass
class LearningState:
    """What :func:`learn_holes` carries from epoch to epoch, per instance k.

    Attributes
    ----------
    holes : list of int, length n
        Indices into ``setup.holes`` (one may repeat).
    weights, covariance : ndarray, shape (n, N, M)
        The TPs [Nm] the next epoch executes, and eq 14's diagonal covariance.
    learning : LearningGains
        eq 15's gains, scalars or (n, 1) per instance; ``per_hole`` says which.
    per_hole : list of bool
    e_c : ndarray, shape (n,)
        Each instance's threshold on e_p.
    e_p : list of list of float
        Each instance's e_p per epoch so far.
    first_converged : list of int
        The epoch count to the first e_p <= e_c, 0 while not met.
    learned : list of ndarray or None
        The weights when e_c was first met.
    failed, reasons : list of bool, list of str
        Whether an execution failed, and why.
    q_filters : dict of float to QFilter or None
        The robust law's filter per movement duration [s], made once.
    """

    holes: list[int]
    weights: np.ndarray
    covariance: np.ndarray
    learning: LearningGains
    per_hole: list[bool]
    e_c: np.ndarray
    e_p: list[list[float]]
    first_converged: list[int]
    learned: list
    failed: list[bool]
    reasons: list[str]
    q_filters: dict = field(default_factory=dict)

    @classmethod
    def start(cls, setup: Setup, holes, initial: np.ndarray,
              learning: LearningGains | None = None) -> LearningState:
        """The state before the first epoch: the initial TPs, a unit covariance."""
        holes = list(holes)
        n = len(holes)
        learning = setup.learning if learning is None else learning
        weights = np.array(initial, dtype=float, copy=True)
        return cls(holes=holes, weights=weights, covariance=np.ones_like(weights),
                   learning=learning, per_hole=[np.ndim(g) > 0 for g in learning.values()],
                   e_c=setup.e_c_of(holes) if n else np.zeros(0),
                   e_p=[[] for _ in range(n)], first_converged=[0] * n, learned=[None] * n,
                   failed=[False] * n, reasons=[""] * n)

    def gains_of(self, idx: np.ndarray) -> LearningGains:
        """eq 15's gains of the instances ``idx``."""
        return LearningGains(*(np.asarray(g)[idx] if split else g
                               for g, split in zip(self.learning.values(), self.per_hole,
                                                   strict=True)))

    def result(self, k: int, initial_name: str) -> HoleResult:
        """Instance k's result, counted by the one rule of cmpx.convergence."""
        curve = np.array(self.e_p[k])
        if self.failed[k]:
            curve[-1] = np.nan  # a failed execution never meets e_c
        count, ok = epochs_to_threshold(curve, self.e_c[k])
        return HoleResult(
            hole=self.holes[k], epochs=int(count), converged=bool(ok),
            e_p=self.e_p[k], weights=self.learned[k] if ok else self.weights[k].copy(),
            initial=initial_name, failed=self.failed[k], reason=self.reasons[k],
            last_weights=self.weights[k].copy())


def _epoch_of(setup: Setup, state: LearningState, active: list[int], epoch: int,
              duration: float, on_epoch) -> None:
    """One epoch of the instances ``active`` (positions in ``state.holes``) that share
    one ``duration`` [s], in one batch; updates ``state`` in place."""
    lc = setup.conf.learner
    idx = np.array(active)
    batch_holes = [state.holes[k] for k in active]
    ref = setup.reference_for(batch_holes)
    if duration not in state.q_filters:
        state.q_filters[duration] = setup.q_filter(ref)
    q_filter = state.q_filters[duration]
    sim = setup.scene_batch(batch_holes)
    tp = setup.torque_primitive(len(active), ref)
    tp.weights = state.weights[idx]
    if not lc.reset_covariance:
        tp.covariance = state.covariance[idx]
    ex = execute(sim, ref, setup.gains, tp, state.gains_of(idx), setup.log_stride,
                 noise=setup.sensor_noise(batch_holes, epoch), engine=setup.engine)
    # The robust law: the next epoch starts from the filtered TP, u_{i+1} = F[u_i].
    state.weights[idx] = tp.weights if q_filter is None else q_filter.apply(tp.weights)
    state.covariance[idx] = tp.covariance
    now_converged = _record(state, active, ex)
    if on_epoch is not None:
        on_epoch(EpochReport(holes=np.array(batch_holes),
                             epochs=np.full(len(active), epoch), execution=ex,
                             converged=now_converged, duration=float(ref.t[-1]),
                             learned={state.holes[k]: state.learned[k]
                                      for b, k in enumerate(active) if now_converged[b]},
                             index=idx))


def _record(state: LearningState, active: list[int], ex) -> np.ndarray:
    """An execution's e_p into ``state``; which of ``active`` met e_c for the first time."""
    now_converged = np.zeros(len(active), dtype=bool)
    for b, k in enumerate(active):
        state.e_p[k].append(float(ex.e_p[b]))
        if ex.failed[b]:
            state.failed[k], state.reasons[k] = True, ex.reason[b]
        elif not state.first_converged[k]:
            count, met = epochs_to_threshold(state.e_p[k], state.e_c[k])
            if met:
                state.first_converged[k] = int(count)
                state.learned[k] = state.weights[k].copy()
                now_converged[b] = True
    return now_converged
