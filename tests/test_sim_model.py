"""Fast tests of the MuJoCo model: the LWR-4 arm and the peg-in-hole scene."""

from __future__ import annotations

import dataclasses

import mujoco
import mujoco.batch
import numpy as np
import pytest

from cmpx.config import default_conf
from cmpx.sim import lwr4
from cmpx.sim import scene as sc

CONF = default_conf()
TASK = CONF.task
HOLES = np.asarray(TASK.holes)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return sc.compile_scene(CONF.robot, TASK)


@pytest.fixture(scope="module")
def arm_model() -> mujoco.MjModel:
    return lwr4.build_lwr4_spec(CONF.robot).compile()


def _arm_bodies(m: mujoco.MjModel) -> list[int]:
    return [m.body("lwr_base").id] + [m.body(f"lwr_link{k}").id for k in range(1, 8)]


def _cartesian_pd(m, d, target, K=2000.0, Kr=60.0):
    """Joint torques of a Jacobian-transpose Cartesian PD on the peg tip [Nm]."""
    _, dadr = sc.arm_indices(m)
    sid = m.site(sc.PEG_TIP_SITE).id
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, sid)
    Jp, Jr = jacp[:, dadr], jacr[:, dadr]
    qd = d.qvel[dadr]
    R = d.site_xmat[sid].reshape(3, 3)
    e_r = sc.rotation_vector(sc.PEG_DOWN_MAT @ R.T)
    F = K * (target - d.site_xpos[sid]) - 2 * np.sqrt(K * 5.0) * (Jp @ qd)
    M = Kr * e_r - 2 * np.sqrt(Kr * 0.05) * (Jr @ qd)
    return Jp.T @ F + Jr.T @ M - 0.5 * qd


# --- the arm ---------------------------------------------------------------------------


def test_compiles_with_seven_joints_and_motors(model):
    assert model.nq == model.nv == 7 and model.nu == 7
    assert model.njnt == 7
    for k in range(7):
        j = model.joint(f"lwr_joint{k + 1}")
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(j.range, [-lwr4.JOINT_LIMITS[k], lwr4.JOINT_LIMITS[k]])
        a = model.actuator(f"lwr_motor{k + 1}")
        assert a.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT and a.trnid[0] == j.id
        assert a.gear[0] == 1.0 and a.biastype[0] == mujoco.mjtBias.mjBIAS_NONE
        np.testing.assert_allclose(a.ctrlrange, [-lwr4.TORQUE_LIMITS[k], lwr4.TORQUE_LIMITS[k]])
        np.testing.assert_allclose(a.forcerange, a.ctrlrange)
    np.testing.assert_allclose(lwr4.TORQUE_LIMITS, [176, 176, 100, 100, 100, 38, 38])
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON


def test_joint_parameters_follow_the_robot_config():
    robot = dataclasses.replace(CONF.robot, joint_damping=1.5, frictionloss=0.7, armature=0.2,
                                gravcomp=False, timestep=0.002)
    m = sc.compile_scene(robot, TASK)
    np.testing.assert_allclose(m.dof_damping, 1.5)
    np.testing.assert_allclose(m.dof_frictionloss, 0.7)
    np.testing.assert_allclose(m.dof_armature, 0.2)
    assert m.opt.timestep == 0.002
    links = [m.body(f"lwr_link{k}").id for k in range(1, 8)]
    np.testing.assert_allclose(m.body_gravcomp[links], 0.0)


def test_tool_and_hole_follow_the_task_config():
    task = dataclasses.replace(TASK, tool_mass=2.0, peg_size=0.016, hole_top_z=0.25,
                               hole_depth=0.05, start=[0.45, 0.05, 0.45])
    m = sc.compile_scene(CONF.robot, task)
    assert m.body_mass[m.body(sc.TOOL_BODY).id] == 2.0
    np.testing.assert_allclose(m.geom(sc.PEG_GEOM).size[:2], 0.008)
    table = m.geom(sc.TABLE_GEOM)
    assert table.pos[2] + table.size[2] == pytest.approx(0.20)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(sc.START_KEY).id)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site(sc.HOLE_TOP_SITE).xpos[2], 0.25, atol=1e-12)
    np.testing.assert_allclose(d.site(sc.PEG_TIP_SITE).xpos, task.start, atol=1e-4)


