"""`cmpx collide`: the obstacle on the approach path, its forces, and the command's files."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from cmpx.commands.collide import BARE, CMP, COLUMNS, STIFF
from cmpx.config import (
    ConfigError,
    default_conf,
    validate,
)
from cmpx.execution import execute
from cmpx.sim.collision_bits import COLLIDE_ARM, COLLIDE_ENV, COLLIDE_TOOL
from cmpx.tasks import collision
from cmpx.tasks.peg_in_hole import Reference, hole_reference, impedance_gains

CONF = default_conf()
HOLE = np.array([CONF.task.holes[CONF.collide.hole]])
COMPLIANT = impedance_gains(CONF.controller)  # 500 N/m
STIFF_GAINS = impedance_gains(default_conf(["controller=stiff"]).controller)


@pytest.fixture(scope="module")
def obstacle():
    cc = CONF.collide
    return collision.place_obstacle(CONF.task, HOLE[0], cc.at, cc.thickness, cc.width,
                                    cc.above_path, solref=cc.solref, solimp=cc.solimp,
                                    friction=cc.friction)


@pytest.fixture(scope="module")
def model(obstacle):
    return collision.compile_with_obstacle(CONF.robot, CONF.task, obstacle)


@pytest.fixture(scope="module")
def reference():
    return hole_reference(CONF.task, HOLE, CONF.robot.timestep)[0]


def _hit(model, reference, gains, n_steps=None):
    ref = reference
    if n_steps is not None:
        ref = Reference(ref.t[:n_steps], ref.s[:n_steps], ref.p[:, :n_steps],
                        ref.pd[:, :n_steps], ref.pdd[:, :n_steps], ref.hole_top)
    sim = collision.ObstacleBatch(model, HOLE, nthread=1)
    ex = execute(sim, ref, gains)
    assert not ex.failed.any(), ex.reason
    forces = sim.forces()
    for name in ("normal", "total", "tool", "arm", "tool_touch", "depth"):
        values = getattr(forces, name)
        assert values.shape == (1, ref.n_steps) and np.all(np.isfinite(values)), name
    return ex, forces


def test_the_obstacle_is_in_the_scene_across_the_path(model, obstacle):
    geom = model.geom(collision.OBSTACLE_GEOM)
    assert model.geom_bodyid[geom.id] == model.body(collision.OBSTACLE_BODY).id
    assert geom.contype[0] == COLLIDE_ENV
    assert geom.conaffinity[0] == COLLIDE_ARM | COLLIDE_TOOL
    assert geom.priority[0] == 1  # its own contact parameters, unmixed
    np.testing.assert_allclose(geom.solref, CONF.collide.solref)
    for name in (collision.TOUCH_SENSOR, collision.FORCE_SENSOR,
                 collision.TOOL_FORCE_SENSOR, collision.DEPTH_SENSOR):
        assert model.sensor(name).id >= 0
    # It stands on the table, between the start and the hole, its top above the path.
    table_z = CONF.task.hole_top_z - CONF.task.hole_depth
    assert obstacle.centre[2] - obstacle.half_size[2] == pytest.approx(table_z)
    start, end = collision.approach_path(CONF.task, HOLE[0])
    assert start[0] < obstacle.near_face[0] < end[0]
    point = start + CONF.collide.at * (end - start)
    assert obstacle.top == pytest.approx(point[2] + CONF.collide.above_path)


@pytest.mark.slow
def test_a_short_run_hits_the_obstacle(model, reference):
    # 1.4 s of the 2 s approach: the peg reaches the obstacle at ~1.2 s.
    ex, forces = _hit(model, reference, STIFF_GAINS, n_steps=1400)
    normal = forces.normal[0]
    assert normal.max() > 10.0
    m = collision.collision_metrics(normal, CONF.robot.timestep)
    assert 0.9 < m.onset < 1.35
    assert np.all(normal[: int(0.9 / CONF.robot.timestep)] == 0.0)  # nothing before
    # Only the tool reaches it: the obstacle's touch equals the tool's own here.
    np.testing.assert_allclose(forces.tool_touch[0], normal, atol=1e-6)
    assert forces.arm[0].max() < 1e-6
    # It blocks the peg: the tip stays on the near side of the obstacle.
    u = np.array([1.0, 0.0, 0.0])
    face = model.body(collision.OBSTACLE_BODY).pos - model.geom(
        collision.OBSTACLE_GEOM).size[0] * u
    assert ex.log["p"][0, -1, 0] + CONF.task.peg_size / 2 < face[0] + 0.002


@pytest.mark.slow
def test_a_softer_controller_pushes_less_on_the_same_obstacle(model, reference):
    _, soft = _hit(model, reference, COMPLIANT)
    _, stiff = _hit(model, reference, STIFF_GAINS)
    dt = CONF.robot.timestep
    m_soft = collision.collision_metrics(soft.normal[0], dt)
    m_stiff = collision.collision_metrics(stiff.normal[0], dt)
    assert m_soft.peak > 0 and m_stiff.peak > 0
    assert m_soft.peak < m_stiff.peak
    assert m_soft.mean < 0.5 * m_stiff.mean  # the sustained push scales with K_p
    assert m_soft.impulse < 0.5 * m_stiff.impulse


def test_collision_metrics_of_a_known_signal():
    f = np.zeros(1000)
    f[100:300] = 10.0
    f[150] = 50.0
    m = collision.collision_metrics(f, 0.001, impact_window=0.02)
    assert m.onset == pytest.approx(0.1)
    assert m.duration == pytest.approx(0.2)
    assert m.peak == 50.0
    assert m.impact_peak == 10.0  # the spike at 150 is 50 ms after the onset
    assert m.impulse == pytest.approx(2.04)
    assert m.mean == pytest.approx(2.04 / 0.2)
    none = collision.collision_metrics(np.zeros(10), 0.001)
    assert np.isnan(none.onset) and none.peak == 0.0 and none.impulse == 0.0


@pytest.mark.parametrize("change, key", [
    (dict(at=1.0), "collide.at"),
    (dict(thickness=0.0), "collide.thickness"),
    (dict(solref=[0.02]), "collide.solref"),
    (dict(solimp=[0.9, 0.8, 0.001, 0.5, 2.0]), "collide.solimp"),
    (dict(stiff_kp_pos=[2500.0, 8000.0]), "collide.stiff_kp_pos"),
    (dict(stiff_kp_pos=[]), "collide.stiff_kp_pos"),
    (dict(max_epochs=0), "collide.max_epochs"),
])
def test_bad_collide_config_names_the_key(change, key):
    conf = dataclasses.replace(CONF, collide=dataclasses.replace(CONF.collide, **change))
    with pytest.raises(ConfigError) as err:
        validate(conf)
    assert err.value.key == key


REDUCED = ["task.t_approach=1.0", "task.t_insert=0.8", "task.t_hold=0.2",
           "collide.max_epochs=2", "collide.stiff_kp_pos=[2500.0,5000.0]", "nthread=1"]


@pytest.mark.slow
def test_collide_command_writes_its_table_and_figure(tmp_path):
    from conftest import run_cmpx_here

    out = tmp_path / "run"
    done = run_cmpx_here("collide", *REDUCED, f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out / "collide.csv")
    assert tuple(table.columns) == COLUMNS
    assert list(table["role"][:2]) == [CMP, STIFF]
    assert set(table["role"]) == {CMP, STIFF, "stiff candidate", BARE}
    cmp, stiff = table.iloc[0], table.iloc[1]
    assert cmp["torque_primitive"] and not stiff["torque_primitive"]
    assert cmp["kp_pos"] == 500.0 and stiff["kp_pos"] in (2500.0, 5000.0)
    assert not table["failed"].any()
    assert (table["peak_force_n"] > 0).all()  # every controller hits it
    # The compared stiff gain is the candidate nearest the CMP in free-motion error.
    gaps = (table[table["role"].str.startswith("stiff")]["free_mean_error_mm"]
            - cmp["free_mean_error_mm"]).abs()
    assert gaps.iloc[0] == gaps.min()
    assert (out / "collide.png").stat().st_size > 10_000
    assert str(out / "collide.png") in done.stdout
    assert "stiff / CMP" in done.stdout
