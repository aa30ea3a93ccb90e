"""Task instances, holes x tool masses: per-simulation masses in one batch, their
columns in the tables, the database query (x, y, tool_mass) and its checks."""

import numpy as np
import pandas as pd
import pytest

from cmpx.database import Database

# One hole, a 1 s movement, two epochs at most: what the instances add, cheaply.
ONE = ["task.only=[0]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
       "learner.max_epochs=2", "learner.e_c=14.0", "nthread=1", "log.mcap=false"]


@pytest.fixture(scope="module")
def two_masses():
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    return Setup.from_conf(compose_conf([*ONE, "task.tool_masses=[1.5,2.5]"]))


def test_instances_are_holes_times_masses(two_masses):
    s = two_masses
    n = len(s.conf.task.holes)
    assert len(s.holes) == 2 * n
    assert s.query_names == ("x", "y", "tool_mass")
    np.testing.assert_array_equal(s.hole_of, np.tile(np.arange(n), 2))
    np.testing.assert_array_equal(s.tool_mass, [1.5] * n + [2.5] * n)
    np.testing.assert_array_equal(s.queries[n + 3], [*s.conf.task.holes[3], 2.5])
    assert s.instance_of(3, 2.5) == n + 3
    from cmpx.protocols import expansion_order, selected_holes

    assert selected_holes(s) == [0, n]
    assert expansion_order(s) == [0, n]


@pytest.mark.slow
def test_a_simulation_in_a_mixed_batch_is_the_scene_compiled_at_its_mass(two_masses):
    """Mass and inertia per simulation, MuJoCo's constants recomputed: the scene
    compiled at that mass, up to rounding.

    Two computations, not one: the batch's scene is compiled at 1.5 kg, and its
    2.5 kg simulation starts from that scene's start keyframe. The keyframe's
    IK (cmpx.sim.scene.solve_ik, whose Jacobians are taken about the subtree
    centres of mass) rounds differently at another tool mass: here (AMD EPYC)
    the 1.5 and 2.5 kg keyframes differ by 1 ulp (1.4e-17 rad) in one joint,
    with OpenBLAS's generic kernel (OPENBLAS_CORETYPE=Prescott) by up to 13.
    Given the same keyframe the two runs agree to the bit, so the bit-for-bit
    equality this test once asserted held only where the IK happened to round
    alike. Measured here: e_p 2.6e-12 apart (relative; 9.7e-14 with the generic
    kernel), the TP weights 6.4e-11 of their largest. The tolerances below are
    ~800x those; a tool 1 % too heavy or too light moves e_p by 1.2e-2 and
    7.9e-2 and the weights by 5e-2 (0.01 %: e_p by 3e-4), 1e5 times more.
    """
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup, learn_holes

    n = len(two_masses.conf.task.holes)
    mixed = learn_holes(two_masses, [0, n], np.zeros((2, 25, 7)), "zero")
    alone = Setup.from_conf(compose_conf([*ONE, "task.tool_mass=2.5"]))
    (heavy,) = learn_holes(alone, [0], np.zeros((1, 25, 7)), "zero")
    # exactly the same epochs: the closest e_p is 0.24 % from e_c, the runs ~1e-12 apart
    assert (mixed[1].epochs, mixed[1].converged) == (heavy.epochs, heavy.converged)
    assert len(mixed[1].e_p) == len(heavy.e_p)
    np.testing.assert_allclose(mixed[1].e_p, heavy.e_p, rtol=2e-9, atol=0)
    np.testing.assert_allclose(mixed[1].weights, heavy.weights, rtol=0,
                               atol=5e-8 * np.abs(heavy.weights).max())
    # the heavier tool is a different task: its tracking error differs
    assert abs(mixed[0].e_p[0] - mixed[1].e_p[0]) > 0.1


def test_loo_leaves_out_only_the_instance_itself(two_masses, monkeypatch):
    """Same hole at the other mass stays in; same hole, same mass goes."""
    from cmpx import protocols

    s = two_masses
    n = len(s.conf.task.holes)
    db = protocols.new_database(s)
    for i, value in ((0, 1.0), (n, 2.0), (6, 4.0), (n + 6, 8.0)):
        protocols.add_entry(s, db, i, np.full((25, 7), value), 1, "learn")
    import dataclasses

    s = dataclasses.replace(s, conf=dataclasses.replace(
        s.conf, database=dataclasses.replace(s.conf.database, generalizer="mean")))
    from cmpx.learner import HoleResult

    calls = []

    def learn_holes(setup, holes, initial, name, **kw):
        calls.append((list(holes), np.array(initial)))
        return [HoleResult(h, 1, True, [0.0], w, name) for h, w in zip(holes, initial, strict=True)]

    monkeypatch.setattr(protocols, "learn_holes", learn_holes)
    protocols.loo(s, recorder=None, db=db)
    holes, initial = calls[0]
    assert holes == [0, n]
    np.testing.assert_allclose(initial[:, 0, 0], [(2 + 4 + 8) / 3, (1 + 4 + 8) / 3])