def _saved(m: mujoco.MjModel) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(m), dtype=np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf.tobytes()


def test_a_scene_is_built_from_the_sections_passed_in(model):
    # nothing under cmpx.sim composes a config: the sections are not optional
    with pytest.raises(TypeError):
        sc.compile_scene()
    with pytest.raises(TypeError):
        lwr4.build_lwr4_spec()
    assert _saved(sc.compile_scene(CONF.robot, TASK)) == _saved(model)


def test_the_block_is_compiled_at_the_layouts_centre(model):
    np.testing.assert_array_equal(model.body_pos[sc.hole_body_id(model), :2], [0.55, 0.0])
    one = dataclasses.replace(TASK, holes=[[0.5, 0.1]])
    assert sc.layout_centre(one) == (0.5, 0.1)


def test_gravcomp_on_links_not_on_tool(model):
    links = [model.body(f"lwr_link{k}").id for k in range(1, 8)]
    np.testing.assert_allclose(model.body_gravcomp[links], 1.0)
    assert model.body_gravcomp[model.body(sc.TOOL_BODY).id] == 0.0
    np.testing.assert_allclose(model.body_mass[model.body(sc.TOOL_BODY).id], TASK.tool_mass)


def test_arm_mass_and_inertia_triangle(model, arm_model):
    for m in (model, arm_model):
        assert m.body_mass[_arm_bodies(m)].sum() == pytest.approx(16.0, abs=1e-9)
        # Every body with mass: principal moments obey the triangle inequality.
        for b in range(1, m.nbody):
            if m.body_mass[b] == 0:
                continue
            I = np.sort(m.body_inertia[b])
            assert np.all(I > 0), m.body(b).name
            assert I[0] + I[1] >= I[2] * (1 - 1e-9), m.body(b).name
    # The unscaled CAD set.
    m_cad = lwr4.build_lwr4_spec(CONF.robot, total_mass=None).compile()
    assert m_cad.body_mass[_arm_bodies(m_cad)].sum() == pytest.approx(13.626, abs=1e-3)
    np.testing.assert_allclose(m_cad.body_mass[m_cad.body("lwr_link2").id], 2.3034354)


