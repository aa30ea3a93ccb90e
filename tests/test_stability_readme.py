"""cmpx.analysis.grid_readme: results/stability/README.md (what
experiments/stability_grid.py --from-csv writes) is made from the grid's CSVs and
cmpx_stability/identification.json, every number computed from them (no
simulation); bad inputs are named."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from scipy import stats

from cmpx.analysis.compose import compose_conf
from cmpx.analysis.figures_grid import plot_grid
from cmpx.analysis.grid import threshold_scores
from cmpx.analysis.grid_inputs import IDENTIFICATION, InputError, read_csvs, read_identification
from cmpx.analysis.grid_readme import readme
from cmpx.analysis.grid_text import VARIANT_LABELS

RESULTS = ROOT / "results" / "stability"
CSVS = ("grid.csv", "grid_holes.csv", "grid_epochs.csv")
SHORT = {"converging": "conv", "growing": "grow", "diverged": "div"}


def _copy(tmp_path: Path, identification: bool = False) -> Path:
    for name in CSVS:
        shutil.copy(RESULTS / name, tmp_path / name)
    if identification:
        (tmp_path / "cmpx_stability").mkdir()
        shutil.copy(RESULTS / "cmpx_stability" / "identification.json",
                    tmp_path / "cmpx_stability" / "identification.json")
    return tmp_path


def _table(text: str, title: str) -> dict[tuple[float, float], str]:
    """The cells of the γ / outcome table under ``title``: (alpha_t, beta_t) -> cell."""
    block = text.split(f"\n{title}:\n\n", 1)[1].split("\n\n", 1)[0].splitlines()
    betas = [float(b) for b in block[0].strip("|").split("|")[1:]]
    cells = {}
    for row in block[2:]:
        a, *rest = (c.strip() for c in row.strip("|").split("|"))
        cells.update({(float(a), b): c for b, c in zip(betas, rest, strict=True)})
    return cells


def _best_threshold(s: pd.DataFrame) -> tuple[float, float]:
    """The smallest t of the grid's γ at which "γ <= t <=> converging" is right most often."""
    conv = (s["outcome"] == "converging").to_numpy()
    g = s["gamma"].to_numpy()
    scores = [(np.mean((g <= t) == conv), -t) for t in [-np.inf, *sorted(set(g))]]
    hit, t = max(scores)
    return -t, hit


def _readme(out: Path) -> str:
    """README.md of ``out``, as ``stability_grid.py --from-csv --out <out>`` writes it."""
    return readme(*read_csvs(out), read_identification(out / IDENTIFICATION),
                  compose_conf(["nthread=1"]), out,
                  f"python experiments/stability_grid.py --out {out}")


def test_committed_readme_is_the_one_the_script_writes():
    summary, holes, curves = read_csvs(RESULTS)
    ident = read_identification(RESULTS / IDENTIFICATION)
    assert ident is not None
    text = readme(summary, holes, curves, ident, compose_conf(["nthread=1"]),
                  Path("results/stability"), "python experiments/stability_grid.py")
    assert (RESULTS / "README.md").read_text() == text


