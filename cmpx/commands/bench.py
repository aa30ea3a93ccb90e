"""``cmpx bench``: how close the batched learning loop gets to MuJoCo's own stepping.

In one process, for each batch size of ``bench.sizes`` (the selected holes
repeated, as holes x seeds: the seed does not change a simulation), on
``nthread`` MuJoCo threads:

* ``bare``: the batch stepped and nothing else, replaying the torques the
  loop applied, so that the physics (contacts included) is the loop's own;
  the faster of MuJoCo's two ways, a Python loop of
  :meth:`mujoco.batch.Batch.step` (with the stage the loop uses) and one
  :meth:`mujoco.batch.Batch.rollout` of the whole torque sequence;
* ``loop``: the full learning loop, :func:`cmpx.execution.execute` with the
  TP learning online (controller, TP update, error, logging at the default
  ``log.rate_hz``), from a fresh TP, in the configured ``engine`` (native:
  the loop in C inside MuJoCo's step; the numpy loop is timed once more at
  ``sizes[0]`` for reference);

and once, at ``sizes[0]`` simulations,

* ``naive``: the same controller in a per-simulation Python loop (one MjData
  per simulation, the plain functions on batches of one), for reference, over
  ``bench.naive_steps`` steps.

Each of bare and loop is measured ``bench.repeats`` times, interleaved, and
the fastest counts (other processes may share the CPUs). Prints
simulation-steps/s, the ratios loop/bare and loop/naive, the wall time of one
epoch of all the holes and its real-time factor; writes ``bench.csv`` (columns
case, nsim, nthread, sim_steps_per_s) into the run directory and nowhere else
(``make bench`` gives it ``results/bench/``, the committed measurement).
"""

from __future__ import annotations

import copy
import csv
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from cmpx import native
from cmpx.config import CmpxConf
from cmpx.control import impedance_torque, orientation_error
from cmpx.execution import execute
from cmpx.learner import Setup
from cmpx.output.atomic import atomic_open
from cmpx.primitives import feedback_error
from cmpx.sim.batch import SceneBatch
from cmpx.sim.scene import CONTACT_SENSOR, PEG_TIP_SITE, START_KEY
from cmpx.tasks.motion import Motion

COLUMNS = ("case", "nsim", "nthread", "sim_steps_per_s")


@dataclass
class SizeTiming:
    """The fastest of the repeats at one batch size [s for ``steps`` steps].

    Attributes
    ----------
    nsim : int
        Simulations in the batch.
    nthread : int
        MuJoCo threads the batch ran on.
    step, rollout, loop : float
        Bare stepping by :meth:`mujoco.batch.Batch.step`, by one
        :meth:`mujoco.batch.Batch.rollout`, and the learning loop [s].
    """

    nsim: int
    nthread: int
    step: float
    rollout: float
    loop: float

    @property
    def bare(self) -> float:
        """The faster of MuJoCo's two ways [s]."""
        return min(self.step, self.rollout)


