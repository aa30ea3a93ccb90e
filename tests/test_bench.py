"""`cmpx bench`: it runs and writes its table and its log; the batched loop's
results do not depend on the MuJoCo thread count, and the fast loop computes
what the plain one does."""

import csv
import dataclasses

import numpy as np
import pytest

from cmpx.config import default_conf
from cmpx.execution import LearningGains, execute
from cmpx.primitives import TorquePrimitive
from cmpx.provenance import library_versions
from cmpx.sim import compile_scene
from cmpx.sim.batch import SceneBatch
from cmpx.tasks.peg_in_hole import hole_reference, impedance_gains

CONF = default_conf()
HOLES = np.asarray(CONF.task.holes)


@pytest.mark.slow
def test_bench_runs_and_writes_the_csv(cmpx):
    out = cmpx("bench", "bench.sizes=[2,4]", "bench.steps=40", "bench.naive_steps=5",
               "bench.repeats=1", "nthread=1", "task.only=[0,6]")
    assert out.returncode == 0, out.stderr
    assert "loop/bare" in out.stdout and "loop/naive" in out.stdout
    assert "real-time factor" in out.stdout
    # only in Hydra's run directory: nothing else of the working tree is touched
    (path,) = (cmpx.cwd / "results" / "bench").rglob("bench.csv")
    assert sorted(p.name for p in (cmpx.cwd / "results").iterdir()) == ["bench"]
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["case", "nsim", "nthread", "sim_steps_per_s"]
    assert {(r["case"], r["nsim"]) for r in rows} == {
        ("bare", "2"), ("loop", "2"), ("bare", "4"), ("loop", "4"), ("naive", "2")}
    assert all(float(r["sim_steps_per_s"]) > 0 for r in rows)
    assert all(r["nthread"] == "1" for r in rows)
    # the run's log starts with the library versions, as every command's does
    (log,) = path.parent.glob("bench.log")
    first = log.read_text().splitlines()[0]
    versions = ", ".join(f"{name} {v}" for name, v in library_versions().items())
    assert first.endswith(f"[cmpx][INFO] - bench: library versions: {versions}")


def test_results_are_bit_identical_at_any_thread_count():
    model = compile_scene(CONF.robot, CONF.task)
    task = dataclasses.replace(CONF.task, t_approach=0.3, t_insert=0.2, t_hold=0.1)
    holes = HOLES[[0, 3, 6, 9, 12]]
    ref = hole_reference(task, holes, 0.001)[0]
    gains = impedance_gains(CONF.controller)

    def run(nthread):
        sim = SceneBatch(model, holes, nthread=nthread)
        tp = TorquePrimitive(batch_size=len(holes), s_eps=float(ref.s[-1]), max_covariance=1.0)
        ex = execute(sim, ref, gains, tp, LearningGains(20.0, 20.0), log_stride=1)
        return ex, tp

    (one, tp_one), (two, tp_two) = run(1), run(2)
    assert np.array_equal(one.e_p, two.e_p)
    for name in one.log:
        assert np.array_equal(one.log[name], two.log[name]), name
    assert np.array_equal(tp_one.weights, tp_two.weights)
    assert np.array_equal(tp_one.covariance, tp_two.covariance)


def _plain_execute(sim, ref, gains, tp, learning):
    """The 1 kHz loop written plainly with the public functions, one call per
    equation (the loop as it was before it was made fast), for comparison."""
    from cmpx.control import impedance_torque, orientation_error
    from cmpx.primitives import feedback_error
    from cmpx.sim.scene import PEG_DOWN_MAT

    B, T = sim.nsim, ref.n_steps
    e_p = np.zeros(B)
    taus = np.zeros((B, T, 7))
    sim.reset()
    for j in range(T):
        st = sim.state()
        e_pos = ref.p[:, j] - st.p
        e = np.concatenate([e_pos, orientation_error(PEG_DOWN_MAT, st.R)], axis=1)
        e_dot = np.concatenate([ref.pd[:, j] - st.v[:, :3], -st.v[:, 3:]], axis=1)
        s = ref.s[j]
        tau_f = tp.predict(s)
        out = impedance_torque(gains, st.J, st.M, e, e_dot, np.zeros((B, 6)), st.q_dot, tau_f,
                               sim.tau_limit)
        eps = feedback_error(st.J[:, :3], ref.p[:, j], st.p, ref.pd[:, j], st.v[:, :3],
                             learning.alpha_t, learning.beta_t)
        tp.update(s, eps)
        e_p += np.sqrt(np.einsum("bi,bi->b", e_pos, e_pos))
        taus[:, j] = out.tau_u
        sim.step(out.tau_u)
    return e_p, taus