def test_generalizers_take_any_query_dimension_and_2d_is_unscaled(two_masses):
    from cmpx import protocols
    from cmpx.database.generalize import make_generalizer

    rng = np.random.default_rng(0)
    C = np.column_stack([rng.uniform(0.45, 0.65, 12), rng.uniform(-0.1, 0.1, 12),
                         np.repeat([0.5, 1.5, 2.5], 4)])
    W = np.column_stack([3 * C[:, 2] + C[:, 0], np.sin(10 * C[:, 1])])
    q = np.array([[0.55, 0.0, 1.5]])
    for name in ("gpr", "lwr", "mean"):
        assert np.all(np.isfinite(make_generalizer(name).fit(C, W).predict(q)))
    # the GP on scaled queries is the GP on queries divided by the scale
    scale = [1.0, 1.0, 10.0]
    a = make_generalizer("gpr", query_scale=scale).fit(C, W).predict(q, return_std=True)
    b = make_generalizer("gpr").fit(C / scale, W).predict(q / scale, return_std=True)
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    # the protocols scale tool_mass to the positions' spread, and leave (x, y) alone
    db = Database(25, 7, 3, query_names=["x", "y", "tool_mass"], query_units=["m", "m", "kg"])
    for c in C:
        db.add(c, np.zeros((25, 7)))
    scale = protocols.query_scale(two_masses, db)
    assert scale[:2].tolist() == [1.0, 1.0]
    np.testing.assert_allclose(scale[2], C[:, 2].std() / C[:, :2].std(axis=0).mean())
    import dataclasses

    plain = dataclasses.replace(two_masses, query_names=("x", "y"))
    assert protocols.generalizer(plain, db).get_params()["query_scale"] is None


def test_query_names_round_trip_and_old_files_read_as_xy(tmp_path):
    db = Database(2, 1, 3, query_names=["x", "y", "tool_mass"], query_units=["m", "m", "kg"])
    db.add([0.5, 0.0, 1.5], np.ones((2, 1)))
    back = Database.load(db.save(tmp_path / "a.npz"))
    assert back.query_names == ("x", "y", "tool_mass") and back.query_units == ("m", "m", "kg")
    assert back == db
    plain = Database(2, 1)
    plain.add([0.5, 0.0], np.ones((2, 1)))
    assert plain.query_names == ("x", "y") and plain.query_units == ("m", "m")
    with pytest.raises(ValueError, match="query_dim"):
        Database(2, 1, 2, query_names=["x", "y", "tool_mass"], query_units=["m", "m", "kg"])


