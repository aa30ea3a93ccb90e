"""One execution (epoch) of a CMP on a batch of simulations: the 1 kHz loop.

Each step: read the tip state of every simulation, form the task-space error
against the DMP's reference, evaluate the torque primitive (eq 12) as tau_f,
apply the impedance law (eq 11), optionally update the TP online by eqs 13-14
with the feedback error of eq 15, and step the physics. Everything inside the
loop is numpy over the batch axis.

e_p of eq 21 is summed over every step of the execution: sum_j ||p_d(j) - p(j)||
[m]; e.g. a mean error of 2.5 mm over 4001 steps is e_p = 10.

The loop is written for speed (it runs at 1 kHz over the batch, and its
Python/numpy overhead is what a learning run pays on top of MuJoCo's own
stepping, see ``cmpx bench``): the phase-only parts of the TP (its kernels at
every step) are computed once before the loop, the state is read without
copies (:meth:`SceneBatch.state` with ``copy=False``) into arrays allocated
once, and the errors are written in place. It computes what the plain
sequence of :func:`orientation_error`, :meth:`TorquePrimitive.predict`,
:func:`impedance_torque`, :func:`feedback_error` and
:meth:`TorquePrimitive.update` computes, up to floating-point rounding.

The loop knows no task: what it follows is a :class:`DesiredMotion`, which
the task builds (the reference of a :class:`cmpx.task_model.TaskModel`), its
orientation target included. Besides e_p it measures what every task's scene
has: the tool's contact force (its touch sensor, every step) and the tip's
depth below the site the scene's task names (the peg-in-hole's hole top; zero
where the task names none, :attr:`cmpx.task_model.TaskScene.depth_site`).
Which of these a task reports in its tables, and how, is the task's own
(:attr:`cmpx.task_model.TaskModel.measure`).
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

import cmpx.native as native
from cmpx.config import ENGINES
from cmpx.control import (
    ImpedanceGains,
    ImpedanceWork,
    OrientationError,
    gain_vectors,
    impedance_torque,
)
from cmpx.primitives import TorquePrimitive
from cmpx.sim.batch import SceneBatch

#: The per-step signals an execution records, with their per-simulation shapes
#: ("n": the arm's number of joints, the model's nu).
LOG_FIELDS = {
    "t": (),
    "q": ("n",),
    "q_dot": ("n",),
    "tau_u": ("n",),
    "tau_f": ("n",),
    "p": (3,),
    "p_d": (3,),
    "e": (3,),
    "e_rot": (3,),
    "contact_force": (),
    "depth": (),
}


#: The window of Execution.peak_contact_force [s].
PEAK_WINDOW = 0.01


class DesiredMotion(Protocol):
    """What an execution follows: the desired motion of B simulations over T steps.

    A task builds it (:attr:`cmpx.task_model.TaskModel.reference`; the
    peg-in-hole task's is one DMP rollout per hole); the loop reads these
    attributes only, and the learner :meth:`take`.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time [s].
    s : ndarray, shape (T,)
        The phase of eq 6, which the torque primitive's kernels are placed on.
    p, pd : ndarray, shape (B, T, 3)
        Desired tip position [m] and velocity [m/s] (eq 11).
    R_d : ndarray, shape (3, 3)
        The desired tip orientation, held over the movement and shared by
        the batch (eq 11's orientation error is taken against it).
    """

    t: np.ndarray
    s: np.ndarray
    p: np.ndarray
    pd: np.ndarray
    R_d: np.ndarray

    @property
    def n_steps(self) -> int:
        """T, the steps of one execution."""
        ...

    def take(self, index) -> DesiredMotion:
        """The motion of some simulations only (``index`` into the B axis)."""
        ...


def windowed_peak(signal: np.ndarray, window: int) -> np.ndarray:
    """The largest mean of ``window`` consecutive samples, per column of
    ``signal`` (T, B); the mean of all T if there are fewer. (B,)"""
    T = len(signal)
    if T == 0:
        return np.zeros(signal.shape[1:])
    window = min(max(1, int(window)), T)
    total = np.concatenate([np.zeros((1, *signal.shape[1:])), np.cumsum(signal, axis=0)])
    return ((total[window:] - total[:-window]) / window).max(axis=0)


def tracking_error(e_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """e_p of eq 21, sum_j ||p_d(j) - p(j)||, over the steps of an execution.

    The norms are summed step by step, in step order (an accumulation,
    whatever the batch size, as e_p += ||e|| at every step would). A sum: a
    movement of more steps I scores more for the same tracking, hence the
    threshold scaled by I (:meth:`cmpx.learner.Setup.e_c_of`).

    Parameters
    ----------
    e_pos : ndarray, shape (T, B, 3)
        The position errors [m] at each of T steps.

    Returns
    -------
    e_p : ndarray, shape (B,)
        [m, summed over steps]; 0 for T = 0.
    norms : ndarray, shape (T, B)
        ||p_d - p|| at each step [m].
    """
    norms = np.sqrt(np.add.reduce(e_pos * e_pos, axis=-1))
    e_p = np.add.accumulate(norms, axis=0)[-1] if len(norms) else np.zeros(e_pos.shape[1])
    return e_p, norms


@dataclass(frozen=True)
class LearningGains:
    """The gains of the feedback error, eq 15 and its orientation extension.

    ``alpha_t`` [N/m], ``beta_t`` [N s/m]: eq 15, on the position and the
    linear-velocity error; scalars or per-simulation arrays (B, 1).
    ``alpha_r`` [Nm/rad], ``beta_r`` [Nm s/rad]: on the orientation error of
    eq 11 and the angular-velocity error (not in the paper; 0 and 0 is eq 15
    as printed, and the loops then skip the rotational rows).
    """

    alpha_t: float
    beta_t: float
    alpha_r: float = 0.0
    beta_r: float = 0.0

    def values(self) -> tuple:
        """(alpha_t, beta_t, alpha_r, beta_r), as given (not copied)."""
        return self.alpha_t, self.beta_t, self.alpha_r, self.beta_r

    @property
    def rotational(self) -> bool:
        """Whether the orientation channel is on (some alpha_r or beta_r nonzero)."""
        return bool(np.any(np.asarray(self.alpha_r) != 0) or np.any(np.asarray(self.beta_r) != 0))


@dataclass
class Execution:
    """What one execution of B simulations produced.

    e_p: eq 21 per simulation (B,) [m, summed over steps]; mean_error,
    max_error: (B,) [m]; max_contact_force: (B,) [N], the tool's largest
    single-step contact force (a 1 ms impact spike when the peg hits the hole's
    floor); peak_contact_force: (B,) [N], the largest mean over
    :data:`PEAK_WINDOW`, the force a force-torque sensor's ~100 Hz reading would
    show; final_depth: (B,) [m], the tip below the task's depth site at the end
    (0 without one);
    saturated_steps: (B,) joint-steps whose torque hit a limit; failed (B,) and
    reason: simulations that diverged; log: per-step arrays (B, K, ...) every
    ``log_stride`` steps, keys LOG_FIELDS.
    """

    e_p: np.ndarray
    mean_error: np.ndarray
    max_error: np.ndarray
    max_contact_force: np.ndarray
    peak_contact_force: np.ndarray
    final_depth: np.ndarray
    saturated_steps: np.ndarray
    failed: np.ndarray
    reason: list[str]
    log: dict[str, np.ndarray] = field(default_factory=dict)


def execute(
    sim: SceneBatch,
    ref: DesiredMotion,
    gains: ImpedanceGains,
    tp: TorquePrimitive | None = None,
    learning: LearningGains | None = None,
    log_stride: int = 1,
    noise: tuple[np.ndarray, np.ndarray] | None = None,
    engine: str = "auto",
) -> Execution:
    """Run the reference once on every simulation of ``sim`` from the start pose.

    Parameters
    ----------
    sim : SceneBatch
        The batch of B simulations; reset here.
    ref : DesiredMotion
        The desired motion, each signal (B, T, 3), and its orientation
        target ``R_d``.
    gains : ImpedanceGains
        The impedance gains of eq 11.
    tp : TorquePrimitive, optional
        The torque primitive over the batch (batch size B), whose output is
        tau_f of eq 11; None for tau_f = 0.
    learning : LearningGains, optional
        alpha_t, beta_t of eq 15 (and alpha_r, beta_r of its orientation
        channel), to update ``tp`` online by eqs 13-14; None to execute
        without learning.
    log_stride : int
        Record every this many steps (1: the full 1 kHz).
    noise : tuple of ndarray, optional
        Sensor noise, position (T, B, 3) [m] and velocity (T, B, 3) [m/s],
        added to the measured tip position and velocity. The controller, the
        learner and e_p all see the measured values, as on the real robot;
        the logged ``p`` is the true position, the logged ``e`` the measured
        error.
    engine : {"auto", "native", "numpy"}
        ``"native"``: the loop in C inside MuJoCo's step (:mod:`cmpx.native`);
        ``"numpy"``: :func:`_numpy_loop`; ``"auto"``: native when it is
        available and ``sim`` steps plainly (:meth:`SceneBatch.steps_plainly`),
        else numpy.

    Returns
    -------
    Execution
        e_p (eq 21) per simulation (B,), the failure flags and reasons, and
        the per-step log at ``log_stride``.

    Raises
    ------
    ValueError
        The reference and the batch differ in size, or ``learning`` is given
        without ``tp``.
    """
    native_run = _use_native(sim, engine)
    B, T = sim.nsim, ref.n_steps
    if ref.p.shape[0] != B:
        raise ValueError(f"reference has {ref.p.shape[0]} simulations, the batch {B}")
    if learning is not None and tp is None:
        raise ValueError("learning needs a torque primitive")
    records = _Records.allocate(B, T, sim.model.nu, log_stride)
    phase = tp.phase_features(ref.s) if tp is not None else None
    # eq 14 does not depend on the errors: run it ahead when P allows
    schedule = tp.gain_schedule(*phase[1:]) if learning is not None else None
    run = _Run(sim, ref, gains, tp, learning, log_stride, noise, phase,
               None if schedule is None else schedule[0])
    sim.reset()
    (_native_loop if native_run else _numpy_loop)(run, records)
    final = sim.state()
    if schedule is not None:
        tp.set_covariance_after(schedule[1])
    return _outcome(sim, ref, records, log_stride, final.depth)


@dataclass
class _Run:
    """What one execution's loop is given (see :func:`execute`'s parameters);
    ``phase`` is the TP's :meth:`~TorquePrimitive.phase_features` of ``ref.s``
    and ``step_gains`` eq 14's gains run ahead, or None."""

    sim: SceneBatch
    ref: DesiredMotion
    gains: ImpedanceGains
    tp: TorquePrimitive | None
    learning: LearningGains | None
    log_stride: int
    noise: tuple[np.ndarray, np.ndarray] | None
    phase: tuple | None
    step_gains: np.ndarray | None


@dataclass
class _Records:
    """What a loop fills in, step-major: the pose errors ``errors`` (T, B, 6)
    [p_d - p, orientation error] (each step's e is a row of it), the contact
    force ``force`` (T, B), the saturated joint-steps ``saturated`` (B, n),
    and ``log``: the fields of :data:`LOG_FIELDS` that are copies of state
    the next step overwrites, (B, K, ...) at every log step (the rest comes
    from the reference and from ``errors`` at the end)."""

    errors: np.ndarray
    force: np.ndarray
    saturated: np.ndarray
    log: dict[str, np.ndarray]

    @classmethod
    def allocate(cls, B: int, T: int, nu: int, log_stride: int) -> _Records:
        """Zeroed records of B simulations over T steps, n = ``nu`` joints."""
        n_log = (T + log_stride - 1) // log_stride
        log = {k: np.zeros((B, n_log, *(nu if d == "n" else d for d in LOG_FIELDS[k])))
               for k in ("q", "q_dot", "tau_u", "tau_f", "p", "contact_force", "depth")}
        return cls(errors=np.zeros((T, B, 6)), force=np.zeros((T, B)),
                   saturated=np.zeros((B, nu), dtype=np.int64), log=log)


def _outcome(sim: SceneBatch, ref: DesiredMotion, records: _Records, log_stride: int,
             final_depth: np.ndarray) -> Execution:
    """The :class:`Execution` of filled ``records``: e_p, the error and force
    summaries, the failures and the whole log."""
    B, T = sim.nsim, ref.n_steps
    errors, force, log = records.errors, records.force, records.log
    n_log = log["q"].shape[1]
    logged = slice(0, T, log_stride)
    e_p, norms = tracking_error(errors[:, :, :3])
    log["t"] = np.broadcast_to(ref.t[logged], (B, n_log)).copy()
    log["p_d"] = ref.p[:, logged].copy()
    log["e"] = np.swapaxes(errors[logged, :, :3], 0, 1).copy()
    log["e_rot"] = np.swapaxes(errors[logged, :, 3:], 0, 1).copy()
    return Execution(
        e_p=e_p,
        mean_error=e_p / T,
        max_error=norms.max(axis=0, initial=0.0),
        max_contact_force=force.max(axis=0, initial=0.0),
        peak_contact_force=windowed_peak(force, round(PEAK_WINDOW / sim.model.opt.timestep)),
        final_depth=final_depth,
        saturated_steps=records.saturated.sum(axis=1),
        failed=sim.failed.copy(),
        reason=list(sim.reason),
        log={k: log[k] for k in LOG_FIELDS},
    )


def _numpy_loop(run: _Run, records: _Records) -> None:
    """The 1 kHz loop in numpy over the batch (see the module docstring): fills
    ``records`` and updates ``run.tp`` in place."""
    sim, ref, gains, tp, learning = run.sim, run.ref, run.gains, run.tp, run.learning
    log_stride, noise, step_gains = run.log_stride, run.noise, run.step_gains
    errors, force, saturated, log = records.errors, records.force, records.saturated, records.log
    B, T, nu = sim.nsim, ref.n_steps, sim.model.nu
    zeros6 = np.zeros((B, 6))
    tau_zero = np.zeros((B, nu))
    orientation = OrientationError(ref.R_d)
    work = ImpedanceWork((B,), nu)
    # The desired velocity [dp_d, 0] step-major, so that e_dot = it - v in one call.
    ref_v = np.zeros((T, B, 6))
    ref_v[:, :, :3] = np.swapaxes(ref.pd, 0, 1)
    ref_p = np.ascontiguousarray(np.swapaxes(ref.p, 0, 1))
    e_dot = np.zeros((B, 6))
    if tp is not None:
        psi_n, psi, active = run.phase
        tau_f_out = np.zeros((B, 1, nu))
        tp_work = np.empty_like(tp.covariance)
    # The rows of J^T the feedback error uses: the position's, and the
    # orientation's only when its gains are on (the paper's law skips them).
    rows = 6 if learning is not None and learning.rotational else 3
    if learning is not None:
        alpha, beta = learning.alpha_t, learning.beta_t
        alpha_r, beta_r = learning.alpha_r, learning.beta_r
        wrench, eps = np.zeros((B, rows, 1)), np.zeros((B, nu, 1))
        wrench_col, eps_col, e_vel = wrench[:, :3, 0], eps[:, :, 0], e_dot[:, :3]
        wrench_rot, e_omega = wrench[:, 3:, 0], e_dot[:, 3:]
    views = sim.state(copy=False)  # SceneBatch hands out the same views at every step
    Jt_task = np.swapaxes(views.J[:, :rows], 1, 2)
    for j in range(T):
        st = sim.state(copy=False)
        e = errors[j]
        e_pos = np.subtract(ref_p[j], st.p, out=e[:, :3])
        orientation(st.R, out=e[:, 3:])
        np.subtract(ref_v[j], st.v, out=e_dot)
        if noise is not None:
            e_pos -= noise[0][j]
            e_dot[:, :3] -= noise[1][j]
        tau_f = tp.predict_from(psi_n[j], out=tau_f_out) if tp is not None else tau_zero
        out = impedance_torque(gains, st.J, st.M, e, e_dot, zeros6, st.q_dot, tau_f,
                               sim.tau_limit, work=work)
        if learning is not None and active[j]:
            # eq 15: epsilon = J_p^T (alpha_t (p_d - p) + beta_t (dp_d - dp)), and
            # with the orientation channel + J_o^T (alpha_r e_o + beta_r (0 - omega))
            np.multiply(e_pos, alpha, out=wrench_col)
            wrench_col += beta * e_vel
            if rows == 6:
                np.multiply(e[:, 3:], alpha_r, out=wrench_rot)
                wrench_rot += beta_r * e_omega
            np.matmul(Jt_task if st is views else np.swapaxes(st.J[:, :rows], 1, 2), wrench,
                      out=eps)
            if step_gains is not None:
                tp.update_from_gain(step_gains[j], eps_col, work=tp_work)
            else:
                tp.update_from(psi[j], True, eps_col, work=tp_work)
        force[j] = st.contact_force
        saturated += out.saturated
        if j % log_stride == 0:
            k = j // log_stride
            log["q"][:, k], log["q_dot"][:, k] = st.q, st.q_dot
            log["tau_u"][:, k], log["tau_f"][:, k] = out.tau_u, tau_f
            log["p"][:, k] = st.p
            log["contact_force"][:, k], log["depth"][:, k] = st.contact_force, st.depth
        sim.step(out.tau_u)


_cookies = itertools.count(1)
_warned: list[str] = []


def _use_native(sim: SceneBatch, engine: str) -> bool:
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "numpy":
        return False
    if not sim.steps_plainly():
        if engine == "native":
            raise ValueError("engine='native' steps inside MuJoCo: it needs a SceneBatch whose "
                             "step is not overridden, of a scene with userdata slots")
        return False
    if native.load() is None:
        if engine == "native":
            raise RuntimeError(f"the native loop is unavailable: {native.unavailable()}")
        if not _warned:
            _warned.append(native.unavailable())
            print(f"cmpx: the native loop is unavailable ({native.unavailable()}); "
                  "running the numpy loop (same results up to rounding, slower)",
                  file=sys.stderr, flush=True)
        return False
    return True


def _pointer(a: np.ndarray | None, dtype, writable: bool = True) -> int | None:
    if a is None:
        return None
    if a.dtype != dtype or not a.flags.c_contiguous or (writable and not a.flags.writeable):
        raise ValueError(f"native loop: an array is not C-contiguous {dtype}"
                         f"{' and writable' if writable else ''}")
    return a.ctypes.data


def _native_loop(run: _Run, records: _Records) -> None:
    """One execution in :mod:`cmpx.native`'s loop: the same records as the numpy
    loop of :func:`execute`, the TP updated in place; the batch stepped through
    the whole reference in one call, MuJoCo calling the loop's control callback
    at every step."""
    sim, T = run.sim, run.ref.n_steps
    B, nu = sim.nsim, sim.model.nu
    if nu > native.NMAX:
        raise ValueError(f"native loop: at most {native.NMAX} joints, got {nu}")
    keep: list[np.ndarray] = []  # every array the struct points into, alive until the call
    L = native.Loop()
    L.cookie = float(next(_cookies))
    # loop.c takes n from the model (m->nv) and steps only a model of this size
    L.nsim, L.nv, L.nsteps, L.log_stride = B, sim.model.nv, T, run.log_stride
    L.nlog = records.log["q"].shape[1]
    L.tip_site, L.depth_site, L.root_body, L.sensor_adr = sim.native_ids
    _fill_control(L, run, keep)
    if run.tp is not None:
        _fill_primitive(L, run, keep)
    _fill_records(L, records)
    step, fail_kind, fail_step = (np.zeros(B, np.int32) for _ in range(3))
    expected = np.zeros(B)
    L.step, L.fail_kind, L.fail_step = (_pointer(a, np.int32) for a in (step, fail_kind, fail_step))
    L.expected_time = _pointer(expected, np.float64)
    L.warnings = _held(keep, np.zeros(B, np.int32), np.int32, True)
    L.basis = _held(keep, np.zeros((B, 36)), np.float64, True)

    sim.userdata[:, 0] = np.arange(B)
    sim.userdata[:, 1] = L.cookie
    if T:
        with native.control_callback(L):
            sim.batch.step(nstep=T, stage=mujoco.mjtStage.mjSTAGE_VEL)
    sim.userdata[:, 1] = 0.0
    sim.stepped_natively(T, step, fail_kind, fail_step, expected)


def _held(keep: list[np.ndarray], a, dtype=np.float64, writable: bool = False) -> int:
    """The address of ``a`` as a C-contiguous ``dtype`` array, kept alive in
    ``keep`` (the loop's inputs are const unless ``writable``)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    keep.append(a)
    return _pointer(a, dtype, writable)


def _fill_control(L, run: _Run, keep: list[np.ndarray]) -> None:
    """The struct's reference, sensor noise and eq 11's gains, limits and
    orientation target."""
    gains, ref, noise = run.gains, run.ref, run.noise
    k, root, damping = gain_vectors(gains.kp_pos, gains.kp_rot, gains.damping_ratio)
    L.kp[:], L.root[:], L.damping[:], L.kn = list(k), list(root), list(damping), gains.kn
    L.tau_limit[:run.sim.model.nu] = [float(x) for x in run.sim.tau_limit]
    L.orient_map[:] = OrientationError(ref.R_d).map.ravel().tolist()
    L.ref_p = _held(keep, np.swapaxes(ref.p, 0, 1))
    L.ref_v = _held(keep, np.swapaxes(ref.pd, 0, 1))
    if noise is not None:
        L.noise_p, L.noise_v = _held(keep, noise[0]), _held(keep, noise[1])


def _fill_primitive(L, run: _Run, keep: list[np.ndarray]) -> None:
    """The struct's TP (eq 12, updated in place through its arrays) and, when
    learning, eq 15's gains and eqs 13-14's settings."""
    tp, learning, B = run.tp, run.learning, run.sim.nsim
    f64 = np.float64
    psi_n, psi, active = run.phase
    L.nkernels = tp.n_kernels
    L.psi_n, L.active, L.psi = (_held(keep, psi_n), _held(keep, active, np.uint8),
                                _held(keep, psi))
    L.weights = _pointer(tp.weights, f64)
    L.covariance = _pointer(tp.covariance, f64)
    if learning is None:
        return
    L.learn = 1

    def per_sim(g):  # scalars or per-simulation (B, 1) gains (a gain sweep in one batch)
        return _held(keep, np.broadcast_to(np.asarray(g, dtype=f64), (B, 3)))

    L.alpha, L.beta = per_sim(learning.alpha_t), per_sim(learning.beta_t)
    if learning.rotational:  # else NULL: loop.c skips the rotational rows
        L.alpha_r, L.beta_r = per_sim(learning.alpha_r), per_sim(learning.beta_r)
    L.forgetting = tp.forgetting
    L.has_cap = tp.max_covariance is not None
    L.cap = tp.max_covariance or 0.0
    if run.step_gains is not None:
        L.gain = _held(keep, run.step_gains)


def _fill_records(L, records: _Records) -> None:
    """The struct's pointers into the records the loop writes."""
    f64 = np.float64
    L.errors, L.force = _pointer(records.errors, f64), _pointer(records.force, f64)
    L.saturated = _pointer(records.saturated, np.int64)
    for name in ("q", "q_dot", "tau_u", "tau_f", "p", "contact_force", "depth"):
        setattr(L, "log_" + {"q_dot": "qd", "contact_force": "force"}.get(name, name),
                _pointer(records.log[name], f64))