@dataclass
class BenchReport:
    """What ``cmpx bench`` measured.

    Attributes
    ----------
    conf : CmpxConf
        The config (``bench``, ``nthread``).
    holes : int
        The selected holes.
    steps, full_steps : int
        Steps per measurement, and of a whole epoch.
    engine : str
        The loop engine timed, ``native`` or ``numpy``.
    sizes : list of SizeTiming
        One per ``bench.sizes``.
    numpy_loop : float or None
        With the native engine: the numpy loop at ``sizes[0]`` [s], for
        reference (not in the CSV).
    naive : float
        The per-simulation Python loop at ``sizes[0]`` [s for ``naive_steps``].
    naive_steps : int
    """

    conf: CmpxConf
    holes: int
    steps: int
    full_steps: int
    engine: str
    sizes: list[SizeTiming]
    numpy_loop: float | None
    naive: float
    naive_steps: int

    @property
    def rows(self) -> list[dict]:
        """The rows of ``bench.csv`` (keys COLUMNS; rates in sim-steps/s)."""
        rows = []
        for t in self.sizes:
            for case, seconds in (("bare", t.bare), ("loop", t.loop)):
                rows.append({"case": case, "nsim": t.nsim, "nthread": t.nthread,
                             "sim_steps_per_s": t.nsim * self.steps / seconds})
        size0 = self.sizes[0].nsim
        rows.append({"case": "naive", "nsim": size0, "nthread": 1,
                     "sim_steps_per_s": size0 * self.naive_steps / self.naive})
        return rows


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Run ``cmpx bench``: time bare stepping, the learning loop and the naive loop.

    Parameters
    ----------
    conf : CmpxConf
        The composed config; ``conf.bench`` holds the batch sizes, steps
        and repeats, ``conf.nthread`` and ``conf.engine`` the threads and
        the loop engine.
    out_dir : Path
        The run directory, which gets ``bench.csv``.
    """
    report = compute(conf)
    print(format(report))
    path = write(report, out_dir)
    print(f"wrote {path}")


def compute(conf: CmpxConf) -> BenchReport:
    """Time bare stepping and the learning loop at each batch size, and the naive loop.

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    BenchReport

    Notes
    -----
    Rates are simulation-steps per wall-clock second (a batch step of B
    simulations counts B).
    """
    bc = conf.bench
    setup = Setup.from_conf(conf)
    selected = list(conf.task.only) if conf.task.only is not None else list(range(len(setup.holes)))
    full_steps = setup.reference.n_steps
    steps = full_steps if bc.steps is None else min(bc.steps, full_steps)
    engine = "native" if conf.engine != "numpy" and native.load() is not None else "numpy"
    # The torques the loop applies, recorded once for the distinct holes (a
    # simulation's trajectory does not depend on its batch-mates).
    distinct = _first_steps(setup.reference.take(selected), steps)
    sim = _batch(setup, selected)
    recorded = execute(sim, distinct, setup.gains, setup.torque_primitive(len(selected)),
                       setup.learning, log_stride=1).log["tau_u"]  # (H, steps, n)
    del sim
    sizes = [_time_size(setup, selected, recorded, size, steps, bc.repeats, engine)
             for size in bc.sizes]
    which = [selected[k] for k in np.resize(np.arange(len(selected)), bc.sizes[0])]
    numpy_loop = None
    if engine == "native":  # the reference implementation, for comparison
        sim = _batch(setup, which)
        ref = _first_steps(setup.reference.take(which), steps)
        numpy_loop = min(_time_loop(sim, ref, setup, "numpy") for _ in range(bc.repeats))
        del sim
    naive_steps = min(bc.naive_steps, steps)
    return BenchReport(conf=conf, holes=len(selected), steps=steps, full_steps=full_steps,
                       engine=engine, sizes=sizes, numpy_loop=numpy_loop,
                       naive=_time_naive(setup, which, naive_steps), naive_steps=naive_steps)


def _time_size(setup: Setup, selected: list[int], recorded: np.ndarray, size: int, steps: int,
               repeats: int, engine: str) -> SizeTiming:
    """Bare stepping, one rollout and the loop at one batch size, each the fastest of
    ``repeats`` (interleaved, so a busy spell of the machine hits all three)."""
    which = np.resize(np.arange(len(selected)), size)
    ref = _first_steps(setup.reference.take([selected[k] for k in which]), steps)
    sim = _batch(setup, [selected[k] for k in which])
    tau = np.ascontiguousarray(np.swapaxes(recorded[which], 0, 1))  # (steps, size, n)
    stepped, rolled, loop = [], [], []
    for _ in range(repeats):
        stepped.append(_time_bare(sim, tau))
        rolled.append(_time_rollout(sim, tau))
        loop.append(_time_loop(sim, ref, setup, engine))
    return SizeTiming(size, sim.batch.nthread, min(stepped), min(rolled), min(loop))


def format(report: BenchReport) -> str:
    """The table ``cmpx bench`` prints: sim-steps/s per case and size, the ratios, one epoch.

    Parameters
    ----------
    report : BenchReport

    Returns
    -------
    str
        Lines joined by newlines.
    """
    r, conf, steps = report, report.conf, report.steps
    dt = conf.robot.timestep
    lines = [f"cmpx bench: {r.holes} holes, {steps} steps of {dt * 1e3:g} ms per measurement "
             f"(an epoch is {r.full_steps}), best of {conf.bench.repeats}, "
             f"nthread={conf.nthread}{' (all cores)' if conf.nthread == 0 else ''}, loop "
             f"engine {r.engine}",
             f"  {'case':<6} {'nsim':>5} {'sim-steps/s':>12} {'us/batch-step':>14} "
             f"{'loop/bare':>10}"]
    for t in r.sizes:
        size = t.nsim
        lines += [f"  {'':<6} {'':>5} bare by Batch.step {size * steps / t.step:.0f}, "
                  f"by Batch.rollout {size * steps / t.rollout:.0f} sim-steps/s",
                  f"  {'bare':<6} {size:>5} {size * steps / t.bare:>12.0f} "
                  f"{t.bare / steps * 1e6:>14.1f}",
                  f"  {'loop':<6} {size:>5} {size * steps / t.loop:>12.0f} "
                  f"{t.loop / steps * 1e6:>14.1f} {t.bare / t.loop:>10.3f}"]
    first = r.sizes[0]
    size0 = first.nsim
    bare0, loop0 = size0 * steps / first.bare, size0 * steps / first.loop
    overhead = (size0 / loop0 - size0 / bare0) * 1e6
    lines.append(f"  at nsim={size0}: the physics {size0 / bare0 * 1e6:.1f} us per batch step, "
                 f"the controller, TP, errors and logging on top of it {overhead:.1f} us")
    if r.numpy_loop is not None:
        rate = size0 * steps / r.numpy_loop
        lines.append(f"  {'numpy':<6} {size0:>5} {rate:>12.0f} "
                     f"{r.numpy_loop / steps * 1e6:>14.1f} {rate / bare0:>10.3f}   "
                     "(engine=numpy, for reference; not in the CSV)")
    naive_rate = size0 * r.naive_steps / r.naive
    lines += [f"  {'naive':<6} {size0:>5} {naive_rate:>12.0f} "
              f"{r.naive / r.naive_steps * 1e6:>14.1f}   ({r.naive_steps} steps, one "
              "simulation at a time)",
              f"ratios at nsim={size0}: loop/bare {loop0 / bare0:.3f}, "
              f"loop/naive {loop0 / naive_rate:.2f}"]
    if len(r.sizes) > 1:
        lines.append("loop sim-steps/s by batch size: "
                     + ", ".join(f"{t.nsim}: {t.nsim * steps / t.loop:.0f}" for t in r.sizes))
    return "\n".join([*lines, _format_epoch(r)])


def _format_epoch(r: BenchReport) -> str:
    """One epoch of every selected hole: the loop at that batch size (or the nearest
    measured one, per simulation-step), for the task's whole epoch."""
    per_step = {t.nsim: t.loop / r.steps for t in r.sizes}
    holes, full_steps = r.holes, r.full_steps
    if holes in per_step:
        epoch = per_step[holes] * full_steps
    else:
        nearest = min(per_step, key=lambda n: abs(n - holes))
        epoch = per_step[nearest] / nearest * holes * full_steps
    simulated = (full_steps - 1) * r.conf.robot.timestep
    return (f"one epoch of all {holes} holes ({full_steps} steps, {simulated:g} s simulated): "
            f"{epoch:.2f} s wall, real-time factor {simulated / epoch:.2f} per simulation "
            f"({holes * simulated / epoch:.1f} simulated s per wall s for the batch)")


