"""Task instances at several movement durations: one run, one lockstep batch per
duration; e_c scaled by the steps; the query's duration; bad durations."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cmpx.database import Database

# One hole, a 1 s nominal movement (0.5 + 0.4 + 0.1), two epochs at most.
ONE = ["task.only=[0]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
       "learner.max_epochs=2", "learner.e_c=14.0", "nthread=1", "log.mcap=false"]
TWO = "task.durations=[0.8,1.0]"
THREE = "task.durations=[0.8,1.0,1.5]"


def setup_of(*overrides):
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    return Setup.from_conf(compose_conf([*ONE, *overrides]))


@pytest.fixture(scope="module")
def durations():
    return setup_of(THREE)


def test_instances_are_holes_times_durations(durations):
    s = durations
    n = len(s.conf.task.holes)
    assert len(s.holes) == 3 * n
    assert s.query_names == ("x", "y", "duration")
    np.testing.assert_array_equal(s.duration, [0.8] * n + [1.0] * n + [1.5] * n)
    np.testing.assert_array_equal(s.queries[n + 3], [*s.conf.task.holes[3], 1.0])
    assert s.instance_of(3, None, 1.0) == n + 3
    from cmpx.learner import instance_index

    task = s.conf.task
    assert [instance_index(int(s.hole_of[i]), task.masses.index(s.tool_mass[i]),
                           task.duration_list.index(s.duration[i]), n, len(task.masses))
            for i in range(len(s.holes))] == list(range(len(s.holes)))
    from cmpx.protocols import selected_holes

    assert selected_holes(s) == [0, n, 2 * n]
    short, nominal = s.reference_for([0]), s.reference_for([n])
    assert (short.n_steps, nominal.n_steps) == (801, 1001)
    # the same path, the phase scaled: it ends at the same phase and the same point
    assert short.s[-1] == pytest.approx(nominal.s[-1], rel=1e-9)
    np.testing.assert_allclose(short.p[0, [0, -1]], nominal.p[0, [0, -1]], atol=1e-4)
    assert np.abs(short.pd).max() > 1.2 * np.abs(nominal.pd).max()
    with pytest.raises(ValueError, match="one duration"):
        s.reference_for([0, n])


def test_a_batch_with_two_durations_is_each_duration_alone(durations):
    """Every per-step signal (logged at every step), the e_p and the learned TP,
    bit for bit: one computation, for each duration runs as its own batch (of
    one instance here), together or alone."""
    import dataclasses

    from cmpx.learner import learn_holes

    s = dataclasses.replace(durations, log_stride=1)
    n = len(s.conf.task.holes)
    logs: dict[tuple[int, int], dict] = {}

    def keep(into):
        def on_epoch(report):
            for b, instance in enumerate(report.holes):
                into[int(instance), int(report.epochs[b])] = {
                    k: v[b] for k, v in report.execution.log.items()}
        return on_epoch

    both = learn_holes(s, [0, n], np.zeros((2, 25, 7)), "zero", on_epoch=keep(logs))
    assert len(logs[0, 1]["t"]) == 801 and len(logs[n, 1]["t"]) == 1001
    for k in range(2):
        alone_logs: dict = {}
        (alone,) = learn_holes(s, [k * n], np.zeros((1, 25, 7)), "zero",
                               on_epoch=keep(alone_logs))
        assert both[k].e_p == alone.e_p
        np.testing.assert_array_equal(both[k].weights, alone.weights)
        for epoch in range(1, len(alone.e_p) + 1):
            for field, value in alone_logs[k * n, epoch].items():
                np.testing.assert_array_equal(logs[k * n, epoch][field], value, err_msg=field)
    assert abs(both[0].e_p[0] - both[1].e_p[0]) > 0.1


def test_e_c_asks_the_same_mean_tracking_error_at_every_duration(durations):
    """A constant error scores e_p in proportion to the steps; e_p / e_c does not."""
    import dataclasses

    from cmpx.execution import tracking_error
    from cmpx.learner import Setup, steps_of

    s = durations
    n = len(s.conf.task.holes)
    instances = [0, n, 2 * n]
    e_c = s.e_c_of(instances)
    assert e_c[1] == s.conf.learner.e_c  # the nominal duration: exactly e_c
    ratios, e_ps = [], []
    for instance, threshold in zip(instances, e_c, strict=True):
        steps = s.reference_for([instance]).n_steps
        assert steps == steps_of(float(s.duration[instance]), s.conf.robot.timestep)
        error = np.zeros((steps, 1, 3))
        error[:, 0, :] = [0.003, -0.004, 0.0]  # 5 mm at every step
        e_p, _ = tracking_error(error)
        e_ps.append(float(e_p[0]))
        ratios.append(float(e_p[0]) / threshold)
    np.testing.assert_allclose(ratios, ratios[1], rtol=1e-12)
    assert e_ps[0] < 0.9 * e_ps[1] < e_ps[2]  # unscaled, the sum tracks the length
    # the defaults (durations null): every instance at the nominal, exactly e_c
    default = Setup(conf=dataclasses.replace(s.conf, task=dataclasses.replace(
        s.conf.task, durations=None)), simulator=s.simulator, holes=s.holes[:n],
        reference=s.reference.take(np.arange(n)), gains=s.gains, learning=s.learning,
        log_stride=s.log_stride, dmp_weights=s.dmp_weights[:n])
    assert np.all(default.e_c_of() == default.conf.learner.e_c)


@pytest.fixture(scope="module")
def duration_run(tmp_path_factory):
    """``cmpx learn`` at two durations, run in this process (the CLI's bad-input
    path is tested below)."""
    from cmpx.analysis.compose import compose_conf
    from cmpx.commands.protocols import learn

    out = tmp_path_factory.mktemp("durations") / "run"
    learn(compose_conf([*ONE, TWO]), out)
    return out


def test_tables_and_database_carry_each_duration(duration_run):
    epochs = pd.read_csv(duration_run / "epochs.csv")
    assert sorted(set(epochs["duration"])) == [0.8, 1.0]
    expected = np.where(epochs["duration"] == 0.8, 14.0 * 801 / 1001, 14.0)
    np.testing.assert_allclose(epochs["e_c"], expected, rtol=1e-15)
    assert (epochs["converged"] == (epochs["e_p"] <= epochs["e_c"])).all()
    summary = pd.read_csv(duration_run / "summary.csv")
    assert sorted(summary["duration"]) == [0.8, 1.0]
    db = Database.load(duration_run / "database.npz")
    assert db.query_names == ("x", "y", "duration")
    assert db.query_units == ("m", "m", "s")
    learned = summary[summary["converged"]]
    assert sorted(db.queries[:, 2]) == sorted(learned["duration"])


def test_the_query_gains_duration_and_is_scaled_for_the_generalizers(durations):
    from cmpx import protocols
    from cmpx.commands import InputError
    from cmpx.learner import task_query_names
    from cmpx.seeding import run_query_names

    s = durations

    def conf_with(**task):
        import dataclasses

        return dataclasses.replace(s.conf, task=dataclasses.replace(s.conf.task, **task))

    assert task_query_names(conf_with(durations=[1.0])) == ("x", "y")
    assert task_query_names(conf_with(durations=[0.8, 1.0], tool_masses=[1.0, 2.0])) == (
        "x", "y", "tool_mass", "duration")
    n = len(s.conf.task.holes)
    db = protocols.new_database(s)
    for i in (0, n, 6, n + 6):
        protocols.add_entry(s, db, i, np.full((25, 7), float(i)), 1, "learn")
    assert db.entry_meta[1]["duration"] == 1.0
    # a task at one duration asks a database over durations: the query widens
    assert run_query_names(conf_with(durations=[0.9]), db) == (
        "x", "y", "duration")
    plain = Database(25, 7)
    plain.add([0.45, 0.0], np.zeros((25, 7)))
    with pytest.raises(InputError, match=r"\(x, y\).*\(x, y, duration\)"):
        run_query_names(s.conf, plain)
    scale = protocols.query_scale(s, db)
    C = db.queries
    np.testing.assert_allclose(scale, [1, 1, C[:, 2].std() / C[:, :2].std(axis=0).mean()])
    # leave-one-out leaves out the same hole at the same duration only
    from cmpx.protocols import leave_one_out_initial

    s_mean = _with_generalizer(s, "mean")
    initial = leave_one_out_initial(s_mean, db, [0, n])
    np.testing.assert_allclose(initial[:, 0, 0], [(n + 6 + n + 6) / 3, (0 + 6 + n + 6) / 3])


def _with_generalizer(setup, name):
    import dataclasses

    return dataclasses.replace(setup, conf=dataclasses.replace(
        setup.conf, database=dataclasses.replace(setup.conf.database, generalizer=name)))


def test_the_joint_path_follows_the_tip_path_and_faster_needs_more_torque():
    import mujoco

    from cmpx.analysis.compose import compose_conf
    from cmpx.sim.scene import PEG_TIP_SITE, compile_scene
    from cmpx.tasks.peg_in_hole import demonstration
    from cmpx.tasks.torque_demand import joint_path, torque_demands

    conf = compose_conf(ONE)
    model = compile_scene(conf.robot, conf.task)
    _, y = demonstration(conf.task, [conf.task.holes[0]], conf.robot.timestep)
    p, h = y[0, ::5], 5 * conf.robot.timestep
    q = joint_path(model, p, np.gradient(p, h, axis=0), h)
    data, site = mujoco.MjData(model), model.site(PEG_TIP_SITE).id
    reached = []
    for qk in q:
        data.qpos[:] = qk
        mujoco.mj_kinematics(model, data)
        reached.append(data.site_xpos[site].copy())
    assert np.abs(np.array(reached) - p).max() < 1e-3
    slow, fast = torque_demands(conf, [2.0, 0.5], holes=[0])
    assert slow.feasible and np.all(fast.peak >= slow.peak - 1e-9)
    assert fast.peak.max() > 1.5 * slow.peak.max()


def test_a_duration_not_above_zero_exits_2(cmpx):
    run = cmpx.cwd / "run"
    done = cmpx("learn", *ONE, "task.durations=[1.0,0]", f"hydra.run.dir={run}")
    assert done.returncode == 2
    line = done.stderr.strip()
    assert "\n" not in line and "task.durations[1]" in line, line
    assert not run.exists()


def test_a_duration_too_short_for_the_torque_limits_exits_2(cmpx):
    run = cmpx.cwd / "run"
    done = cmpx("learn", *ONE, "task.durations=[1.0,0.15]", f"hydra.run.dir={run}")
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip()
    assert "\n" not in line, line
    for part in ("task.durations[1]=0.15 s", "torque limits", "joint ", " Nm (limit "):
        assert part in line, line
    assert not run.exists()


RESULTS = Path(__file__).resolve().parents[1] / "results" / "generalization"


@pytest.mark.skipif(not (RESULTS / "runs" / "dur_learn" / "summary.csv").exists(),
                    reason="no committed runs")
def test_the_duration_section_is_what_the_library_makes(tmp_path):
    import shutil

    from cmpx.analysis.generalization_tables import (
        DUR_BEGIN,
        DUR_END,
        duration_section,
        with_section,
    )

    out = tmp_path / "generalization"
    shutil.copytree(RESULTS / "runs", out / "runs",
                    ignore=shutil.ignore_patterns("*.mcap", "learn", "loo_*", "seed",
                                                  "expand_*", "order_*"))
    doc = RESULTS.parents[1] / "docs" / "generalization.md"
    section = duration_section(out)
    assert with_section(doc.read_text(), DUR_BEGIN, DUR_END, section.text) == doc.read_text()
    for name in ("duration_loo.csv", "duration_expand.csv"):
        section.tables[name].to_csv(tmp_path / name, index=False)  # as the script writes it
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / name), pd.read_csv(RESULTS / name))
    # the nominal duration's instances are the default task's (Fig. 5's learn) bit for
    # bit: one computation (the scene is the default one, compiled at the default mass,
    # hole_reference takes the default path at the nominal duration, and e_c's factor
    # there is exactly 1), in another run
    mixed = pd.read_csv(RESULTS / "runs" / "dur_learn" / "epochs.csv")
    fig5 = pd.read_csv(RESULTS.parent / "fig5" / "runs" / "learn" / "epochs.csv")
    both = mixed[mixed["duration"] == 4.0].merge(fig5, on=["hole", "epoch"])
    assert len(both) == len(fig5) == len(mixed[mixed["duration"] == 4.0])
    np.testing.assert_array_equal(both["e_p_x"], both["e_p_y"])
    assert len(pd.read_csv(RESULTS / "runs" / "dur_loo_gpr" / "summary.csv")) == 39


def test_the_default_path_with_the_heaviest_tool_passes_at_half_a_second_not_below(durations):
    """The boundary docs/generalization.md states: hole 12, 2.5 kg, lwr_joint2."""
    import dataclasses

    from cmpx.tasks.torque_demand import torque_demands

    conf = dataclasses.replace(durations.conf, task=dataclasses.replace(
        durations.conf.task, t_approach=2.0, t_insert=1.5, t_hold=0.5, tool_masses=[2.5]))
    ok, too_short = torque_demands(conf, [0.5, 0.4], holes=[12])
    assert ok.feasible and not too_short.feasible
    hole, joint, tau = too_short.worst
    assert (hole, too_short.joints[joint]) == (12, "lwr_joint2")
    assert tau > too_short.limit[joint] > ok.peak.max()


def test_resume_reads_back_each_instance_by_hole_and_duration(durations):
    """Previous maps a table row (hole, tool_mass, duration) to its instance and TP."""
    from cmpx.output.previous import Previous

    s = durations
    n = len(s.conf.task.holes)
    db = Database(2, 1, 3, query_names=["x", "y", "duration"], query_units=["m", "m", "s"])
    for d, value in ((0.8, 1.0), (1.5, 2.0)):
        db.add([0.45, 0.0, d], np.full((2, 1), value), hole=0, tool_mass=1.5, duration=d,
               protocol="learn")
    row = {"protocol": "learn", "hole": "0", "tool_mass": "1.5", "epochs": "1",
           "converged": "True", "initial": "zero", "failed": "False", "reason": ""}
    prev = Previous(summary=[{**row, "duration": "0.8"}, {**row, "duration": "1.5"}],
                    epochs=[{**row, "duration": d, "epoch": "1", "e_p": e}
                            for d, e in (("1.5", "7.0"), ("0.8", "3.0"), ("1.0", "5.0"))],
                    database=db)
    done = prev.results("learn", 2, 1, instance_of=s.instance_of)
    assert sorted(done) == [0, 2 * n]
    assert done[2 * n].e_p == [7.0] and done[2 * n].weights[0, 0] == 2.0
    assert done[0].e_p == [3.0] and done[0].weights[0, 0] == 1.0
    assert len(prev.kept_epoch_rows()) == 2  # the 1.0 s row belongs to no finished instance
