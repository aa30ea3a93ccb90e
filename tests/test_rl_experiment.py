"""cmpx.analysis.rl_vs_ilc (experiments/rl_vs_ilc.py's tables): executions to e_c
from run directories, and which runs an interrupted experiment resumes."""

import math

import pandas as pd
import pytest

from cmpx.analysis.rl_vs_ilc import executions_to_e_c, run_state, table
from cmpx.analysis.rl_vs_ilc_readme import readme


def _summary(path, rows):
    path.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(path / "summary.csv", index=False)


def test_medians_ratios_and_a_never_met_e_c(tmp_path):
    runs = tmp_path / "runs"
    d = runs / "seed0"
    ilc = [{"protocol": p, "hole": h, "epochs": e, "converged": True}
           for p, eps in (("learn", (4, 5, 6)), ("loo", (1, 1, 2)))
           for h, e in zip((0, 6, 12), eps, strict=True)]
    _summary(d / "ilc_a", [r for r in ilc if r["protocol"] == "learn"]
             + [{"protocol": "learn", "hole": 3, "epochs": 9, "converged": True}])  # not selected
    _summary(d / "ilc_b", [r for r in ilc if r["protocol"] == "loo"])

    def rl(to):
        return [{"hole": h, "rollouts_to_e_c": t, "rollouts": 785 if t is None else t,
                 "best_e_p": 20.0} for h, t in zip((0, 6, 12), to, strict=True)]

    _summary(d / "cmaes_zero", rl([401, 513, 721]))
    _summary(d / "pibb_zero", rl([600, None, None]))  # two never met e_c
    _summary(d / "cmaes_database", rl([1, 1, 8]))
    per = executions_to_e_c(runs, [0], [0, 6, 12], 800)
    tab = table(per, 800, 20).set_index("condition")
    assert tab.loc["ILC (a) from zero", "median_executions_to_e_c"] == 5
    assert tab.loc["ILC (b) from the database", "median_executions_to_e_c"] == 1
    cma = tab.loc["CMA-ES from zero"]
    assert cma["median_executions_to_e_c"] == 513 and cma["ratio_to_ilc"] == 513 / 5
    assert cma["orders_of_magnitude"] == pytest.approx(math.log10(513 / 5))
    assert tab.loc["CMA-ES from the database", "ratio_to_ilc"] == 1
    pibb = tab.loc["PI^BB from zero"]
    assert pibb["met_e_c"] == 1 and math.isinf(pibb["median_executions_to_e_c"])
    text = readme(tab.reset_index(), pd.DataFrame(), pd.DataFrame(),
                  type("A", (), {"holes": [0, 6, 12], "seeds": [0], "budget": 800,
                                 "population": 16})(), 23.59)
    assert "| PI^BB from zero | 1/3 | > 785 |" in text and "> 157 |" in text


def test_an_interrupted_run_is_resumed_not_taken_as_final(tmp_path):
    run = tmp_path / "run"
    assert run_state(run, 3) == "none"
    _summary(run, [{"hole": h, "epochs": 1} for h in (0, 6)])  # a protocol run, one hole short
    assert run_state(run, 3) == "partial" and run_state(run, 2) == "finished"
    rl = tmp_path / "rl"
    _summary(rl, [{"hole": h, "finished": h != 12} for h in (0, 6, 12)])  # cmpx rl, hole 12 on
    assert run_state(rl, 3) == "partial"
    pd.DataFrame({"hole": [0, 6, 12], "finished": True}).to_csv(rl / "summary.csv", index=False)
    assert run_state(rl, 3) == "finished"
