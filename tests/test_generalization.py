"""experiments/generalization.py: its tables from the runs' summaries, and the
committed docs section is what it writes from the committed runs."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import load_experiment

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "generalization"
gen = load_experiment("generalization")


def test_table_means_per_run_initial_and_mass():
    summary = pd.DataFrame({
        "run": ["loo_gpr"] * 4, "initial": ["gpr"] * 4, "tool_mass": [0.5, 0.5, 2.5, 2.5],
        "converged": [True, True, True, False], "e_p_first": [10.0, 20.0, 30.0, 50.0],
        "epochs": [1, 1, 2, 20]})
    t = gen.table(summary).set_index("tool_mass")
    assert t.loc["all", "instances"] == 4 and t.loc["all", "converged"] == 3
    assert t.loc["all", "e_p_first_mean"] == pytest.approx(27.5)
    assert t.loc[2.5, "epochs_mean"] == pytest.approx(11.0)
    assert t.loc[0.5, "epochs_sem"] == 0.0


@pytest.mark.skipif(not (RESULTS / "runs" / "learn" / "summary.csv").exists(),
                    reason="no committed runs")
def test_the_docs_section_is_what_the_script_writes(tmp_path):
    out = tmp_path / "generalization"
    shutil.copytree(RESULTS / "runs", out / "runs",
                    ignore=shutil.ignore_patterns("*.mcap"))
    doc = tmp_path / "generalization.md"
    shutil.copy(gen.DOC, doc)
    gen.write_tables(out, doc)
    assert doc.read_text() == gen.DOC.read_text()
    for name in ("payload_loo.csv", "seeded_expand.csv", "orders.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(out / name), pd.read_csv(RESULTS / name))
    # the 39 instances of the payload runs, each at its own mass
    summary = pd.read_csv(RESULTS / "runs" / "loo_gpr" / "summary.csv")
    assert len(summary) == 39
    assert sorted(set(summary["tool_mass"])) == [0.5, 1.5, 2.5]
    assert np.all(summary["initial"] == "gpr")


@pytest.mark.skipif(not (RESULTS / "runs" / "learn" / "epochs.csv").exists(),
                    reason="no committed runs")
def test_the_default_mass_in_the_mixed_batch_is_fig5s_learn_bit_for_bit():
    """The scene is compiled at 0.5 kg; its 1.5 kg simulations are the default task."""
    mixed = pd.read_csv(RESULTS / "runs" / "learn" / "epochs.csv")
    fig5 = pd.read_csv(ROOT / "results" / "fig5" / "runs" / "learn" / "epochs.csv")
    both = mixed[mixed["tool_mass"] == 1.5].merge(fig5, on=["hole", "epoch"])
    assert len(both) == len(fig5) == len(mixed[mixed["tool_mass"] == 1.5])
    np.testing.assert_array_equal(both["e_p_x"], both["e_p_y"])
