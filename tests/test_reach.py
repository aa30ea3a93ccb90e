"""task=reach (cmpx/tasks/reach.py): free-space moves to goals in 3D through the
task interface -- the default grid is reachable, each goal's reference is the
minimum-jerk path, the queries and tables carry z, nothing is touched in an
execution, and malformed or unreachable goals are bad input naming task.goals."""

from __future__ import annotations

import mujoco
import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

from cmpx.config import default_conf
from cmpx.learner import Setup
from cmpx.output.rows import Instances
from cmpx.sim.scene import TABLE_GEOM, compile_scene
from cmpx.task_model import find_task
from cmpx.tasks.motion import minimum_jerk
from cmpx.tasks.reach import TASK, ReachConf

DOWN = np.diag([-1.0, 1.0, -1.0])
# A short movement at three goals: the tests stay fast.
SHORT = ["task=reach", "task.t_move=0.6", "task.t_hold=0.2"]
GOALS = [[0.45, -0.15, 0.22], [0.55, 0.05, 0.42], [0.65, 0.15, 0.32]]
HAND = "task.goals=[" + ",".join(f"[{x},{y},{z}]" for x, y, z in GOALS) + "]"


def test_the_default_grid_spans_a_box_the_arm_reaches_everywhere():
    conf = default_conf(["task=reach"])
    assert type(conf.task) is ReachConf and find_task(conf.task) is TASK
    goals = np.asarray(conf.task.positions)
    assert goals.shape == (36, 3)  # 3 x 4 x 3
    assert [len(np.unique(goals[:, k])) for k in range(3)] == [3, 4, 3]
    np.testing.assert_allclose(np.ptp(goals, axis=0), [0.20, 0.30, 0.20], atol=1e-9)
    assert TASK.unreachable(conf.robot, conf.task) == []
    assert conf.learner.e_c == 16.7431  # its own, not the peg-in-hole's 23.59
    panda = default_conf(["task=reach", "robot=panda"])
    assert TASK.unreachable(panda.robot, panda.task) == []  # the Panda reaches the box too


def test_the_reference_is_the_minimum_jerk_path_to_each_goal():
    conf = default_conf([*SHORT, HAND])
    setup = Setup.from_conf(conf)
    ref, dt = setup.reference, conf.robot.timestep
    k = round(0.6 / dt)
    assert ref.p.shape == (3, k + round(0.2 / dt) + 1, 3)
    start, goals = np.asarray(conf.task.start), np.asarray(GOALS)
    path = minimum_jerk(np.tile(start, (3, 1)), goals, np.arange(k + 1) / k)
    # the DMP's least-squares fit (25 kernels) follows it to 0.5 mm, and holds the goal
    np.testing.assert_allclose(ref.p[:, : k + 1], path, atol=5e-4)
    np.testing.assert_allclose(ref.p[:, k:], np.broadcast_to(goals[:, None], ref.p[:, k:].shape),
                               atol=5e-4)
    np.testing.assert_allclose(ref.p[:, -1], goals, atol=1e-5)
    np.testing.assert_allclose(ref.p[:, 0], np.tile(start, (3, 1)), atol=1e-9)
    np.testing.assert_array_equal(ref.R_d, DOWN)


def test_the_queries_and_tables_carry_z():
    conf = default_conf([*SHORT, HAND])
    setup = Setup.from_conf(conf)
    assert setup.query_names == ("x", "y", "z")
    np.testing.assert_array_equal(setup.queries, GOALS)
    instances = Instances.of(setup)
    assert instances.epoch_columns[3:6] == ("x", "y", "z")
    assert instances.summary_columns[3:6] == ("x", "y", "z")
    assert set(TASK.columns) <= set(instances.epoch_columns)


