"""The figures and the table of Figs 4 and 5 from summary CSVs only
(cmpx.analysis.summaries, figures_fig4, figures_fig5: what experiments/fig4.py and
fig5.py call).

Small synthetic runs (4 holes, two seeds, learn / loo with two generalizers /
expand) are written into tmp_path; the library must reproduce a hand
computation of the means and standard errors, keep every input row, draw PNGs
that are not blank and Figures whose bars, markers, circles and numbers are the
ones the CSVs imply, and refuse inputs lacking a column with one line naming it.
"""

import csv
import math
import statistics
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from matplotlib.container import BarContainer, ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from cmpx.analysis import figures_fig4 as fig4
from cmpx.analysis import figures_fig5 as fig5
from cmpx.analysis.summaries import InputError, epochs_table, load_summaries, write_csv

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("protocol", "seed", "hole", "x", "y", "order", "epochs", "converged", "initial",
           "e_p_first", "e_p_last", "failed", "reason")
HOLES = {0: (0.45, 0.0), 1: (0.5, -0.05), 2: (0.5, 0.05), 3: (0.55, 0.0)}


# epochs per (protocol, generalizer, seed), holes 0..3; None marks a not-converged
# hole, which the learner records at max_epochs (10 here)
MAX_EPOCHS = 10
EPOCHS = {
    ("learn", "zero", 0): [5, 6, 4, 5],
    ("learn", "zero", 1): [5, 5, 6, None],
    ("loo", "gpr", 0): [2, 1, 2, 3],
    ("loo", "gpr", 1): [1, 2, 2, 2],
    ("loo", "mean", 0): [3, 2, 4, 3],
    ("loo", "mean", 1): [3, 3, 2, 4],
    ("expand", "gpr", 0): [5, 3, 2, 1],  # first hole learned from an empty database
    ("expand", "gpr", 1): [6, 2, 2, 2],
}
EXPAND_ORDER = [0, 3, 1, 2]  # hole learned 1st, 2nd, ...


def _rows(protocol: str, generalizer: str, seed: int) -> list[dict]:
    rows = []
    holes = EXPAND_ORDER if protocol == "expand" else list(HOLES)
    for position, hole in enumerate(holes, start=1):
        epochs = EPOCHS[(protocol, generalizer, seed)][hole]
        x, y = HOLES[hole]
        rows.append({
            "protocol": protocol, "seed": seed, "hole": hole, "x": x, "y": y,
            "order": position if protocol == "expand" else "",
            "epochs": MAX_EPOCHS if epochs is None else epochs,
            "converged": epochs is not None,
            "initial": "zero" if protocol == "expand" and position == 1 else generalizer,
            "e_p_first": 50.0 + hole, "e_p_last": 10.0 + hole, "failed": False, "reason": "",
        })
    return rows


