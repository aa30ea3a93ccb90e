"""What the experiment scripts call, on a reduced task (cmpx.analysis): the long
run, the deviations, the e_c calibration, the stability grid, the runner of
reproduce_fig5.py and the robust law's checks; their tables, figures and README
texts hold the numbers computed, and bad input is one line naming it."""

import numpy as np
import pandas as pd
import pytest

from cmpx.analysis import deviations, long_run, robust
from cmpx.analysis.compose import OverrideError, compose_conf
from cmpx.convergence import epochs_to_threshold

QUICK = ["experiment=quick", "task.only=[0]", "log.mcap=false", "nthread=1"]


def _long_run(overrides, extra, tail=15):
    """Curves, summary and config of long_run.py's one setting."""
    df, conf = long_run.collect(overrides, [0], extra)
    return df, long_run.summarize(df, tail, 1e3 * conf.task.insertion_depth), conf


@pytest.mark.slow
def test_long_run_writes_curves_past_convergence(tmp_path):
    from cmpx.analysis.figures_long_run import plot_setting

    # e_c huge: converged at epoch 1, then 2 epochs more
    df, summary, conf = _long_run([*QUICK, "learner.e_c=1e9"], 2, tail=2)
    df.to_csv(tmp_path / "long_run_test.csv", index=False)  # as long_run.py writes it
    back = pd.read_csv(tmp_path / "long_run_test.csv")
    assert list(back.columns) == long_run.COLUMNS
    assert back["epoch"].tolist() == [1, 2, 3]
    assert (back["hole"] == 0).all() and (back["converged_at"] == 1).all()
    assert back["e_p"].tolist() == df["e_p"].tolist()
    assert list(summary.columns) == long_run.SUMMARY_COLUMNS
    row = summary.iloc[0]
    assert row["epochs_after"] == 2 and bool(row["stayed_below"])
    assert row["final"] == back["e_p"].iloc[-1]
    plot_setting(df, conf, tmp_path / "long_run_test.png", "test", 2)
    assert (tmp_path / "long_run_test.png").stat().st_size > 0


@pytest.mark.slow
def test_long_run_keeps_each_hole_to_its_convergence_plus_extra():
    # e_c between the curve's values: converged at a later epoch, the rows end
    # extra epochs after it, and the count follows the one rule
    df, _ = long_run.collect([*QUICK, "learner.e_c=1e9"], [0], 3)
    e_c = float(np.mean(df["e_p"].iloc[1:3]))  # met at epoch 2 or 3, not at 1
    back, _ = long_run.collect([*QUICK, f"learner.e_c={e_c}"], [0], 1)
    conv = int(epochs_to_threshold(back["e_p"].to_numpy(), e_c)[0])
    assert conv in (2, 3) and (back["converged_at"] == conv).all()
    assert back["epoch"].tolist() == list(range(1, conv + 2))


@pytest.mark.slow
def test_long_run_never_converged():
    # e_c tiny: never converges, stops at max_epochs = 2
    df, summary, _ = _long_run([*QUICK, "learner.e_c=1e-9", "learner.max_epochs=2"], 3)
    assert len(df) == 2 and (df["converged_at"] == 0).all()
    assert "never" in long_run.format_table(summary, 1e-9, 3, 15, "defaults")


@pytest.mark.slow
def test_long_run_readme_holds_the_printed_tables():
    tables, finals = [], []
    for overrides in long_run.SETTINGS.values():
        df, summary, _ = _long_run([*QUICK, "learner.max_epochs=2", *overrides], 1, tail=2)
        tables.append(long_run.format_table(summary, float(df["e_c"].iloc[0]), 1, 2,
                                            " ".join(overrides) or "defaults"))
        finals.append(df["e_p"].iloc[-1])
    text = long_run.readme("python experiments/long_run.py", [0], 23.59, 1, tables)
    assert "\n".join(tables) in text and "at holes 0, e_c = 23.59" in text
    for final in finals:
        assert f"{final:7.2f}".strip() in text