def write(report: BenchReport, out_dir: Path) -> Path:
    """``bench.csv`` into ``out_dir``; its path.

    Parameters
    ----------
    report : BenchReport
    out_dir : Path
        The run directory.

    Returns
    -------
    Path
    """
    path = Path(out_dir) / "bench.csv"
    with atomic_open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for r in report.rows:
            writer.writerow({**r, "sim_steps_per_s": f"{r['sim_steps_per_s']:.1f}"})
    return path


def _batch(setup: Setup, holes: list[int]) -> SceneBatch:
    """The simulations of these holes (indices into ``setup.holes``), the task's
    bodies placed at each (the peg-in-hole's hole block; none for reach)."""
    scene, positions = setup.task_model.scene, setup.holes[holes]
    return SceneBatch(setup.model, positions, nthread=setup.nthread,
                      placement=scene.placement(setup.model, positions),
                      depth_site=scene.depth_site_id(setup.model))


def _first_steps(ref, steps: int) -> Motion:
    """The first ``steps`` steps of a reference (every hole), any task's."""
    return Motion(ref.t[:steps], ref.s[:steps], ref.p[:, :steps], ref.pd[:, :steps],
                  ref.pdd[:, :steps], ref.R_d)


def _time_bare(sim: SceneBatch, tau: np.ndarray) -> float:
    """Seconds to step the batch through the recorded torques ``tau`` (steps, B, n) [Nm]."""
    sim.reset()
    batch, ctrl, stage = sim.batch, sim.ctrl, mujoco.mjtStage.mjSTAGE_VEL
    start = time.perf_counter()
    for row in tau:
        ctrl[...] = row
        batch.step(nstep=1, stage=stage)
    return time.perf_counter() - start