def _write(path: Path, rows: list[dict], columns=COLUMNS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


@pytest.fixture
def runs(tmp_path) -> list[str]:
    """learn (both seeds in one file), loo gpr and loo mean (files), expand as two run
    directories, one per seed."""
    learn = _write(tmp_path / "learn.csv", _rows("learn", "zero", 0) + _rows("learn", "zero", 1))
    loo_gpr = _write(tmp_path / "loo_gpr.csv", _rows("loo", "gpr", 0) + _rows("loo", "gpr", 1))
    loo_mean = _write(tmp_path / "loo_mean.csv",
                      _rows("loo", "mean", 0) + _rows("loo", "mean", 1))
    expand = []
    for seed in (0, 1):
        _write(tmp_path / f"expand{seed}" / "summary.csv", _rows("expand", "gpr", seed))
        expand.append(str(tmp_path / f"expand{seed}"))
    return [str(learn), str(loo_gpr), str(loo_mean), *expand]


def _fig5(inputs: list[str], out: Path) -> pd.DataFrame:
    """summary.csv, table.csv and fig5.png into ``out``, as experiments/fig5.py writes them."""
    raw, df = load_summaries(inputs, fig5.REQUIRED)
    table = epochs_table(df)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(raw, out / "summary.csv")
    write_csv(table, out / "table.csv")
    fig5.plot_fig5(table, out / "fig5.png")
    return table


def _hand(protocol: str, generalizer: str) -> tuple[int, float, float, int]:
    values = [MAX_EPOCHS if e is None else e
              for (p, g, _), epochs in EPOCHS.items() if (p, g) == (protocol, generalizer)
              for e in epochs]
    not_converged = sum(e is None for (p, g, _), epochs in EPOCHS.items()
                        if (p, g) == (protocol, generalizer) for e in epochs)
    return (len(values), statistics.mean(values),
            statistics.stdev(values) / math.sqrt(len(values)), not_converged)


def _assert_png(path: Path) -> None:
    assert path.is_file()
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    rgb = image[..., :3]
    assert rgb.std() > 0.05  # not one flat colour
    assert (rgb.mean(axis=2) < 0.5).mean() > 0.005  # some ink on it
    background = np.abs(rgb - 1.0).max(axis=2) > 0.02  # anything not white
    assert 0.03 < background.mean() < 0.9
    assert (rgb.max(axis=2) - rgb.min(axis=2) > 0.2).mean() > 0.005  # some colour, not only grey


@pytest.fixture
def saved(monkeypatch) -> list[Figure]:
    """Every matplotlib Figure saved while the test runs, kept for inspection after the
    script has written (and closed) it."""
    figures = []
    original = Figure.savefig

    def keep(self, *args, **kwargs):
        figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figures


def _assert_fig5_draws_the_table(saved: list[Figure], table: pd.DataFrame) -> None:
    """One bar per table row at its mean with mean -/+ SE error bars, and the paper's
    value beside each."""
    (figure,) = saved
    (ax,) = figure.axes
    (bars,) = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert len(bars) == len(table) == 4
    heights = [bar.get_height() for bar in bars]
    assert heights == pytest.approx(table["mean_epochs"].tolist(), rel=1e-12)
    assert [bar.get_x() + bar.get_width() / 2 for bar in bars] == pytest.approx(range(4))
    # the error bars: one vertical segment per bar, mean -/+ SE
    errors = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    ours = errors[0]
    segments = ours.lines[2][0].get_segments()
    assert len(segments) == len(table)
    for seg, mean, se in zip(segments, table["mean_epochs"], table["se_epochs"], strict=True):
        assert seg[:, 1] == pytest.approx([mean - se, mean + se], rel=1e-12)
    # the paper's values: one diamond per bar, at the middle of its range
    diamonds = [line for line in ax.lines if line.get_marker() == "D"]
    assert len(diamonds) == len(errors) - 1 == 4
    expected = {"learn": 5.0, "loo": 2.0, "expand": 2.5}
    for line, x, protocol in zip(diamonds, range(4), table["protocol"], strict=True):
        assert line.get_xdata().tolist() == pytest.approx([x + 0.2])
        assert line.get_ydata().tolist() == pytest.approx([expected[protocol]])
    assert [t.get_text().split("\n")[0] for t in ax.get_xticklabels()] == [
        "(a) without", "(b) leave-one-out,", "(b) leave-one-out,", "(c) gradually building"]


def test_fig5_table_summary_and_png(runs, tmp_path, saved):
    out = tmp_path / "figs"
    _fig5(runs, out)

    table = pd.read_csv(out / "table.csv", keep_default_na=False)
    assert list(table["protocol"]) == ["learn", "loo", "loo", "expand"]
    assert list(table["generalizer"]) == ["none", "gpr", "mean", "gpr"]  # no "zero" bar
    assert list(table["label"]) == [
        "(a) without a database", "(b) leave-one-out, GPR",
        "(b) leave-one-out, mean baseline", "(c) gradually building the database, GPR"]
    for (protocol, gen), key in zip(zip(table["protocol"], table["generalizer"], strict=True),
                                    [("learn", "zero"), ("loo", "gpr"), ("loo", "mean"),
                                     ("expand", "gpr")], strict=True):
        row = table[(table["protocol"] == protocol) & (table["generalizer"] == gen)].iloc[0]
        n, mean, se, not_converged = _hand(*key)
        assert row["n"] == n == 8
        assert row["seeds"] == 2
        assert row["mean_epochs"] == pytest.approx(mean)
        assert row["se_epochs"] == pytest.approx(se)
        assert row["not_converged"] == not_converged
        assert row["converged"] == n - not_converged
    learn = table.iloc[0]
    assert learn["mean_epochs"] == pytest.approx(46 / 8)  # 5+6+4+5 + 5+5+6+10
    assert learn["not_converged"] == 1
    assert list(table["paper_approx"].astype(str)) == ["5", "2", "2", "2-3"]

    summary = pd.read_csv(out / "summary.csv", dtype=str, keep_default_na=False)
    inputs = [Path(p) / "summary.csv" if Path(p).is_dir() else Path(p) for p in runs]
    given = pd.concat([pd.read_csv(p, dtype=str, keep_default_na=False) for p in inputs],
                      ignore_index=True)
    assert len(summary) == 32  # 4 groups x 2 seeds x 4 holes
    pd.testing.assert_frame_equal(summary, given)  # all rows, cells as written
    _assert_png(out / "fig5.png")
    _assert_fig5_draws_the_table(saved, table)


@pytest.mark.slow
def test_fig5_single_seed_pooled_se(tmp_path, saved):
    """One seed: SE over the holes only; a single-row group has no SE (NaN), and no
    error bar. Two groups in, two bars out."""
    rows = _rows("learn", "zero", 0) + _rows("loo", "gpr", 0)[:1]
    path = _write(tmp_path / "one.csv", rows)
    out = tmp_path / "out"
    _fig5([str(path)], out)
    table = pd.read_csv(out / "table.csv")
    learn = table[table["protocol"] == "learn"].iloc[0]
    assert learn["mean_epochs"] == pytest.approx(5.0)
    assert learn["se_epochs"] == pytest.approx(statistics.stdev([5, 6, 4, 5]) / 2)
    assert np.isnan(table[table["protocol"] == "loo"].iloc[0]["se_epochs"])
    _assert_png(out / "fig5.png")
    (ax,) = saved[0].axes
    (bars,) = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert [bar.get_height() for bar in bars] == pytest.approx([5.0, 2.0])
    ours = next(c for c in ax.containers if isinstance(c, ErrorbarContainer))
    segments = ours.lines[2][0].get_segments()
    assert [seg[1, 1] - seg[0, 1] for seg in segments] == pytest.approx(
        [2 * learn["se_epochs"], 0.0])


def test_fig4_png_draws_each_hole_of_each_panel_with_its_epochs(runs, tmp_path, saved):
    out = tmp_path / "figs"
    out.mkdir()
    fig4.plot_fig4(load_summaries(runs, fig4.REQUIRED)[1], out / "fig4.png", "gpr", "gpr")
    _assert_png(out / "fig4.png")
    assert sorted(p.name for p in out.iterdir()) == ["fig4.png"]
    (figure,) = saved
    panels = figure.axes[:3]  # the fourth is the colour bar
    assert len(figure.axes) == 4
    groups = {"learn": ("learn", "zero"), "loo": ("loo", "gpr"), "expand": ("expand", "gpr")}
    for ax, protocol in zip(panels, fig4.PANELS, strict=True):
        circles = [p for p in ax.patches if isinstance(p, Circle)]
        assert len(circles) == len(HOLES), protocol
        centres = sorted(tuple(np.round(c.center, 6)) for c in circles)
        assert centres == sorted(HOLES.values())
        # the number in each circle: that hole's mean epochs over the two seeds
        key = groups[protocol]
        by_hole = {h: np.mean([MAX_EPOCHS if e[h] is None else e[h]
                               for k, e in EPOCHS.items() if k[:2] == key]) for h in HOLES}
        numbers = {}
        for text in ax.texts:
            x, y = text.get_position()
            for hole, centre in HOLES.items():
                if np.allclose((x, y), centre):
                    numbers[hole] = text.get_text()
        assert numbers == {h: f"{v:.1f}" for h, v in by_hole.items()}, protocol
        # a hole with a run that did not converge has a red dashed outline
        red = [c for c in circles if c.get_linestyle() == "--"]
        not_converged = [h for h in HOLES
                         if any(e[h] is None for k, e in EPOCHS.items() if k[:2] == key)]
        assert len(red) == len(not_converged) == (1 if protocol == "learn" else 0)
    # panel (c): the learning order as a dashed path through the holes
    (path,) = [line for line in panels[2].lines if line.get_linestyle() == "--"]
    drawn = np.column_stack([path.get_xdata(), path.get_ydata()])
    assert np.allclose(drawn, [HOLES[h] for h in EXPAND_ORDER], rtol=0, atol=1e-12)
    assert not [line for line in panels[0].lines + panels[1].lines]


def test_fig4_per_hole_mean_over_seeds():
    df = pd.DataFrame(_rows("expand", "gpr", 0) + _rows("expand", "gpr", 1))
    df["generalizer"] = "gpr"
    holes = fig4.per_hole(df).set_index("hole")
    assert holes.loc[0, "epochs"] == pytest.approx(5.5)  # (5 + 6) / 2
    assert holes.loc[3, "epochs"] == pytest.approx(1.5)  # (1 + 2) / 2
    assert list(holes.sort_values("order").index) == EXPAND_ORDER


@pytest.mark.parametrize("figure, dropped", [(fig5, "epochs"), (fig4, "order"), (fig4, "x")])
def test_a_missing_column_is_one_line_naming_it(figure, dropped, runs, tmp_path):
    bad = _write(tmp_path / "bad" / "summary.csv", _rows("learn", "zero", 0),
                 columns=[c for c in COLUMNS if c != dropped])
    with pytest.raises(InputError) as error:
        load_summaries([runs[0], str(bad.parent)], figure.REQUIRED)
    line = str(error.value)
    assert "\n" not in line
    assert str(bad) in line and dropped in line and "missing column" in line


@pytest.mark.parametrize("figure", [fig5, fig4])
def test_a_missing_file_is_one_line_naming_it(figure, runs, tmp_path):
    absent = tmp_path / "nowhere" / "summary.csv"
    with pytest.raises(InputError) as error:
        load_summaries([*runs, str(absent)], figure.REQUIRED)
    assert "\n" not in str(error.value) and str(absent) in str(error.value)