def test_bad_input_is_one_line_naming_it():
    for overrides, key in ((["learner.nope=1"], "nope"), (["learner.max_epochs=x"], "max_epochs")):
        with pytest.raises(OverrideError) as bad:
            compose_conf(overrides)
        assert key in str(bad.value) and "\n" not in str(bad.value)
    with pytest.raises(OverrideError, match="--holes"):
        long_run.check_holes(compose_conf(QUICK), [99])
    long_run.check_holes(compose_conf(QUICK), [0, 12])


@pytest.mark.slow
def test_deviations_one_row_per_variant(tmp_path):
    from cmpx.analysis.figures_deviations import plot_deviations

    summary, curves = deviations.run_variants(["defaults", "uncapped_b5"], 2, QUICK)
    assert list(summary.columns) == deviations.summary_columns()
    assert summary["variant"].tolist() == ["defaults", "uncapped_b5"]
    assert (summary["epochs_run"] == 2).all() and (summary["holes"] == 1).all()
    e_c = compose_conf(QUICK).learner.e_c
    assert (summary["e_c"] == e_c).all()  # the config's e_c: the run does not stop at it
    assert list(curves.columns) == deviations.CURVE_COLUMNS
    assert len(curves) == 2 * 1 * 2
    first = curves[curves["epoch"] == 1].set_index("variant")["e_p"]
    assert summary.set_index("variant")["e_p_mean_1"].to_dict() == first.to_dict()
    for variant, g in curves.groupby("variant"):
        count, ok = epochs_to_threshold(g.sort_values("epoch")["e_p"].to_numpy(), e_c)
        row = summary.set_index("variant").loc[variant]
        assert row["epochs_mean"] == count and row["converged"] == int(ok)
    plot_deviations(curves, summary, tmp_path / "deviations.png")
    assert (tmp_path / "deviations.png").stat().st_size > 0
    assert "uncapped_b5" in deviations.format_table(summary)


@pytest.mark.slow
def test_deviations_readme_holds_the_printed_table():
    summary, _ = deviations.run_variants(list(deviations.VARIANTS), 1, QUICK)
    assert summary["variant"].tolist() == list(deviations.VARIANTS)
    assert deviations.format_table(summary) in deviations.readme(summary, "command")


def _epochs_csv(path, curves):
    rows = [{"protocol": "learn", "hole": h, "epoch": e + 1, "e_p": v,
             "mean_error_mm": 1e3 * v / 4001}
            for h, c in enumerate(curves) for e, v in enumerate(c)]
    pd.DataFrame(rows).to_csv(path, index=False)


def test_calibrate_from_an_epochs_csv(tmp_path):
    from cmpx.analysis.calibration import curves_from, format_calibration

    csv = tmp_path / "epochs.csv"
    _epochs_csv(csv, np.arange(9.0, 1.0, -1.0)[None, :] + np.array([0, 1, 1, 2])[:, None])
    out = format_calibration(*curves_from(csv), frozen=23.59)
    assert "e_c = 6.5000 (any value in [6.0000, 7.0000)" in out
    assert "mean epochs at e_c: 5.00 over 4 holes" in out
    assert "steps" in out and "does NOT lie in [6.0000, 7.0000)" in out  # 23.59 is not


def test_calibrate_rejects_a_run_that_stopped(tmp_path):
    from cmpx.analysis.calibration import CurvesError, curves_from

    csv = tmp_path / "epochs.csv"
    _epochs_csv(csv, [[9.0, 8.0, 7.0], [9.0, 8.0, 7.0]])
    pd.read_csv(csv).iloc[:-1].to_csv(csv, index=False)  # hole 1 one epoch short
    with pytest.raises(CurvesError) as bad:
        curves_from(csv)
    err = str(bad.value)
    assert "stopped early" in err and "stop_at_e_c=false" in err and str(csv) in err