def test_a_database_file_without_query_names_loads_as_xy(tmp_path):
    """A file written before the names existed: the header lacks both fields."""
    import json

    db = Database(2, 1)
    db.add([0.5, 0.0], np.ones((2, 1)))
    path = db.save(tmp_path / "old.npz")
    with np.load(path) as f:
        members = {k: f[k] for k in f.files}
    header = json.loads(members["header"].tobytes())
    del header["query_names"], header["query_units"]
    members["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, **members)
    back = Database.load(path)
    assert back.query_names == ("x", "y") and len(back) == 1


@pytest.fixture(scope="module")
def mass_run(tmp_path_factory):
    from conftest import run_cmpx_here

    out = tmp_path_factory.mktemp("masses") / "run"
    done = run_cmpx_here("learn", *ONE, "task.tool_masses=[0.5,2.5]", f"hydra.run.dir={out}",
                    cwd=out.parent)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.slow
def test_tables_have_tool_mass_and_duration(mass_run):
    for name in ("epochs.csv", "summary.csv"):
        table = pd.read_csv(mass_run / name)
        assert {"tool_mass", "duration"} <= set(table.columns)
        np.testing.assert_allclose(table["duration"], 1.0)
    summary = pd.read_csv(mass_run / "summary.csv")
    assert sorted(summary["tool_mass"]) == [0.5, 2.5]
    assert (summary["hole"] == 0).all()
    db = Database.load(mass_run / "database.npz")
    assert db.query_names == ("x", "y", "tool_mass")
    learned = summary[summary["converged"]]
    assert sorted(db.queries[:, 2]) == sorted(learned["tool_mass"])


@pytest.mark.slow
def test_seeded_expand_grows_a_copy_and_leaves_the_file_alone(mass_run, cmpx):
    given = mass_run / "database.npz"
    before = given.read_bytes()
    seed = Database.load(given)
    run = cmpx.cwd / "expand"
    done = cmpx("expand", *ONE, "task.tool_masses=[1.5]", "database.generalizer=mean",
                f"database.path={given}", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr
    assert given.read_bytes() == before
    grown = Database.load(run / "database.npz")
    assert grown.query_names == ("x", "y", "tool_mass")
    summary = pd.read_csv(run / "summary.csv")
    assert summary["initial"].tolist() == (["mean"] if len(seed) else ["zero"])
    assert len(grown) == len(seed) + int(summary["converged"].sum())
    np.testing.assert_array_equal(grown.queries[: len(seed)], seed.queries)


@pytest.mark.slow
def test_a_database_that_does_not_cover_the_masses_exits_2(cmpx, tmp_path):
    db = Database(25, 7)
    db.add([0.45, 0.0], np.zeros((25, 7)))
    path = db.save(tmp_path / "xy.npz")
    run = cmpx.cwd / "run"
    done = cmpx("loo", *ONE, "task.tool_masses=[0.5,1.5]", f"database.path={path}",
                f"hydra.run.dir={run}")
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip()
    assert "\n" not in line and "(x, y)" in line and "(x, y, tool_mass)" in line, line
    assert not run.exists()


def test_a_mass_not_above_zero_exits_2(cmpx):
    run = cmpx.cwd / "run"
    done = cmpx("learn", *ONE, "task.tool_masses=[1.5,0]", f"hydra.run.dir={run}")
    assert done.returncode == 2
    line = done.stderr.strip()
    assert "\n" not in line and "task.tool_masses[" in line, line
    assert not run.exists()


def test_an_estimate_of_the_tp_alone_is_the_tp_of_the_full_estimate():
    from cmpx.database.generalize import estimate_initial

    db = Database(3, 2)
    rng = np.random.default_rng(1)
    for c in rng.uniform(0, 0.1, (5, 2)):
        db.add(c, rng.standard_normal((3, 2)), rng.standard_normal((3, 4)))
    full = estimate_initial(db, [0.05, 0.05], "gpr", n_restarts_optimizer=0)
    tp = estimate_initial(db, [0.05, 0.05], "gpr", parts=("w_tau",), n_restarts_optimizer=0)
    # one computation: each part is its own fit (estimate_initial's Notes)
    assert tp.w_q is None and tp.w_q_std is None
    np.testing.assert_array_equal(tp.w_tau, full.w_tau)
    np.testing.assert_array_equal(tp.w_tau_std, full.w_tau_std)


def test_resume_reads_back_each_instance_by_hole_and_mass():
    """Previous maps a table row (hole, tool_mass) to its instance and its TP."""
    from cmpx.output.previous import Previous

    db = Database(2, 1, 3, query_names=["x", "y", "tool_mass"], query_units=["m", "m", "kg"])
    db.add([0.45, 0.0, 0.5], np.full((2, 1), 1.0), hole=0, tool_mass=0.5, protocol="learn")
    db.add([0.45, 0.0, 2.5], np.full((2, 1), 2.0), hole=0, tool_mass=2.5, protocol="learn")
    row = {"protocol": "learn", "hole": "0", "epochs": "1", "converged": "True",
           "initial": "zero", "failed": "False", "reason": ""}
    prev = Previous(summary=[{**row, "tool_mass": "0.5"}, {**row, "tool_mass": "2.5"}],
                    epochs=[{**row, "tool_mass": "2.5", "epoch": "1", "e_p": "7.0"},
                            {**row, "tool_mass": "0.5", "epoch": "1", "e_p": "3.0"},
                            {**row, "tool_mass": "1.5", "epoch": "1", "e_p": "5.0"}],
                    database=db)
    done = prev.results("learn", 2, 1, instance_of=lambda h, m, d=None: {0.5: 0, 2.5: 13}[m] + h)
    assert sorted(done) == [0, 13]
    assert done[13].e_p == [7.0] and done[13].weights[0, 0] == 2.0
    assert done[0].e_p == [3.0] and done[0].weights[0, 0] == 1.0
    assert len(prev.kept_epoch_rows()) == 2  # the 1.5 kg row belongs to no finished instance