def test_forward_kinematics_q0(model):
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    flange = d.site("lwr_flange")
    np.testing.assert_allclose(flange.xpos, [0, 0, 1.1785], atol=1e-12)
    assert lwr4.FLANGE_HEIGHT_Q0 == pytest.approx(0.3105 + 0.40 + 0.39 + 0.078)
    np.testing.assert_allclose(flange.xmat.reshape(3, 3), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(d.site(sc.PEG_TIP_SITE).xpos, [0, 0, 1.1785 + sc.TOOL_LENGTH],
                               atol=1e-12)


def test_dh_table_agrees_with_model(arm_model):
    m = arm_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for q in rng.uniform(-lwr4.JOINT_LIMITS, lwr4.JOINT_LIMITS, size=(20, 7)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        T = lwr4.dh_flange_pose(q)
        np.testing.assert_allclose(d.site("lwr_flange").xpos, T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(d.site("lwr_flange").xmat.reshape(3, 3), T[:3, :3],
                                   atol=1e-12)


def test_gravcomp_keeps_arm_without_tool_still(model, arm_model):
    q0 = sc.start_configuration(model, TASK.start).q
    d = mujoco.MjData(arm_model)
    d.qpos[:] = q0
    for _ in range(1000):  # 1 s, zero torques
        mujoco.mj_step(arm_model, d)
    assert np.abs(d.qpos - q0).max() < 1e-6


def test_tool_weight_is_not_compensated(model):
    """At rest the uncompensated generalized force is exactly the tool's gravity torque,
    and with zero torques the arm sags under it."""
    qadr, dadr = sc.arm_indices(model)
    q0 = sc.start_configuration(model, TASK.start).q
    d = mujoco.MjData(model)
    d.qpos[qadr] = q0
    mujoco.mj_forward(model, d)
    tool = model.body(sc.TOOL_BODY).id
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, d, jacp, None, d.xipos[tool], tool)
    tau_tool = jacp.T @ (model.body_mass[tool] * -model.opt.gravity)
    np.testing.assert_allclose(d.qfrc_bias - d.qfrc_gravcomp, tau_tool, atol=1e-9)
    assert abs(tau_tool[1]) > 5.0  # ~6 Nm on the shoulder, over 10x its friction loss
    tip0 = d.site(sc.PEG_TIP_SITE).xpos.copy()
    for _ in range(100):  # 0.1 s, zero torques
        mujoco.mj_step(model, d)
    mujoco.mj_kinematics(model, d)
    assert tip0[2] - d.site(sc.PEG_TIP_SITE).xpos[2] > 0.005


# --- holes and IK ------------------------------------------------------------------


def test_hole_geometry(model):
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    top = sc.hole_top_pos(model, sc.layout_centre(TASK))
    assert top[2] == pytest.approx(TASK.hole_top_z)
    np.testing.assert_allclose(d.site(sc.HOLE_TOP_SITE).xpos, top)
    b, a = sc.block_half_widths(TASK)
    assert a == TASK.peg_size / 2 + TASK.clearance and b == a + sc.HOLE_WALL
    c = TASK.chamfer
    geomid = np.array([-1], dtype=np.int32)

    def ray_z(dx, dy):
        """Height [m] where a ray cast down at (dx, dy) from the hole's axis hits."""
        start = top + [dx, dy, 0.05]
        # flg_static=1: the hole block and the table are static; exclude no body.
        dist = mujoco.mj_ray(model, d, start, [0.0, 0.0, -1.0], None, 1, -1, geomid)
        return start[2] - dist

    for sgn_x, sgn_y in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        # Inside the hole the ray reaches the table (the hole's bottom) ...
        assert ray_z(sgn_x * (a - 1e-4), sgn_y * (a - 1e-4)) == pytest.approx(sc.table_z(TASK))
        # ... on the chamfer it meets the 45 deg slope ...
        for f in (0.25, 0.5, 0.75):
            r = a + f * c
            # abs 1e-8: MuJoCo stores mesh vertices in float32 (nanometres here)
            assert ray_z(sgn_x * r, sgn_y * r) == pytest.approx(top[2] - c + f * c, abs=1e-8)
        # ... and beyond it the block's top.
        assert ray_z(sgn_x * (a + c + 1e-3), sgn_y * (a + c + 1e-3)) == pytest.approx(top[2])


def test_ik_start_pose(model):
    r = sc.start_configuration(model, TASK.start)
    assert r.converged and r.pos_err < 1e-4 and r.rot_err < 1e-3
    assert np.all(np.abs(r.q) <= lwr4.JOINT_SOFT_LIMITS + 1e-9)
    assert r.q[3] > 0  # elbow up
    # The scene's keyframe holds the same pose.
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key(sc.START_KEY).id)
    mujoco.mj_kinematics(model, d)
    np.testing.assert_allclose(d.site(sc.PEG_TIP_SITE).xpos, TASK.start, atol=1e-4)
    np.testing.assert_allclose(d.site(sc.PEG_TIP_SITE).xmat.reshape(3, 3), sc.PEG_DOWN_MAT,
                               atol=1e-3)


@pytest.mark.parametrize("hole", range(len(HOLES)))
def test_ik_above_and_at_depth_of_every_hole(model, hole):
    xy = HOLES[hole]
    top = sc.hole_top_pos(model, xy)
    d = mujoco.MjData(model)
    qadr, _ = sc.arm_indices(model)
    q_prev = None
    for dz in (TASK.approach_height, -TASK.hole_depth):
        r = sc.solve_ik(model, top + [0, 0, dz], q_init=q_prev)
        assert r.converged, (xy, dz, r)
        assert np.all(np.abs(r.q) <= lwr4.JOINT_SOFT_LIMITS + 1e-9)
        assert r.q[3] > 0  # elbow up
        d.qpos[qadr] = r.q
        mujoco.mj_kinematics(model, d)
        # Peg vertical: its axis (the tip site's z) points straight down.
        np.testing.assert_allclose(d.site(sc.PEG_TIP_SITE).xmat.reshape(3, 3)[:, 2], [0, 0, -1],
                                   atol=1e-3)
        q_prev = r.q


# --- batching ----------------------------------------------------------------------


def test_batch_moves_hole_per_simulation(model):
    n = len(HOLES)
    batch = mujoco.batch.Batch(model, nsim=n, nthread=1)
    hid = sc.hole_body_id(model)
    batch.expand("body_pos")[:, hid] = sc.hole_body_positions(model, HOLES)
    geom_xpos = batch.bind("geom_xpos")  # bind before the call: derived fields
    site_xpos = batch.bind("site_xpos")
    batch.forward()
    hole_geoms = np.flatnonzero(model.geom_bodyid == hid)
    assert len(hole_geoms) == len(sc.WALLS)
    top_site = model.site(sc.HOLE_TOP_SITE).id
    np.testing.assert_allclose(site_xpos[:, top_site, :2], HOLES, atol=1e-12)
    np.testing.assert_allclose(site_xpos[:, top_site, 2], TASK.hole_top_z, atol=1e-12)
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    compiled_xy = model.body_pos[hid, :2]
    for i, xy in enumerate(HOLES):
        shift = np.array([*(xy - compiled_xy), 0.0])
        np.testing.assert_allclose(geom_xpos[i, hole_geoms], d.geom_xpos[hole_geoms] + shift,
                                   atol=1e-12)
    table = model.geom(sc.TABLE_GEOM).id
    np.testing.assert_allclose(geom_xpos[:, table], np.broadcast_to(d.geom_xpos[table], (n, 3)))


def test_set_hole_moves_single_model():
    m = sc.compile_scene(CONF.robot, TASK)
    sc.set_hole(m, (0.6, 0.05))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site(sc.HOLE_TOP_SITE).xpos, [0.6, 0.05, TASK.hole_top_z],
                               atol=1e-12)


