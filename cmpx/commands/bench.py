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
from cmpx.sim.scene import CONTACT_SENSOR, PEG_DOWN_MAT, PEG_TIP_SITE, START_KEY, set_hole
from cmpx.tasks.peg_in_hole import Reference

COLUMNS = ("case", "nsim", "nthread", "sim_steps_per_s")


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
    dt = setup.conf.robot.timestep
    engine = "native" if conf.engine != "numpy" and native.load() is not None else "numpy"
    print(f"cmpx bench: {len(selected)} holes, {steps} steps of {dt * 1e3:g} ms per measurement "
          f"(an epoch is {full_steps}), best of {bc.repeats}, nthread={conf.nthread}"
          f"{' (all cores)' if conf.nthread == 0 else ''}, loop engine {engine}", flush=True)

    # The torques the loop applies, recorded once for the distinct holes (a
    # simulation's trajectory does not depend on its batch-mates).
    distinct = _first_steps(setup.reference.take(selected), steps)
    sim = SceneBatch(setup.model, setup.holes[selected], nthread=setup.nthread)
    recorded = execute(sim, distinct, setup.gains, setup.torque_primitive(len(selected)),
                       setup.learning, log_stride=1).log["tau_u"]  # (H, steps, n)
    del sim

    rows: list[dict] = []
    per_step: dict[int, float] = {}
    print(f"  {'case':<6} {'nsim':>5} {'sim-steps/s':>12} {'us/batch-step':>14} {'loop/bare':>10}")
    for size in bc.sizes:
        which = np.resize(np.arange(len(selected)), size)
        ref = _first_steps(setup.reference.take([selected[k] for k in which]), steps)
        sim = SceneBatch(setup.model, setup.holes[[selected[k] for k in which]],
                         nthread=setup.nthread)
        nthread = sim.batch.nthread
        tau = np.ascontiguousarray(np.swapaxes(recorded[which], 0, 1))  # (steps, size, n)
        stepped, rolled, loop = [], [], []
        for _ in range(bc.repeats):
            stepped.append(_time_bare(sim, tau))
            rolled.append(_time_rollout(sim, tau))
            loop.append(_time_loop(sim, ref, setup, engine))
        best_bare, best_loop = min(min(stepped), min(rolled)), min(loop)
        print(f"  {'':<6} {'':>5} bare by Batch.step {size * steps / min(stepped):.0f}, "
              f"by Batch.rollout {size * steps / min(rolled):.0f} sim-steps/s")
        per_step[size] = best_loop / steps
        for case, seconds in (("bare", best_bare), ("loop", best_loop)):
            rows.append({"case": case, "nsim": size, "nthread": nthread,
                         "sim_steps_per_s": size * steps / seconds})
        print(f"  {'bare':<6} {size:>5} {size * steps / best_bare:>12.0f} "
              f"{best_bare / steps * 1e6:>14.1f}")
        print(f"  {'loop':<6} {size:>5} {size * steps / best_loop:>12.0f} "
              f"{best_loop / steps * 1e6:>14.1f} {best_bare / best_loop:>10.3f}", flush=True)
        del sim

    size0 = bc.sizes[0]
    which = np.resize(np.arange(len(selected)), size0)
    bare0 = next(r["sim_steps_per_s"] for r in rows if r["case"] == "bare" and r["nsim"] == size0)
    loop0 = next(r["sim_steps_per_s"] for r in rows if r["case"] == "loop" and r["nsim"] == size0)
    overhead = (size0 / loop0 - size0 / bare0) * 1e6
    print(f"  at nsim={size0}: the physics {size0 / bare0 * 1e6:.1f} us per batch step, the "
          f"controller, TP, errors and logging on top of it {overhead:.1f} us")
    if engine == "native":  # the reference implementation, for comparison
        sim = SceneBatch(setup.model, setup.holes[[selected[k] for k in which]],
                         nthread=setup.nthread)
        ref = _first_steps(setup.reference.take([selected[k] for k in which]), steps)
        plain = min(_time_loop(sim, ref, setup, "numpy") for _ in range(bc.repeats))
        rate = size0 * steps / plain
        print(f"  {'numpy':<6} {size0:>5} {rate:>12.0f} {plain / steps * 1e6:>14.1f} "
              f"{rate / bare0:>10.3f}   (engine=numpy, for reference; not in the CSV)")
        del sim
    naive_steps = min(bc.naive_steps, steps)
    naive = _time_naive(setup, [selected[k] for k in which], naive_steps)
    naive_rate = size0 * naive_steps / naive
    rows.append({"case": "naive", "nsim": size0, "nthread": 1, "sim_steps_per_s": naive_rate})
    print(f"  {'naive':<6} {size0:>5} {naive_rate:>12.0f} {naive / naive_steps * 1e6:>14.1f}"
          f"   ({naive_steps} steps, one simulation at a time)")

    rate = {(r["case"], r["nsim"]): r["sim_steps_per_s"] for r in rows}
    print(f"ratios at nsim={size0}: loop/bare {rate['loop', size0] / rate['bare', size0]:.3f}, "
          f"loop/naive {rate['loop', size0] / naive_rate:.2f}")
    if len(bc.sizes) > 1:
        scaling = ", ".join(f"{n}: {rate['loop', n]:.0f}" for n in bc.sizes)
        print(f"loop sim-steps/s by batch size: {scaling}")
    # One epoch of every selected hole: the loop at that batch size (or the
    # nearest measured one, per simulation-step), for the task's whole epoch.
    holes = len(selected)
    if holes in per_step:
        epoch = per_step[holes] * full_steps
    else:
        nearest = min(per_step, key=lambda n: abs(n - holes))
        epoch = per_step[nearest] / nearest * holes * full_steps
    simulated = (full_steps - 1) * dt
    print(f"one epoch of all {holes} holes ({full_steps} steps, {simulated:g} s simulated): "
          f"{epoch:.2f} s wall, real-time factor {simulated / epoch:.2f} per simulation "
          f"({holes * simulated / epoch:.1f} simulated s per wall s for the batch)")

    path = Path(out_dir) / "bench.csv"
    with atomic_open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, "sim_steps_per_s": f"{r['sim_steps_per_s']:.1f}"})
    print(f"wrote {path}")


def _first_steps(ref: Reference, steps: int) -> Reference:
    """The first ``steps`` steps of a reference (every hole)."""
    return Reference(ref.t[:steps], ref.s[:steps], ref.p[:, :steps], ref.pd[:, :steps],
                     ref.pdd[:, :steps], ref.hole_top)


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


def _time_loop(sim: SceneBatch, ref: Reference, setup: Setup, engine: str) -> float:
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
        set_hole(m, setup.holes[h])
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key(START_KEY).id)
        mujoco.mj_forward(m, d)
        models.append(m)
        datas.append(d)
        tps.append(setup.torque_primitive(1))
    nv = base.nv
    jacp, jacr, M = np.zeros((3, nv)), np.zeros((3, nv)), np.zeros((nv, nv))
    limit = np.asarray(base.actuator_ctrlrange[:, 1], dtype=float)
    R_d, zeros6 = PEG_DOWN_MAT[None], np.zeros((1, 6))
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
