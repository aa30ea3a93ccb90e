"""The Franka Emika Panda model (cmpx/sim/panda.py): its kinematics against Franka's
modified DH table, its inertial parameters against the published ones, its limits,
friction and gravity compensation, and the task's reach."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cmpx.config import default_conf
from cmpx.sim import panda
from cmpx.sim import scene as sc

CONF = default_conf(["experiment=panda"])


@pytest.fixture(scope="module")
def arm():
    return panda.build_panda_spec(CONF.robot).compile()


@pytest.fixture(scope="module")
def scene_model():
    return sc.compile_scene(CONF.robot, CONF.task)


def _links(m):
    return [m.body(f"panda_link{k}").id for k in range(1, 8)]


def test_flange_matches_the_modified_dh_table(arm):
    d = mujoco.MjData(arm)
    rng = np.random.default_rng(1)
    for q in rng.uniform(panda.JOINT_LOWER, panda.JOINT_UPPER, size=(50, 7)):
        d.qpos[:] = q
        mujoco.mj_kinematics(arm, d)
        T = panda.dh_flange_pose(q)
        np.testing.assert_allclose(d.site("panda_flange").xpos, T[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(d.site("panda_flange").xmat.reshape(3, 3), T[:3, :3],
                                   rtol=0, atol=1e-9)


def test_dh_table_at_zero_is_franka_s_home_geometry():
    # q = 0: the flange 0.088 m forward of the axis and 0.333 + 0.316 + 0.384 - 0.107 m
    # up, pointing down (Franka's documented zero pose).
    T = panda.dh_flange_pose(np.zeros(7))
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_masses_coms_and_inertias_are_as_published(arm):
    ids = _links(arm)
    # Gaz et al. 2019, Table VIII: 16.062132 kg for links 1-7; the base has none.
    assert arm.body_mass.sum() == pytest.approx(16.062132, abs=1e-9)
    assert arm.body_mass[arm.body("panda_base").id] == 0.0
    for k, (bid, link) in enumerate(zip(ids, panda.LINKS, strict=True)):
        assert arm.body_mass[bid] == pytest.approx(link.mass, abs=1e-12), k
        np.testing.assert_allclose(arm.body_ipos[bid], link.com, rtol=0, atol=1e-12)
        # MuJoCo stores principal moments and axes; rebuild the tensor about the COM.
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, arm.body_iquat[bid])
        R = R.reshape(3, 3)
        tensor = R @ np.diag(arm.body_inertia[bid]) @ R.T
        ixx, ixy, ixz, iyy, iyz, izz = link.inertia
        published = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(tensor, published, rtol=0, atol=1e-9, err_msg=f"link {k + 1}")
    # A few values typed as in the tables, so a slip in LINKS shows.
    assert panda.LINKS[0].inertia[0] == 7.0337e-01 and panda.LINKS[6].mass == 7.35522e-01
    assert panda.LINKS[3].com == (-5.317e-02, 1.04419e-01, 2.7454e-02)


def test_limits_motors_and_gravity_compensation(scene_model):
    m = scene_model
    for k in range(7):
        j = m.joint(f"panda_joint{k + 1}")
        np.testing.assert_allclose(j.range, [panda.JOINT_LOWER[k], panda.JOINT_UPPER[k]])
        a = m.actuator(f"panda_motor{k + 1}")
        np.testing.assert_allclose(a.ctrlrange, [-panda.TORQUE_LIMITS[k], panda.TORQUE_LIMITS[k]])
        np.testing.assert_allclose(a.forcerange, a.ctrlrange)
    np.testing.assert_allclose(panda.TORQUE_LIMITS, [87, 87, 87, 87, 12, 12, 12])
    # Franka's controller compensates the links; the tool stays uncompensated.
    assert all(m.body_gravcomp[b] == 1.0 for b in _links(m))
    assert m.body_gravcomp[m.body(sc.TOOL_BODY).id] == 0.0
    # At rest at the start with zero torque, only the tool's weight pulls (its static
    # torque equals the load's, computed separately from the tool alone).
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(sc.START_KEY).id)
    mujoco.mj_forward(m, d)
    bias = d.qfrc_bias - d.qfrc_gravcomp  # gravity + Coriolis (zero at rest) - compensation
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jacp, None, m.body(sc.TOOL_BODY).id)
    tool_weight = CONF.task.tool_mass * 9.81 * np.array([0, 0, -1.0])
    np.testing.assert_allclose(-bias, jacp.T @ tool_weight, atol=1e-9)


def test_friction_loss_is_the_sigmoid_s_level(scene_model):
    phi1, phi2, phi3 = panda.FRICTION_PHI
    np.testing.assert_allclose(scene_model.dof_frictionloss, phi1 / 2)
    np.testing.assert_allclose(panda.sigmoid_friction(np.zeros(7)), 0.0, atol=1e-15)
    # Far from rest the sigmoid tends to phi_1 (1 - s) and -phi_1 s, s = 1/(1+e^(-phi2 phi3)):
    # symmetric about a small offset, with the Coulomb level phi_1 / 2 either side.
    fast = panda.sigmoid_friction(np.full(7, 50.0))
    slow = panda.sigmoid_friction(np.full(7, -50.0))
    s = 1 / (1 + np.exp(-phi2 * phi3))
    np.testing.assert_allclose(fast, phi1 * (1 - s), rtol=1e-9)
    np.testing.assert_allclose(slow, -phi1 * s, rtol=1e-9)
    np.testing.assert_allclose((fast - slow) / 2, panda.FRICTION_LOSS, rtol=1e-12)


def test_every_hole_is_reached_well_inside_the_joint_limits(scene_model):
    m = scene_model
    lo, hi = panda.JOINT_LOWER, panda.JOINT_UPPER
    task = CONF.task
    starts = [sc.start_configuration(m, task.start)]
    for x, y in task.holes:
        for dz in (task.approach_height, -task.insertion_depth):
            starts.append(sc.solve_ik(m, [x, y, task.hole_top_z + dz]))
    for r in starts:
        assert r.converged
        # at least 25 deg from every limit
        assert np.all(r.q - lo > np.deg2rad(25)) and np.all(hi - r.q > np.deg2rad(25)), r.q


def test_unknown_robot_is_bad_input_listing_the_robots(tmp_path):
    from conftest import run_cmpx_here

    from cmpx.sim.robots import registered

    assert registered() == ["lwr4", "panda"]
    out = tmp_path / "run"
    done = run_cmpx_here("learn", "robot=nosuch", f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "robot/nosuch" in lines[0], done.stderr
    assert "lwr4" in lines[0] and "panda" in lines[0]
    assert not out.exists() and done.stdout == ""


def test_the_native_loop_computes_what_the_numpy_loop_computes(scene_model):
    import dataclasses

    from test_native import HOLES, _agree, _both

    from cmpx import native
    from cmpx.tasks.peg_in_hole import hole_reference, impedance_gains

    if native._compiler() is None:
        pytest.skip("no C compiler")
    task = dataclasses.replace(CONF.task, t_approach=0.3, t_insert=0.2, t_hold=0.1)
    ref = hole_reference(task, HOLES, 0.001)[0]
    out = _both((scene_model, ref, impedance_gains(CONF.controller)))
    _agree(out)
    assert np.abs(out["native"][1].weights).max() > 0.1  # it learned something


def test_a_robot_without_friction_of_its_own_needs_a_value():
    import dataclasses

    lwr = default_conf()
    robot = dataclasses.replace(lwr.robot, frictionloss=None)
    with pytest.raises(ValueError, match="robot.frictionloss: lwr4 has no per-joint friction"):
        sc.compile_scene(robot, lwr.task)
    # the Panda's null is its own per-joint level; a number is every joint's
    panda_conf = dataclasses.replace(CONF.robot, frictionloss=0.3)
    m = panda.build_panda_spec(panda_conf).compile()
    np.testing.assert_allclose(m.dof_frictionloss, 0.3)