def test_the_fast_loop_computes_what_the_plain_loop_computes():
    model = compile_scene(CONF.robot, CONF.task)
    task = dataclasses.replace(CONF.task, t_approach=0.3, t_insert=0.2, t_hold=0.1)
    holes = HOLES[[0, 6, 12]]
    ref = hole_reference(task, holes, 0.001)[0]
    gains = impedance_gains(CONF.controller)
    learning = LearningGains(20.0, 20.0)

    def tp():
        return TorquePrimitive(batch_size=3, s_eps=float(ref.s[-1]), max_covariance=1.0)

    fast_tp, plain_tp = tp(), tp()
    fast = execute(SceneBatch(model, holes, nthread=1), ref, gains, fast_tp, learning)
    e_p, taus = _plain_execute(SceneBatch(model, holes, nthread=1), ref, gains, plain_tp, learning)
    # the same arithmetic up to floating-point rounding (grown over 600 steps)
    np.testing.assert_allclose(fast.e_p, e_p, rtol=1e-9)
    np.testing.assert_allclose(fast.log["tau_u"], taus, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fast_tp.weights, plain_tp.weights, rtol=1e-7, atol=1e-9)
    # eq 14 does not see the errors: the schedule run ahead and the per-step update
    # are the same operations on the same P (test_the_torque_primitive_fast_path_...)
    np.testing.assert_array_equal(fast_tp.covariance, plain_tp.covariance)


def test_the_torque_primitive_fast_path_is_bit_identical():
    # Two code paths made one computation: predict_from, update_from and the gain
    # schedule apply predict's and update's IEEE operations, element for element and
    # in the same order (their docstrings' contract), on kernels evaluated by the
    # same functions; so bit for bit is the claim, and a tolerance would hide a
    # reordering. (Also checked on numpy's baseline SIMD and OpenBLAS's generic kernel.)
    rng = np.random.default_rng(5)
    s = np.exp(-2.0 * np.linspace(0, 1.2, 300))  # past s_eps into the hold
    a = TorquePrimitive(batch_size=4, s_eps=float(np.exp(-2.0)), max_covariance=1.0)
    b = TorquePrimitive(batch_size=4, s_eps=float(np.exp(-2.0)), max_covariance=1.0)
    c = TorquePrimitive(batch_size=4, s_eps=float(np.exp(-2.0)), max_covariance=1.0)
    for tp in (a, b, c):
        tp.weights = rng.normal(size=(4, 25, 7)) if tp is a else a.weights
    psi_n, psi, active = b.phase_features(s)
    gains, final = c.gain_schedule(psi, active)
    for j, s_j in enumerate(s):
        tau = a.predict(s_j)
        assert np.array_equal(b.predict_from(psi_n[j]), tau)
        assert np.array_equal(c.predict_from(psi_n[j]), tau)
        eps = rng.normal(size=(4, 7))
        a.update(s_j, eps)
        b.update_from(psi[j], active[j], eps)
        if active[j]:
            c.update_from_gain(gains[j], eps)
    c.set_covariance_after(final)
    for tp in (b, c):
        assert np.array_equal(tp.weights, a.weights)
        assert np.array_equal(tp.covariance, a.covariance)
    # a covariance that differs over the batch cannot be run ahead
    b.covariance = rng.uniform(0.5, 1.0, size=(4, 25, 7))
    assert b.gain_schedule(psi, active) is None