def test_a_hand_list_learns_in_free_space(cmpx):
    conf = default_conf([*SHORT, HAND])
    model = compile_scene(conf.robot, conf.task)
    with pytest.raises(KeyError):
        model.geom(TABLE_GEOM)  # no table, no hole block: the arm and its tool alone
    with pytest.raises(KeyError):
        model.body("hole")
    out = cmpx.cwd / "run"
    done = cmpx("learn", *SHORT, HAND, "learner.stop_at_e_c=false", "learner.max_epochs=3",
                "nthread=1", "log.mcap=false", f"hydra.run.dir={out}")
    assert done.returncode == 0, done.stderr
    epochs = pd.read_csv(out / "epochs.csv")
    assert len(epochs) == 3 * 3
    assert (epochs["max_contact_force_n"] == 0.0).all()  # nothing touched, ever
    for _, rows in epochs.groupby("hole"):
        e_p = rows.sort_values("epoch")["e_p"].to_numpy()
        assert e_p[-1] < 0.5 * e_p[0]  # it learns
    summary = pd.read_csv(out / "summary.csv").sort_values("hole")
    np.testing.assert_array_equal(summary[["x", "y", "z"]].to_numpy(), GOALS)
    # cmpx render reads the run as a reach run, and names the goal in its captions
    from cmpx.commands.render import captions, instance_point
    from cmpx.render.source import open_run

    run = open_run(out)
    assert type(run.conf.task) is ReachConf and run.conf.learner.e_c == conf.learner.e_c
    instance = run.instance(1)
    assert captions(run, instance, 3, np.array([0.5]))[0].startswith(
        "goal 1 at (0.55, 0.05, 0.42) m, epoch 3\n")
    np.testing.assert_array_equal(instance_point(model, conf.task, np.asarray(GOALS[1])),
                                  GOALS[1])
    # its database, of (x, y, z) queries, seeds the other protocols of the same goals
    for command, extra in (("loo", [f"database.path={out / 'database.npz'}"]),
                           ("expand", ["task.order=uncertainty"])):
        done = cmpx(command, *SHORT, HAND, "learner.max_epochs=3", "nthread=1",
                    "log.mcap=false", *extra, f"hydra.run.dir={cmpx.cwd / command}")
        assert done.returncode == 0, done.stderr
        summary = pd.read_csv(cmpx.cwd / command / "summary.csv").sort_values("hole")
        np.testing.assert_array_equal(summary[["x", "y", "z"]].to_numpy(), GOALS)
        assert (summary["initial"] == "gpr").sum() == (3 if command == "loo" else 2)
        epochs = pd.read_csv(cmpx.cwd / command / "epochs.csv")
        assert (epochs["max_contact_force_n"] == 0.0).all()


@pytest.mark.parametrize(("goals", "message"), [
    ("[[0.5,0.0]]", "task.goals[0]: must be a finite [x, y, z], got [0.5, 0.0]"),
    ("[[0.5,0.0,0.3],[0.5,0.1,nan]]", "task.goals[1]: must be a finite [x, y, z]"),
    ("[[0.5,0.0,0.3,0.1]]", "task.goals[0]: must be a finite [x, y, z]"),
    ("[]", "task.goals: is empty: give at least one [x, y, z]"),
    ("[[0.5,0.0,0.3],[0.9,0.0,0.3]]", "task.goals[1] (0.9, 0, 0.3) is out of reach"),
])
def test_malformed_or_unreachable_goals_exit_2_naming_task_goals(cmpx, goals, message):
    done = cmpx("learn", *SHORT, f"task.goals={goals}")
    assert done.returncode == 2
    assert message in done.stderr and done.stderr.strip().count("\n") == 0
    assert list(cmpx.cwd.iterdir()) == []  # before any output directory


def test_a_bad_grid_names_its_key(cmpx):
    done = cmpx("learn", "task=reach", "task.grid.counts=[3,0,3]")
    assert done.returncode == 2 and "task.grid.counts: must be 3 counts >= 1" in done.stderr
    done = cmpx("learn", "task=reach", "task.grid.max=[0.4,0.15,0.42]")
    assert done.returncode == 2 and "task.grid.max:" in done.stderr
    assert list(cmpx.cwd.iterdir()) == []


def test_the_experiments_tables_compare_the_gp_with_the_mean_per_goal():
    from cmpx.analysis.reach import ORDERS, goal_table, order_table, ratio_trend

    xyz = np.array([[0.45, 0.0, 0.22], [0.55, 0.0, 0.22], [0.65, 0.0, 0.22], [0.55, 0.1, 0.32]])
    frame = pd.DataFrame({"hole": [3, 0, 1, 2], "x": xyz[[3, 0, 1, 2], 0],
                          "y": xyz[[3, 0, 1, 2], 1], "z": xyz[[3, 0, 1, 2], 2]})
    gpr = frame.assign(e_p_first=[8.0, 2.0, 3.0, 6.0])
    mean = frame.assign(e_p_first=[10.0, 8.0, 6.0, 6.0])
    goals = goal_table(gpr, mean, start=[0.42, 0.0, 0.42])
    assert list(goals["hole"]) == [0, 1, 2, 3]
    np.testing.assert_allclose(goals["ratio"], [0.25, 0.5, 1.0, 0.8], rtol=1e-12)
    np.testing.assert_allclose(goals["nearest"], [0.1, 0.1, 0.1, np.sqrt(0.02)], atol=1e-9)
    # goal 1, the middle one: 0.1 to both ends and sqrt(0.02) to goal 3
    np.testing.assert_allclose(goals["mean_distance"][1], (0.2 + np.sqrt(0.02)) / 3, atol=1e-9)
    np.testing.assert_allclose(goals["from_start"][0], np.hypot(0.03, 0.2), rtol=1e-9)
    trend = ratio_trend(goals)
    # ranks (2, 2, 2, 4) against (1, 2, 4, 3): Pearson's r of the ranks, 1 / sqrt(15)
    assert trend["nearest"] == pytest.approx(1 / np.sqrt(15), rel=1e-9)
    orders = order_table({name: pd.DataFrame({"epochs": [1, 2, 3], "converged": ["True"] * 3,
                                              "e_p_first": [9.0, 6.0, 3.0]}) for name in ORDERS})
    assert list(orders["order"]) == ["spanning", "uncertainty", "random"]
    np.testing.assert_allclose(orders[["mean_epochs", "se_epochs", "e_p_first"]].iloc[0],
                               [2.0, 1 / np.sqrt(3), 6.0], rtol=1e-12)


