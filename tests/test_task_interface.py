"""A task is an interface (cmpx.task_model): the peg-in-hole declares through it
what the learner, the scene, the tables and the checks read, and
docs/extending.md's task of one's own (a module outside the package, named in a
--config-dir group file, as written there) is chosen by its name, typed and
checked by its own section, built into a scene of its own bodies, laid out over
its own (x, y, z) queries and tabled with its own columns."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from conftest import ROOT, run_cmpx_here
from omegaconf import OmegaConf

from cmpx.config import ConfigError, default_conf
from cmpx.config.schema import task_section
from cmpx.learner import Setup
from cmpx.output.rows import Instances
from cmpx.output.tables import EPOCH_COLUMNS, SUMMARY_COLUMNS
from cmpx.sim.scene import START_KEY, TABLE_GEOM, compile_scene
from cmpx.sim.tool import PEG_TIP_SITE
from cmpx.task_model import find_task, load_task
from cmpx.tasks.peg_in_hole import TASK, PegInHoleConf

CONF = default_conf(["experiment=quick"])
DOWN = np.diag([-1.0, 1.0, -1.0])


def _recipe() -> dict[str, str]:
    """docs/extending.md's task of one's own: each code block under its first
    line, a comment naming its file."""
    text = (ROOT / "docs" / "extending.md").read_text()
    section = text.split("## A task\n", 1)[1].split("\n## ", 1)[0]
    return dict(re.findall(r"```(?:python|yaml)\n# (\S+)\n(.*?)```", section, re.S))


@pytest.fixture(scope="module")
def point(tmp_path_factory):
    """The recipe's files written out, the plugin folder on sys.path; ``section``
    composes its task section with ``--config-dir`` as the command line does."""
    root = tmp_path_factory.mktemp("recipe")
    files = _recipe()
    assert sorted(files) == ["my_configs/task/point.yaml", "plugins/my_tasks.py"]
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(root / "plugins"))

        def section(*overrides: str):
            return task_section(_composed_task(root / "my_configs", overrides))

        yield SimpleNamespace(root=root, section=section,
                              conf=dataclasses.replace(CONF, task=section()))


def _composed_task(config_dir: Path, overrides) -> dict:
    """The ``task`` section ``cmpx learn --config-dir <dir> task=point <overrides>``
    composes, before it is typed."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    from cmpx.config import CONFIG_MODULE, register

    register()
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        cfg = compose("learn", overrides=[f"hydra.searchpath=[file://{config_dir}]",
                                          "task=point", *overrides])
    return OmegaConf.to_container(cfg.task, resolve=True)


# --- the peg-in-hole through the interface -------------------------------------------


def test_the_peg_in_hole_is_the_default_task_and_declares_its_section():
    assert type(CONF.task) is PegInHoleConf and find_task(CONF.task) is TASK
    assert load_task("peg_in_hole") is TASK
    assert load_task("cmpx.tasks.peg_in_hole:TASK") is TASK
    assert CONF.task.positions is CONF.task.holes and CONF.task.position_names == ("x", "y")
    assert CONF.task.nominal_duration == 1.0 + 0.8 + 0.2  # experiment=quick's phases


def test_the_peg_in_hole_tables_are_todays():
    instances = Instances.of(Setup.from_conf(CONF))
    assert instances.epoch_columns == EPOCH_COLUMNS
    assert instances.summary_columns == SUMMARY_COLUMNS
    assert instances.task_columns == ("max_contact_force_n", "peak_contact_force_10ms_n",
                                      "final_depth_mm")


def test_the_placement_puts_each_hole_block_at_its_hole():
    model = compile_scene(CONF.robot, CONF.task)
    holes = np.asarray(CONF.task.holes)
    placed = TASK.scene.placement(model, holes)
    assert list(placed) == [model.body("hole").id]
    data = mujoco.MjData(model)
    site = TASK.scene.depth_site_id(model)
    assert site == model.site("hole_top").id
    for k, (x, y) in enumerate(holes):
        model.body_pos[model.body("hole").id] = placed[model.body("hole").id][k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[site], [x, y, CONF.task.hole_top_z],
                                   atol=1e-12)


def test_the_peg_in_hole_measures_its_columns_and_no_others():
    ex = SimpleNamespace(max_contact_force=np.array([900.0, 0.0]),
                         peak_contact_force=np.array([130.0, 0.0]),
                         final_depth=np.array([0.039, -0.002]))
    got = TASK.measures(ex)
    assert list(got) == list(TASK.columns)
    np.testing.assert_allclose(got["final_depth_mm"], [39.0, -2.0], rtol=1e-12)
    wrong = dataclasses.replace(TASK, measure=lambda ex: {"final_depth_mm": ex.final_depth})
    with pytest.raises(ValueError, match="its columns are"):
        wrong.measures(ex)


# --- a task of one's own (docs/extending.md) -----------------------------------------


def test_its_name_chooses_its_section(point):
    task = point.conf.task
    assert type(task).__name__ == "PointConf" and find_task(task).name == "point"
    assert task.positions == [[0.47, 0.0, 0.42], [0.42, 0.05, 0.42], [0.42, 0.0, 0.37]]
    assert task.position_names == ("x", "y", "z") and task.nominal_duration == 0.6 + 0.2
    task.check("task.")  # the recipe's values pass its own checks