@pytest.mark.slow
def test_from_csv_writes_the_numbers_of_the_csvs(tmp_path):
    out = _copy(tmp_path)
    summary = pd.read_csv(out / "grid.csv")
    # numbers the committed grid does not hold, so they can only come from this file
    summary.loc[(summary["variant"] == "capped") & (summary["alpha_t"] == 5)
                & (summary["beta_t"] == 0), "gamma"] = 0.5
    summary.loc[(summary["variant"] == "uncapped") & (summary["alpha_t"] == 80)
                & (summary["beta_t"] == 40), "gamma"] = 123.4
    summary.to_csv(out / "grid.csv", index=False)
    text = _readme(out)
    plot_grid(read_csvs(out)[0], out / "grid.png")
    assert (out / "grid.png").stat().st_size > 0
    for variant, title in VARIANT_LABELS.items():
        s = summary[summary["variant"] == variant]
        cells = _table(text, title)
        assert len(cells) == len(s) == 30
        for r in s.itertuples():
            g = f"{r.gamma:.2f}" if r.gamma < 100 else f"{r.gamma:.0f}"
            assert cells[(r.alpha_t, r.beta_t)] == f"{g} {SHORT[r.outcome]}"
        conv = s["outcome"] == "converging"
        hit = 100 * np.mean((s["gamma"] < 1) == conv)
        assert (f"{variant}: γ < 1 at {int((s['gamma'] < 1).sum())} of 30, converging "
                f"{int(conv.sum())}, the rule right at {hit:.0f} %") in text
        rho = stats.spearmanr(s["gamma"], s["rebound_max"]).statistic
        assert f"{rho:.2f} ({variant})" in text
        t, best = _best_threshold(s)
        assert f"γ ≤ {t:.4g} classifies {100 * best:.0f} % correctly" in text
    assert "1 of 30" in text and "predicts nothing" not in text  # γ < 1 at (5, 0) now
    epochs = pd.read_csv(out / "grid_epochs.csv")
    holes = ", ".join(str(h) for h in sorted(epochs["hole"].unique()))
    assert f"for {epochs['epoch'].max()} epochs at holes {holes}," in text
    # no identification: the command that makes it is named, no model number is
    assert f"cmpx stability hydra.run.dir={out / 'cmpx_stability'}" in text
    assert "## The identified models" not in text
    for word in ("stability.CACHE", "cmpx/stability.py"):  # names of removed code
        assert word not in text


@pytest.mark.slow
def test_from_csv_takes_the_models_from_identification_json(tmp_path):
    out = _copy(tmp_path, identification=True)
    path = out / IDENTIFICATION
    ident = json.loads(path.read_text())
    ident["gamma"]["paper_eq20"]["gamma"] = 0.93
    ident["plant"]["closed_loop"]["fit_estimation"] = 77.7
    path.write_text(json.dumps(ident))
    text = _readme(out)
    assert "| paper, eq 20 | 0.93 | 15.4 rad/s |" in text
    assert "fit 77.7 % (estimation), 88.9 % (held out)" in text
    assert "γ < 1 with eq 20; ≥ 1 with our capped Q." in text
    kd, kp = ident["plant"]["controller"]["num"]
    assert f"**C** = K_p + K_d s = {kp:.4g} + {kd:.4g} s" in text
    # Q's table row: fits and DC gain from the JSON
    q = ident["q"]["ours_capped"]
    row = re.search(rf"\| {re.escape(q['label'])} \| ([^|]+) \| ([^|]+) \|", text)
    assert row.groups() == (f"{q['fit_estimation']:.1f} / {q['fit_validation']:.1f} %",
                            f"{q['dc_gain']:.3g}")


@pytest.mark.parametrize("spoil", ["missing_csv", "bad_json"])
def test_a_bad_input_is_named(tmp_path, spoil):
    out = _copy(tmp_path, identification=True)
    if spoil == "missing_csv":
        (out / "grid_holes.csv").unlink()
        named, read = out / "grid_holes.csv", read_csvs
    else:
        (out / IDENTIFICATION).write_text('{"plant": {}}')
        named, read = out / IDENTIFICATION, read_identification
    with pytest.raises(InputError) as bad:
        read(named if read is read_identification else out)
    assert str(named) in str(bad.value) and "\n" not in str(bad.value)


def test_threshold_scores_best_rule_when_nothing_converges():
    s = pd.DataFrame({"variant": "v", "gamma": [1.1, 1.3, 2.0], "rebound_max": [2.0, 3.0, np.inf],
                      "outcome": ["growing", "diverged", "diverged"]})
    (r,) = threshold_scores(s)
    assert r["best_threshold"] == -np.inf and r["best_hit"] == 1.0
    assert r["spearman"] == pytest.approx(1.0) and np.isnan(r["gamma_converging"][0])
    s.loc[0, "outcome"] = "converging"
    (r,) = threshold_scores(s)
    assert r["best_threshold"] == 1.1 and r["best_hit"] == 1.0