@pytest.mark.slow
def test_stability_grid_learns_each_gain_as_the_learner_does(tmp_path):
    from cmpx.analysis.figures_grid import plot_grid
    from cmpx.analysis.grid import VARIANTS, learn_grid

    overrides = {"capped": ["nthread=1", *VARIANTS["capped"], *QUICK]}
    confs = {v: compose_conf(o) for v, o in overrides.items()}
    summary, holes, epochs = learn_grid(overrides, confs, [(20.0, 20.0), (20.0, 5.0)], [0], 2)
    assert epochs[["beta_t", "epoch"]].values.tolist() == [[20, 1], [5, 1], [20, 2], [5, 2]]
    assert summary["beta_t"].tolist() == [20, 5] and (summary["holes"] == 1).all()
    assert len(holes) == 2
    # at the config's gains (alpha_t = beta_t = 20) the grid's curve is the learner's
    from cmpx.analysis.curves import learn_curves

    conf = compose_conf([*QUICK, "learner.stop_at_e_c=false", "learner.max_epochs=2"])
    curves, _ = learn_curves(conf)
    at_default = epochs[epochs["beta_t"] == 20]["e_p"].to_numpy()
    # one computation: a simulation's arithmetic is its own, its gains an array or not
    np.testing.assert_array_equal(at_default, curves["e_p"].to_numpy())
    plot_grid(summary, tmp_path / "grid.png")
    assert (tmp_path / "grid.png").stat().st_size > 0


@pytest.mark.slow
def test_reproduce_runner_waits_for_a_runs_input_and_keeps_the_order(tmp_path, capsys):
    import subprocess

    from cmpx.commands.side_by_side import Run, run_all

    plan = [
        Run("a", ["learn", "--cfg", "job", "seed=7"], None),
        Run("b", ["learn", "seed=-1"], "a"),           # bad input: exits 2
        Run("c", ["learn", "--cfg", "job", "seed=8"], "b"),  # its input failed: not run
        Run("d", ["loo", "--cfg", "job", "seed=9"], None),
    ]
    timings = {}
    with pytest.raises(subprocess.CalledProcessError) as failed:
        run_all(plan, 2, timings)
    assert failed.value.returncode == 2 and "seed=-1" in failed.value.cmd
    out, err = capsys.readouterr()
    starts = [out.index("+ cmpx " + " ".join(run.args) + "\n") for run in plan]
    assert starts == sorted(starts)
    assert "seed: 7" in out[starts[0]:starts[1]] and "seed: 9" in out[starts[3]:]
    assert "seed: 8" not in out
    assert "seed: must be >= 0" in err and "not run: b failed" in err
    assert set(timings) == {"a", "b", "d"}


def test_robust_held_checks_read_epochs_and_scatter_from_the_csv(tmp_path):
    # Two phases of one hole, written as step 6 writes them: the learning falls to
    # a floor; the held TP's e_p alternates 1.0 / 1.2, its minimum at epoch 52.
    learning = [30.0, 10.0, 2.0, 1.0, 1.1, 1.0]
    held = [1.2, 1.0, 1.2, 1.0, 1.2, 1.2]
    rows = ([(0, "learning", 0, k + 1, e, 5.0) for k, e in enumerate(learning)]
            + [(0, "held fixed", 0, 7 + k, e, 5.0) for k, e in enumerate(held)])
    pd.DataFrame(rows, columns=robust.HELD_COLUMNS).to_csv(tmp_path / "held_fixed.csv",
                                                           index=False)
    chk = robust.held_checks(tmp_path).set_index("phase")
    lrn, fix = chk.loc["learning"], chk.loc["held fixed"]
    assert lrn.converged_at == 3 and not lrn.relapsed and lrn.epoch_of_min == 4
    assert fix.converged_at == 7 and fix.epoch_of_min == 8 and not fix.within_1_1
    assert fix.e_p_50_over_min == pytest.approx(1.2)
    tail = np.array(held[-robust.TAIL:])
    assert fix.tail_scatter == pytest.approx(tail.std() / tail.mean())
    assert fix.max_over_min == pytest.approx(1.2) and np.isnan(lrn.max_over_min)


def test_floor_over_best_window_is_the_last_windows_median_over_the_best():
    # Falls to 1, stays there for a window, then drifts up to 2; the last
    # window's median is 2 (a single 9 in it does not move it).
    e_p = np.array([8, 4, 2, *[1] * 10, *[2] * 6, 9, 2, 2, 2], dtype=float)
    assert robust.floor_over_best_window(e_p) == pytest.approx(2.0)
    assert robust.floor_over_best_window(np.linspace(5, 1, 30)) == pytest.approx(1.0)
    assert robust.floor_over_best_window(np.array([3.0, 1.0, 2.0])) == 1.0  # one window
