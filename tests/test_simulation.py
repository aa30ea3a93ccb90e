"""The simulated peg-in-hole under eq 11, batched over the 13 holes."""

import dataclasses

import mujoco
import numpy as np
import pytest

from cmpx.config import default_conf
from cmpx.control import ImpedanceGains, null_space_projector, task_inertia
from cmpx.execution import LearningGains, execute
from cmpx.primitives import TorquePrimitive
from cmpx.sim import compile_scene
from cmpx.sim.batch import SceneBatch
from cmpx.tasks.peg_in_hole import hole_reference, impedance_gains

CONF = default_conf()
HOLES = np.asarray(CONF.task.holes)
STIFF = impedance_gains(default_conf(["controller=stiff"]).controller)
COMPLIANT = impedance_gains(CONF.controller)
#: A stiff run must push the tip at least this far into every hole: the
#: reference goes to 35 mm; the tool's weight sags a stiff arm by ~6 mm more.
MIN_STIFF_DEPTH = 0.8 * CONF.task.insertion_depth


@pytest.fixture(scope="module")
def model():
    return compile_scene(CONF.robot, CONF.task)


@pytest.fixture(scope="module")
def reference():
    return hole_reference(CONF.task, HOLES, 0.001)[0]


@pytest.fixture(scope="module")
def runs(model, reference):
    sim = SceneBatch(model, HOLES, nthread=2)
    return {name: execute(sim, reference, gains, log_stride=10)
            for name, gains in (("stiff", STIFF), ("compliant", COMPLIANT))}


@pytest.mark.slow
def test_stiff_control_inserts_the_peg_into_every_hole(runs):
    stiff = runs["stiff"]
    assert not stiff.failed.any(), stiff.reason
    assert np.all(stiff.final_depth > MIN_STIFF_DEPTH), stiff.final_depth


@pytest.mark.slow
def test_compliant_control_sags_by_many_times_the_stiff_error(runs):
    ratio = runs["compliant"].e_p / runs["stiff"].e_p
    assert np.all(ratio >= 3.0), ratio
    # the sag is the tool's weight against 500 N/m: well over a centimetre
    assert np.all(runs["compliant"].mean_error > 0.01)


@pytest.mark.slow
def test_contact_force_zero_in_free_motion_and_nonzero_in_the_hole(runs, reference):
    log = runs["stiff"].log
    free = log["t"][0] < 1.0  # the first half of the approach, far above the holes
    assert np.all(log["contact_force"][:, free] == 0.0)
    # In the hold at the end the stiff arm rests the peg on the bottom of the
    # hole: its reference is 35 mm deep, the tool's weight sags it ~6 mm, the
    # hole is 40 mm deep, so the bottom carries the last ~2 N of the weight.
    # (The resting contact flickers off for single 1 ms steps.)
    hold = log["t"][0] > reference.t[-1] - 0.3
    assert np.all(log["depth"][:, hold] > 0.039)
    force = log["contact_force"][:, hold]
    assert np.all(force.mean(axis=1) > 1.0), force.mean(axis=1)
    assert np.all((force > 0).mean(axis=1) > 0.7)
    # the largest 10 ms mean lies between the resting force and the 1 ms impact peak
    ex = runs["stiff"]
    assert np.all(ex.peak_contact_force <= ex.max_contact_force)
    assert np.all(ex.peak_contact_force >= force.mean(axis=1))


@pytest.mark.slow
def test_no_torque_saturation_at_the_default_gains(runs):
    for run in runs.values():
        assert run.saturated_steps.sum() == 0