# --- contact -----------------------------------------------------------------------


@pytest.mark.parametrize(("hole", "offset"), [(6, 0.0), (0, 0.0), (12, 0.001)])
def test_peg_placed_above_hole_inserts(hole, offset):
    """Peg 3 mm above the hole (with a lateral offset onto the chamfer), pushed down
    at 0.1 m/s by a 2000 N/m Cartesian PD for 0.3 s: it enters the hole."""
    m = sc.compile_scene(CONF.robot, TASK)
    xy = HOLES[hole]
    sc.set_hole(m, xy)
    top = sc.hole_top_pos(m, xy)
    start = top + [offset, 0.0, 0.003]
    r = sc.solve_ik(m, start)
    assert r.converged
    qadr, _ = sc.arm_indices(m)
    d = mujoco.MjData(m)
    d.qpos[qadr] = r.q
    mujoco.mj_forward(m, d)
    touched = False
    for k in range(300):
        target = start - [offset, 0.0, min(0.1 * k * m.opt.timestep, 0.03)]
        d.ctrl[:] = _cartesian_pd(m, d, target)
        mujoco.mj_step(m, d)
        touched |= d.ncon > 0
    mujoco.mj_kinematics(m, d)
    assert sc.insertion_depth(m, d) > 0.005
    # Inside the hole, the tip is within the clearance of the hole's axis.
    tip = d.site(sc.PEG_TIP_SITE).xpos
    assert np.abs(tip[:2] - xy).max() < TASK.clearance + 2e-4
    assert touched or offset == 0.0
