"""experiments/long_run.py and experiments/deviations.py on a reduced task: their
CSVs (and figures) are written and read back with the expected columns and rows."""

import pandas as pd
from conftest import load_experiment

QUICK = ["experiment=quick", "task.only=[0]", "log.mcap=false"]


long_run = load_experiment("long_run")
deviations = load_experiment("deviations")


def test_long_run_writes_curves_past_convergence(tmp_path):
    # e_c huge: converged at epoch 1, then 2 epochs more
    df, summary, csv, png = long_run.run([*QUICK, "learner.e_c=1e9"], [0], 2, tmp_path,
                                         suffix="test", tail=2)
    assert csv == tmp_path / "long_run_test.csv" and png.stat().st_size > 0
    back = pd.read_csv(csv)
    assert list(back.columns) == long_run.COLUMNS
    assert len(back) == 3
    assert back["epoch"].tolist() == [1, 2, 3]
    assert (back["hole"] == 0).all() and (back["converged_at"] == 1).all()
    assert back["e_p"].tolist() == df["e_p"].tolist()
    assert list(summary.columns) == long_run.SUMMARY_COLUMNS
    row = summary.iloc[0]
    assert row["epochs_after"] == 2 and bool(row["stayed_below"])
    assert row["final"] == back["e_p"].iloc[-1]
    assert "hole" in long_run.format_table(summary, 1e9, 2, 2, "test")


def test_long_run_main_never_converged(tmp_path, capsys):
    # e_c tiny: never converges, stops at max_epochs = 2
    out = tmp_path / "lr"
    assert long_run.main(["--holes", "0", "--extra-epochs", "3", "--out", str(out),
                          "--overrides", *QUICK, "learner.e_c=1e-9",
                          "learner.max_epochs=2"]) == 0
    back = pd.read_csv(out / "long_run.csv")
    assert len(back) == 2 and (back["converged_at"] == 0).all()
    assert (out / "long_run.png").exists()
    assert "never" in capsys.readouterr().out


def test_deviations_writes_one_row_per_variant(tmp_path, capsys):
    assert deviations.main(["--variants", "defaults", "uncapped_b5", "--epochs", "2",
                            "--out", str(tmp_path), "--overrides", *QUICK]) == 0
    summary = pd.read_csv(tmp_path / "deviations.csv")
    assert list(summary.columns) == deviations.summary_columns()
    assert summary["variant"].tolist() == ["defaults", "uncapped_b5"]
    assert (summary["epochs_run"] == 2).all() and (summary["holes"] == 1).all()
    from cmpx.config import default_conf

    assert (summary["e_c"] == default_conf().learner.e_c).all()  # the frozen e_c, not the run's tiny one
    curves = pd.read_csv(tmp_path / "curves.csv")
    assert list(curves.columns) == deviations.CURVE_COLUMNS
    assert len(curves) == 2 * 1 * 2
    first = curves[curves["epoch"] == 1].set_index("variant")["e_p"]
    assert summary.set_index("variant")["e_p_mean_1"].to_dict() == first.to_dict()
    assert (tmp_path / "deviations.png").stat().st_size > 0
    assert "uncapped_b5" in capsys.readouterr().out


def test_epoch_counts_from_curves():
    import numpy as np

    wide = np.array([[30.0, 20.0, 10.0], [30.0, 25.0, 24.0], [10.0, np.nan, np.nan]])
    epochs, converged = deviations.epochs_at(wide, 23.34)
    assert epochs.tolist() == [2, 3, 1]
    assert converged.tolist() == [True, False, True]