def test_the_foxglove_view_has_the_arm_at_each_goal_and_no_hole(tmp_path):
    """/tf and /scene of a reach run: every body of the arm and tool per goal, none
    of a hole block or table; the tip at the end of the execution near its goal."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap.reader import make_reader

    from cmpx.commands import COMMANDS
    from cmpx.output import foxglove_scene as fs
    from cmpx.output.mcap_log import read_log
    from cmpx.sim.scene import TOOL_BODY, TOOL_LENGTH

    conf = default_conf([*SHORT, HAND, "learner.max_epochs=1", "nthread=1"])
    COMMANDS["learn"].run(conf, tmp_path)
    with open(tmp_path / "run.mcap", "rb") as f:
        tf = [m.data for _, _, m in make_reader(f).iter_messages(topics=[fs.TF_TOPIC])]
    model = compile_scene(conf.robot, conf.task, start_keyframe=False)
    bodies = [model.body(b).name for b in range(1, model.nbody)]
    assert "hole" not in bodies
    last = {t.child_frame_id: t for t in FrameTransforms.FromString(tf[-1]).transforms}
    assert set(last) == {fs.frame_name(h, b) for h in range(3) for b in bodies}
    ts = read_log(tmp_path / "run.mcap")["/task_space"]
    for h, goal in enumerate(GOALS):
        t = last[fs.frame_name(h, TOOL_BODY)]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, np.array([t.rotation.w, t.rotation.x, t.rotation.y,
                                         t.rotation.z]))
        tip = np.array([t.translation.x, t.translation.y, t.translation.z]) + \
            R.reshape(3, 3) @ np.array([0.0, 0.0, TOOL_LENGTH])
        np.testing.assert_allclose(tip, ts["actual"][ts["hole"] == h][-1], atol=1e-9)
        assert np.linalg.norm(tip - goal) < 0.05  # the zero TP's sag: short of it, not far


def test_the_committed_results_are_what_their_runs_give():
    """results/reach/: goals.csv, orders.csv and table.csv recomputed from the
    committed runs' summary.csv (experiments/reach.py's own steps), and the runs
    made at the e_c configs/task/reach.yaml freezes."""
    from cmpx.analysis.reach import ORDERS, goal_table, order_table
    from cmpx.analysis.summaries import epochs_table, load_summaries

    out = ROOT / "results" / "reach"
    runs = {name: pd.read_csv(out / "runs" / name / "summary.csv")
            for name in ("learn", "loo_gpr", "loo_mean", *ORDERS)}
    goals = goal_table(runs["loo_gpr"], runs["loo_mean"], default_conf(["task=reach"]).task.start)
    committed = pd.read_csv(out / "goals.csv")
    np.testing.assert_allclose(committed.to_numpy(), goals.to_numpy(), rtol=1e-5)  # %.6g
    orders = pd.read_csv(out / "orders.csv")
    np.testing.assert_allclose(orders.drop(columns="order").to_numpy(),
                               order_table(runs).drop(columns="order").to_numpy(), rtol=1e-5)
    _, parsed = load_summaries([out / "runs" / n for n in ("learn", "loo_gpr", "loo_mean",
                                                          "loo_lwr", "expand_spanning")],
                               ["protocol", "epochs"])
    table = pd.read_csv(out / "table.csv")
    np.testing.assert_allclose(table["mean_epochs"], epochs_table(parsed)["mean_epochs"],
                               rtol=1e-12)
    epochs = pd.read_csv(out / "runs" / "learn" / "epochs.csv")
    assert (epochs["e_c"] == default_conf(["task=reach"]).learner.e_c).all()
    assert runs["learn"]["epochs"].mean() == 5.0 and runs["learn"]["converged"].all()


def test_bench_runs_a_reach_batch(cmpx):
    out = cmpx("bench", *SHORT, HAND, "bench.sizes=[3]", "bench.steps=40",
               "bench.naive_steps=5", "bench.repeats=1", "nthread=1",
               f"hydra.run.dir={cmpx.cwd / 'bench'}")
    assert out.returncode == 0, out.stderr
    rows = pd.read_csv(cmpx.cwd / "bench" / "bench.csv")
    assert (rows["nsim"] == 3).any() and (rows["sim_steps_per_s"] > 0).all()