@pytest.mark.parametrize(("overrides", "key", "part"), [
    (["+task.holes=[[0.5,0.0]]"], "task.holes", "not in 'PointConf'"),
    (["task.t_move=abc"], "task.t_move", "could not be converted to Float"),
    (["~task.t_hold"], "task.t_hold", "has no value"),
    (["task.name=my_tasks:Nothing"], "task.name", "'my_tasks' defines no Nothing"),
    (["task.name=json:loads"], "task.name", "is not a cmpx.task_model.TaskModel"),
    (["task.name=reach_me"], "task.name", "unknown task 'reach_me', valid: 'peg_in_hole'"),
])
def test_its_section_is_typed_and_names_the_key(point, overrides, key, part):
    with pytest.raises(ConfigError) as exc:
        point.section(*overrides)
    assert exc.value.key == key and part in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(("overrides", "key", "part"), [
    (["task.points=[[0.47,0.0]]"], "task.points[0]", "must be a finite [x, y, z]"),
    (["task.points=[]"], "task.points", "give at least one [x, y, z]"),
    (["task.only=[3]"], "task.only", "index 3 out of range"),
    (["task.order=[0,1]"], "task.order", "(all 3 points), each once: missing [2]"),
    (["task.t_move=0"], "task.t_move", "must be > 0"),
    (["task.durations=[]"], "task.durations", "null for the nominal t_move + t_hold"),
])
def test_its_own_checks_name_the_key(point, overrides, key, part):
    with pytest.raises(ConfigError) as exc:
        point.section(*overrides).check("task.")
    assert exc.value.key == key and part in str(exc.value)


def test_its_scene_has_its_bodies_and_its_start_pose(point):
    model = compile_scene(CONF.robot, point.conf.task)
    assert model.names.decode().split("\x00")[0] == "lwr4_point"
    with pytest.raises(KeyError):
        model.body("hole")  # no hole block ...
    with pytest.raises(KeyError):
        model.geom(TABLE_GEOM)  # ... and no table: the default TaskScene adds nothing
    assert find_task(point.conf.task).scene.depth_site_id(model) == -1
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(START_KEY).id)
    mujoco.mj_kinematics(model, data)
    tip = model.site(PEG_TIP_SITE).id
    # within the start pose's IK tolerances (cmpx.sim.ik.IKSettings: 0.1 mm, 1 mrad)
    np.testing.assert_allclose(data.site_xpos[tip], point.conf.task.start, atol=1e-4)
    np.testing.assert_allclose(data.site_xmat[tip].reshape(3, 3), DOWN, atol=1e-3)
    peg = compile_scene(CONF.robot, CONF.task)
    assert peg.body("hole").id > 0 and peg.geom(TABLE_GEOM).id > 0


def test_its_instances_queries_and_references_are_its_own(point):
    setup = Setup.from_conf(point.conf)
    points = np.asarray(point.conf.task.points)
    assert setup.query_names == ("x", "y", "z")
    np.testing.assert_array_equal(setup.queries, points)
    ref = setup.reference
    assert ref.p.shape == (3, round(0.8 / CONF.robot.timestep) + 1, 3)
    np.testing.assert_array_equal(ref.R_d, DOWN)
    # the DMP's rollout ends at each point (the hold of the demonstration)
    np.testing.assert_allclose(ref.p[:, -1], points, atol=1e-3)
    np.testing.assert_allclose(ref.p[:, 0], np.tile(point.conf.task.start, (3, 1)), atol=1e-9)
    assert np.all(setup.e_c_of() == CONF.learner.e_c)  # the nominal duration: e_c itself
    instances = Instances.of(setup)
    assert instances.epoch_columns[3:6] == ("x", "y", "z")
    assert "final_error_mm" in instances.epoch_columns
    assert not set(instances.epoch_columns) & set(TASK.columns)
    assert instances.summary_columns[3:6] == ("x", "y", "z")


def test_the_recipe_of_extending_md_runs(point, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(point.root / "plugins"))
    out = tmp_path / "run"
    done = run_cmpx_here("learn", "--config-dir", str(point.root / "my_configs"),
                         "task=point", "learner.e_c=4", "learner.max_epochs=4", "nthread=1",
                         f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    import pandas as pd

    epochs = pd.read_csv(out / "epochs.csv")
    assert list(epochs.columns) == list(Instances.of(Setup.from_conf(point.conf)).epoch_columns)
    for _, rows in epochs.groupby("hole"):
        e_p = rows.sort_values("epoch")["e_p"].to_numpy()
        assert e_p[-1] < 0.6 * e_p[0]  # it learns: the peg-in-hole's law on a task of its own
    summary = pd.read_csv(out / "summary.csv")
    np.testing.assert_array_equal(summary.sort_values("hole")[["x", "y", "z"]].to_numpy(),
                                  np.asarray(point.conf.task.points))


def test_its_checks_before_a_run_are_its_own(point):
    from cmpx.checks import check_run
    from cmpx.errors import InputError

    check_run("learn", point.conf)  # no reach check of its own, and no durations to check
    with pytest.raises(InputError, match=r"^task\.name: cmpx collide runs the peg-in-hole "
                                         r"\(task=peg_in_hole\), got my_tasks:TASK$"):
        check_run("collide", point.conf)