def test_null_space_torque_gives_no_task_acceleration(model):
    """N tau changes the joint accelerations but not the tip's (eq 11, ref [42]).

    Friction loss is a constraint whose force depends on the applied torque, so
    it is switched off for this check; the arm is at its start pose, out of contact.
    """
    m = compile_scene(dataclasses.replace(CONF.robot, frictionloss=0.0), CONF.task)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    d.qvel[:] = np.linspace(-0.3, 0.3, 7)
    sim = SceneBatch(m, HOLES[:1], nthread=1)
    sim.reset()
    sim.qvel[:] = d.qvel
    sim.batch.forward()
    st = sim.state()
    Lambda, Minv_Jt = task_inertia(st.J, st.M)
    N = null_space_projector(st.J, Lambda, Minv_Jt)[0]
    tau = np.array([5.0, -3.0, 2.0, 4.0, -1.0, 0.5, 0.3])

    def tip_acceleration(applied):
        d.ctrl[:] = applied
        mujoco.mj_forward(m, d)
        return st.J[0] @ d.qacc  # J qdd; the J_dot q_dot part cancels in the difference

    base = tip_acceleration(np.zeros(7))
    assert np.abs(tip_acceleration(N @ tau) - base).max() < 1e-9
    assert np.abs(tip_acceleration(tau) - base).max() > 1.0  # the same torque unprojected


def test_batched_runs_are_bit_identical_to_each_hole_alone(model):
    """One computation, run on another batch: bit for bit is a real claim.

    MuJoCo steps each simulation of a batch on its own data, and the control
    loop does nothing across simulations: loop.c works one simulation per
    call; the numpy loop's operations over the batch axis are elementwise or
    one BLAS/LAPACK call per simulation's matrix; e_p is accumulated in step
    order (cmpx.execution.tracking_error). So neither the batch's size, its
    other holes nor the thread count enters a simulation's arithmetic. (Also
    checked on the numpy loop, on numpy's baseline SIMD, NPY_DISABLE_CPU_FEATURES,
    and on OpenBLAS's generic kernel, OPENBLAS_CORETYPE=Prescott.)
    """
    task = dataclasses.replace(CONF.task, t_approach=0.4, t_insert=0.3, t_hold=0.1)
    holes = HOLES[[0, 6, 12]]
    ref = hole_reference(task, holes, 0.001)[0]
    s_eps = ref.s[-1]

    def run(index, nthread):
        sim = SceneBatch(model, holes[index], nthread=nthread)
        tp = TorquePrimitive(batch_size=len(index), s_eps=s_eps)
        return execute(sim, ref.take(index), COMPLIANT, tp, LearningGains(20.0, 5.0))

    together = run([0, 1, 2], nthread=2)
    for k in range(3):
        alone = run([k], nthread=1)
        assert alone.e_p[0] == together.e_p[k]
        for name in ("q", "tau_u", "tau_f", "contact_force"):
            assert np.array_equal(alone.log[name][0], together.log[name][k]), name


def test_a_diverging_simulation_is_marked_and_the_others_go_on(model, reference):
    sim = SceneBatch(model, HOLES[:3], nthread=1)
    sim.reset()
    tau = np.zeros((3, 7))
    for step in range(20):
        if step == 5:
            tau[1] = np.nan
        sim.step(tau)
        tau[:] = 0.0
    assert sim.failed.tolist() == [False, True, False]
    assert "non-finite torque" in sim.reason[1]
    for warmup in (0, 1):  # at time 0 and later
        sim.reset()
        for _ in range(warmup):
            sim.step(np.zeros((3, 7)))
        sim.qvel[2] = 1e12  # MuJoCo resets a simulation whose velocity is huge
        sim.step(np.zeros((3, 7)))
        assert sim.failed.tolist() == [False, False, True]
        assert "unstable" in sim.reason[2]


def test_gains_follow_the_controller_config():
    assert STIFF == ImpedanceGains(kp_pos=2500.0, kp_rot=150.0)
    assert COMPLIANT.kp_pos == 500.0


def test_the_windowed_contact_peak_reads_through_a_one_step_impact():
    from cmpx.execution import windowed_peak

    force = np.full((200, 2), 10.0)
    force[50, 0] = 400.0  # a 1 ms impact on a 10 N press
    peak = windowed_peak(force, 10)
    np.testing.assert_allclose(peak, [10.0 + 390.0 / 10, 10.0])
    assert windowed_peak(force[:4], 10).tolist() == [10.0, 10.0]  # shorter: the mean
    assert windowed_peak(np.zeros((0, 3)), 10).shape == (3,)