def _time_rollout(sim: SceneBatch, tau: np.ndarray) -> float:
    """Seconds of one Batch.rollout through the recorded torques ``tau`` (steps, B, n) [Nm]."""
    sim.reset()
    control = np.ascontiguousarray(np.swapaxes(tau, 0, 1))  # (B, steps, n)
    out = {"qpos": np.zeros((sim.nsim, len(tau), sim.model.nq))}  # the smallest record
    start = time.perf_counter()
    sim.batch.rollout(nstep=len(tau), control=control,
                      control_spec=int(mujoco.mjtState.mjSTATE_CTRL), record=["qpos"], out=out)
    return time.perf_counter() - start


def _time_loop(sim: SceneBatch, ref: Motion, setup: Setup, engine: str) -> float:
    """Seconds of one learning execution from a fresh TP."""
    tp = setup.torque_primitive(sim.nsim)
    start = time.perf_counter()
    execute(sim, ref, setup.gains, tp, setup.learning, setup.log_stride, engine=engine)
    return time.perf_counter() - start


def _time_naive(setup: Setup, holes: list[int], steps: int) -> float:
    """Seconds of ``steps`` steps of the learning loop, one simulation at a time.

    Parameters
    ----------
    setup : Setup
        The learning setup (model, reference, gains, learning rates).
    holes : list of int
        Indices of the holes, one simulation each.
    steps : int
        Number of control steps to time.

    Returns
    -------
    float
        Wall-clock seconds.

    Notes
    -----
    Each simulation has its own model (its hole moved there) and MjData; per
    step and simulation: mj_step1 (positions and velocities at the current
    state, as the batch's stage), the Jacobian and inertia from MuJoCo's
    functions, eq 11 by :func:`impedance_torque`, the TP's predict (eq 12)
    and update (eqs 13-14) with the error of eq 15, then mj_step2.
    """
    base = setup.model
    tip = base.site(PEG_TIP_SITE).id
    sensor = base.sensor_adr[base.sensor(CONTACT_SENSOR).id]
    ref = setup.reference.take(holes)
    models, datas, tps = [], [], []
    for h in holes:
        m = copy.copy(base)
        for body, rows in setup.task_model.scene.placement(m, setup.holes[[h]]).items():
            m.body_pos[body] = rows[0]  # the task's bodies at this hole, as set_hole does
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key(START_KEY).id)
        mujoco.mj_forward(m, d)
        models.append(m)
        datas.append(d)
        tps.append(setup.torque_primitive(1))
    nv = base.nv
    jacp, jacr, M = np.zeros((3, nv)), np.zeros((3, nv)), np.zeros((nv, nv))
    limit = np.asarray(base.actuator_ctrlrange[:, 1], dtype=float)
    R_d, zeros6 = np.asarray(ref.R_d)[None], np.zeros((1, 6))
    e_p = np.zeros(len(holes))
    gains, learning = setup.gains, setup.learning
    start = time.perf_counter()
    for j in range(steps):
        s = ref.s[j]
        for b, (m, d, tp) in enumerate(zip(models, datas, tps, strict=True)):
            mujoco.mj_step1(m, d)
            mujoco.mj_jacSite(m, d, jacp, jacr, tip)
            mujoco.mj_fullM(m, d, M)
            J = np.concatenate([jacp, jacr])[None]
            p, R = d.site_xpos[tip][None], d.site_xmat[tip].reshape(1, 3, 3)
            v = J[0] @ d.qvel
            e_pos = ref.p[b:b + 1, j] - p
            e = np.concatenate([e_pos, orientation_error(R_d, R)], axis=1)
            e_dot = np.concatenate([ref.pd[b:b + 1, j] - v[:3], -v[None, 3:]], axis=1)
            tau_f = tp.predict(s)
            out = impedance_torque(gains, J, M[None], e, e_dot, zeros6, d.qvel[None], tau_f,
                                   limit)
            eps = feedback_error(J[:, :3], ref.p[b:b + 1, j], p, ref.pd[b:b + 1, j], v[None, :3],
                                 learning.alpha_t, learning.beta_t)
            tp.update(s, eps)
            e_p[b] += np.sqrt(e_pos @ e_pos[0])[0]
            _ = d.sensordata[sensor]
            d.ctrl[:] = out.tau_u[0]
            mujoco.mj_step2(m, d)
    return time.perf_counter() - start
