"""cmpx.analysis.generalization_tables (experiments/generalization.py's tables): its
tables from the runs' summaries, and the committed docs section is what it makes
from the committed runs."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cmpx.analysis.generalization_tables import BEGIN, END, payload_section, table, with_section

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "generalization"
DOC = ROOT / "docs" / "generalization.md"


def test_table_means_per_run_initial_and_mass():
    summary = pd.DataFrame({
        "run": ["loo_gpr"] * 4, "initial": ["gpr"] * 4, "tool_mass": [0.5, 0.5, 2.5, 2.5],
        "converged": [True, True, True, False], "e_p_first": [10.0, 20.0, 30.0, 50.0],
        "epochs": [1, 1, 2, 20]})
    t = table(summary).set_index("tool_mass")
    assert t.loc["all", "instances"] == 4 and t.loc["all", "converged"] == 3
    assert t.loc["all", "e_p_first_mean"] == pytest.approx(27.5)
    assert t.loc[2.5, "epochs_mean"] == pytest.approx(11.0)
    assert t.loc[0.5, "epochs_sem"] == 0.0


@pytest.mark.skipif(not (RESULTS / "runs" / "learn" / "summary.csv").exists(),
                    reason="no committed runs")
def test_the_docs_section_is_what_the_library_makes(tmp_path):
    out = tmp_path / "generalization"
    shutil.copytree(RESULTS / "runs", out / "runs",
                    ignore=shutil.ignore_patterns("*.mcap"))
    section = payload_section(out)
    assert with_section(DOC.read_text(), BEGIN, END, section.text) == DOC.read_text()
    for name in ("payload_loo.csv", "seeded_expand.csv", "orders.csv"):
        section.tables[name].to_csv(tmp_path / name, index=False)  # as the script writes it
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / name), pd.read_csv(RESULTS / name))
    # the 39 instances of the payload runs, each at its own mass
    summary = pd.read_csv(RESULTS / "runs" / "loo_gpr" / "summary.csv")
    assert len(summary) == 39
    assert sorted(set(summary["tool_mass"])) == [0.5, 1.5, 2.5]
    assert np.all(summary["initial"] == "gpr")


@pytest.mark.skipif(not (RESULTS / "runs" / "learn" / "epochs.csv").exists(),
                    reason="no committed runs")
def test_the_default_mass_in_the_mixed_batch_is_fig5s_learn():
    """The scene is compiled at 0.5 kg; its 1.5 kg simulations are the default task.

    Two computations: the mass set at run time (from the 0.5 kg scene's start
    keyframe) against the mass compiled in. The committed files agree to the
    bit because the 0.5 and 1.5 kg keyframes' IK happens to round alike on the
    machine that made them (and on this one); at other masses it does not (1
    to 13 ulp, see test_instances), and a rerun elsewhere need not either. So
    the tolerances are those of such an ulp in the start pose, measured here
    on this task (2.5 kg set at run time against compiled in, all 13 holes,
    learning on past e_c): e_p at most 9.9e-7 apart (relative) after the first
    execution, 2.1e-4 within the 6 epochs these runs take, 4e-3 by epoch 20
    (contact and learning amplify rounding from epoch to epoch). A 1.5 kg
    tool 1 % off moves the first e_p by at least 5.1e-3 at every hole.
    """
    mixed = pd.read_csv(RESULTS / "runs" / "learn" / "epochs.csv")
    fig5 = pd.read_csv(ROOT / "results" / "fig5" / "runs" / "learn" / "epochs.csv")
    both = mixed[mixed["tool_mass"] == 1.5].merge(fig5, on=["hole", "epoch"])
    # the same epochs of the same holes, and the same verdicts: exact, e_p is at
    # least 2.2 % from e_c in these runs, 100 times the rounding's 2.1e-4
    assert len(both) == len(fig5) == len(mixed[mixed["tool_mass"] == 1.5])
    assert (both["converged_x"] == both["converged_y"]).all()
    # the first execution: 100x its measured rounding, 1/50 of a 1 % mass error
    first = both[both["epoch"] == 1]
    assert len(first) == 13
    np.testing.assert_allclose(first["e_p_x"], first["e_p_y"], rtol=1e-4, atol=0)
    # every epoch: 10x the rounding grown over 6 epochs
    np.testing.assert_allclose(both["e_p_x"], both["e_p_y"], rtol=2e-3, atol=0)
