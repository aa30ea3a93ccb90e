"""The epochs-against-e_c sweep, the tips table and the GP's uncertainty
(cmpx.analysis.generalization, generalization_sweep and figures_generalization):
counts from hand-made e_p curves, the figure's lines against its CSV, the GP
standard deviation of protocol (b) against the analytic posterior, and the
Spearman table read back. No simulation: the learner is replaced where one
would run."""

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import scipy.stats

from cmpx.analysis import generalization as ga
from cmpx.analysis.figures_generalization import plot_epochs_vs_e_c, plot_uncertainty
from cmpx.analysis.generalization_sweep import SWEEP_BEGIN, SWEEP_END, sweep_section
from cmpx.analysis.generalization_tables import with_section
from cmpx.learner import HoleResult

E_C = 10.0
#: e_p curves (epochs 1..4) of four instances, (hole, tool_mass) -> e_p.
CURVES = {(0, 0.5): [30.0, 12.0, 9.0, 4.0],    # 10: epoch 3; 5: epoch 4; 20: epoch 2
          (6, 0.5): [8.0, 6.0, 5.0, 4.5],      # 10: 1; 5: 3; 20: 1
          (0, 2.5): [40.0, 25.0, 11.0, 10.5],  # never <= 10 (counted at 4); 20: epoch 3
          (6, 2.5): [19.0, np.nan, np.nan, np.nan]}  # failed after 1 epoch; 20: epoch 1


def epochs_table(curves=CURVES, protocol="learn", e_c=E_C) -> pd.DataFrame:
    rows = [{"protocol": protocol, "hole": h, "tool_mass": m, "epoch": k + 1, "e_p": e,
             "e_c": e_c}
            for (h, m), curve in curves.items() for k, e in enumerate(curve)
            if not np.isnan(e)]
    return pd.DataFrame(rows)


def test_epochs_against_e_c_follows_the_one_rule_on_hand_made_curves():
    e_p = ga.curves(epochs_table(), "learn")
    assert e_p.shape == (4, 4) and np.isnan(e_p.loc[(6, 2.5), 4])
    t = ga.epochs_against_e_c(e_p, E_C, [0.5, 1.0, 2.0], "zero")
    assert list(t.columns) == ga.SWEEP_COLUMNS
    by = t.set_index(["e_c_factor", "tool_mass"])
    # counted by hand from CURVES; the failed instance counts its one epoch run
    assert by.loc[(1.0, "all"), "epochs_mean"] == pytest.approx((3 + 1 + 4 + 1) / 4)
    assert by.loc[(1.0, "all"), "converged"] == 2
    assert by.loc[(1.0, 0.5), "epochs_mean"] == pytest.approx(2.0)
    assert by.loc[(1.0, 2.5), "converged"] == 0
    assert by.loc[(0.5, "all"), "epochs_mean"] == pytest.approx((4 + 3 + 4 + 1) / 4)
    assert by.loc[(0.5, 0.5), "converged"] == 2
    assert by.loc[(2.0, "all"), "epochs_mean"] == pytest.approx((2 + 1 + 3 + 1) / 4)
    assert by.loc[(2.0, "all"), "converged"] == 4
    assert by.loc[(2.0, "all"), "e_c"] == pytest.approx(20.0)
    assert by.loc[(1.0, "all"), "epochs_sem"] == pytest.approx(
        np.std([3, 1, 4, 1], ddof=1) / 2)
    # and the same as the rule applied curve by curve
    from cmpx.convergence import epochs_to_threshold

    for factor in (0.5, 1.0, 2.0):
        counts = [epochs_to_threshold([e for e in curve if not np.isnan(e)], factor * E_C)
                  for curve in CURVES.values()]
        assert by.loc[(factor, "all"), "epochs_mean"] == pytest.approx(
            np.mean([int(n) for n, _ in counts]))
        assert by.loc[(factor, "all"), "converged"] == sum(bool(ok) for _, ok in counts)


def test_curves_rejects_a_repeated_epoch_and_a_missing_protocol():
    table = epochs_table()
    with pytest.raises(ValueError, match="twice"):
        ga.curves(pd.concat([table, table.iloc[:1]]), "learn")
    with pytest.raises(ValueError, match="no 'loo' rows"):
        ga.curves(table, "loo")


def sweep_for(tasks=("payload", "one mass")) -> pd.DataFrame:
    e_p = ga.curves(epochs_table(), "learn")
    factors = [0.5, 1.0, 1.5, 2.0]
    return pd.concat([ga.epochs_against_e_c(e_p * scale, E_C, factors, name).assign(task=task)
                      for task in tasks for name, scale in (("zero", 1.0), ("gpr", 0.5))],
                     ignore_index=True)


def test_the_e_c_figure_draws_what_its_table_holds():
    sweep = sweep_for()
    fig = plot_epochs_vs_e_c(sweep)
    axes = fig.axes
    assert [ax.get_title().split(":")[0] for ax in axes] == ["payload", "one mass"]
    for ax, task in zip(axes, ["payload", "one mass"], strict=True):
        part = sweep[(sweep["task"] == task) & (sweep["tool_mass"] == "all")]
        lines = {line.get_label(): line for line in ax.get_lines()
                 if not line.get_label().startswith("_")}
        assert set(lines) == {"zero", "gpr", "not converged"}
        for name in ("zero", "gpr"):
            rows = part[part["initial"] == name]
            np.testing.assert_array_equal(lines[name].get_xdata(), rows["e_c_factor"])
            np.testing.assert_array_equal(lines[name].get_ydata(), rows["epochs_mean"])
        short = part[part["converged"] < part["instances"]]
        assert len(short) > 0  # the 2.5 kg hole 0 never meets e_c: marked
        np.testing.assert_array_equal(lines["not converged"].get_xdata(), short["e_c_factor"])
        np.testing.assert_array_equal(lines["not converged"].get_ydata(), short["epochs_mean"])


# --- the GP's standard deviation in protocol (b) ---

class _Setup:
    """What leave_one_out_initial reads of a setup: queries at points on a line."""

    def __init__(self, queries, generalizer="gpr"):
        from types import SimpleNamespace

        self.queries = np.asarray(queries, float)
        self.query_names = ("x", "y")
        self.model = SimpleNamespace(nu=2)
        self.conf = SimpleNamespace(
            seed=0, learner=SimpleNamespace(n_kernels=3),
            database=SimpleNamespace(generalizer=generalizer, gpr_restarts=0,
                                     lwr_bandwidth=0.05))


def _database(queries, weights):
    from cmpx.database import Database

    db = Database(n_kernels=3, n_dofs=2, query_dim=2)
    for c, w in zip(queries, weights, strict=True):
        db.add(c, w)
    return db


# six holes 5 cm apart on a line and one far from them; TPs smooth along x
POINTS = [[0.45 + 0.05 * i, 0.0] for i in range(6)] + [[1.5, 0.0]]
WEIGHTS = [np.outer(np.arange(1, 4), [np.sin(8 * x), np.cos(8 * x)]) for x, _ in POINTS]


def test_gp_std_is_the_analytic_posterior_and_grows_away_from_the_data():
    from cmpx.database.generalize import GPRGeneralizer
    from cmpx.protocols import tp_std

    C = np.asarray(POINTS[:6])
    # some scatter about the smooth map, so that the white noise is well above its bound
    # and the posterior at a training point is not a difference of near-equal numbers
    W = np.stack([w.ravel() for w in WEIGHTS[:6]])
    W = W + 0.1 * np.random.default_rng(0).standard_normal(W.shape)
    gp = GPRGeneralizer(n_restarts_optimizer=0).fit(C, W)
    assert gp.kernel_.k2.noise_level > 1e-4
    at = np.array([C[2], [2.5, 0.0]])  # a training point; far from every one
    _, std = gp.predict(at, return_std=True)
    # the posterior of sklearn's normalised outputs, by hand from the fitted kernel:
    # var(c) = k(c, c) - k(c, X) (K + alpha I)^-1 k(X, c), times each column's variance
    kernel = gp.kernel_
    K = kernel(C) + gp.alpha * np.eye(len(C))
    k_star = kernel(at, C)
    var = np.diag(kernel(at)) - np.einsum("qi,iq->q", k_star,
                                          scipy.linalg.cho_solve(scipy.linalg.cho_factor(K),
                                                                 k_star.T))
    analytic = np.sqrt(var)[:, None] * W.std(axis=0)[None, :]
    np.testing.assert_allclose(std, analytic, rtol=1e-6)
    scalar = tp_std(std.reshape(2, 3, 2))
    assert scalar.shape == (2,) and np.all(scalar > 0)
    assert scalar[1] > 3 * scalar[0]
    # far away the posterior is the prior: the signal plus the white noise
    prior = np.sqrt(kernel.k1.k1.constant_value + kernel.k2.noise_level)
    np.testing.assert_allclose(std[1], prior * W.std(axis=0), rtol=1e-6)


def test_leave_one_out_std_comes_from_the_fit_that_gave_the_estimate():
    from cmpx.database.generalize import estimate_initial
    from cmpx.protocols import generalizer, leave_one_out_initial

    setup = _Setup(POINTS)
    db = _database(POINTS, WEIGHTS)
    instances = [3, 6]  # an interior hole; the far point
    initial, std = leave_one_out_initial(setup, db, instances, return_std=True)
    assert std.shape == (2,) and np.all(std > 0)
    # the far point, an extrapolation from the others, is the least certain; an
    # interior hole, between neighbours 5 cm away, far more certain
    assert std[1] > 5 * std[0]
    others = db.subset(list(range(6)))
    estimate = estimate_initial(others, POINTS[6], generalizer(setup, others),
                                parts=("w_tau",))
    np.testing.assert_array_equal(initial[1], estimate.w_tau)
    assert std[1] == pytest.approx(estimate.w_tau_std.mean(), rel=1e-12)


@pytest.fixture(scope="module")
def tiny_setup():
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    return Setup.from_conf(compose_conf(
        ["task.only=[0,6,12]", "task.t_approach=0.5", "task.t_insert=0.4",
         "task.t_hold=0.1", "log.mcap=false", "learner.n_kernels=5", "nthread=1",
         "database.gpr_restarts=0"]))


def test_loo_writes_gp_std_to_summary_csv(tiny_setup, tmp_path, monkeypatch):
    from cmpx import protocols
    from cmpx.output.recorder import RunRecorder
    from cmpx.output.tables import SUMMARY_COLUMNS

    def learn_holes(setup, holes, initial, name, on_done=None, **kw):
        results = [HoleResult(h, 1, True, [1.0 + h], initial[i], name)
                   for i, h in enumerate(holes)]
        for r in results:
            on_done(r)
        return results

    monkeypatch.setattr(protocols, "learn_holes", learn_holes)
    setup = tiny_setup
    holes = protocols.selected_holes(setup)
    db = protocols.new_database(setup)
    for k in holes:
        x, y = setup.queries[k]
        protocols.add_entry(setup, db, k, np.full((5, 7), np.sin(9 * x) + y), 1, "learn")
    with RunRecorder.of(tmp_path / "gpr", setup) as rec:
        protocols.loo(setup, rec, db)
    summary = pd.read_csv(tmp_path / "gpr" / "summary.csv")
    assert list(summary.columns) == [*SUMMARY_COLUMNS, "gp_std"]
    _, std = protocols.leave_one_out_initial(setup, db, holes, return_std=True)
    np.testing.assert_allclose(summary["gp_std"], std, rtol=1e-15)
    assert (summary["gp_std"] > 0).all()
    # the other generalizers have no GP: no column
    setup.conf.database.generalizer = "lwr"
    try:
        with RunRecorder.of(tmp_path / "lwr", setup) as rec:
            protocols.loo(setup, rec, db)
    finally:
        setup.conf.database.generalizer = "gpr"
    assert list(pd.read_csv(tmp_path / "lwr" / "summary.csv").columns) == list(SUMMARY_COLUMNS)


# --- the tables and the docs section, from hand-made runs ---

def _write_run(root, name, protocol, curves, initial, gp_std=None):
    run = root / "runs" / name
    run.mkdir(parents=True)
    epochs_table(curves, protocol).to_csv(run / "epochs.csv", index=False)
    rows = []
    for i, ((h, m), curve) in enumerate(curves.items()):
        n, ok = ga.epochs_to_threshold(np.asarray(curve), E_C)
        rows.append({"protocol": protocol, "hole": h, "tool_mass": m, "x": 0.45 + 0.05 * h,
                     "y": 0.0, "epochs": int(n), "converged": bool(ok), "initial": initial,
                     "e_p_first": curve[0]})
        if gp_std is not None:
            rows[-1]["gp_std"] = gp_std[i]
    pd.DataFrame(rows).to_csv(run / "summary.csv", index=False)


@pytest.mark.slow
def test_sweep_tables_and_section_read_back(tmp_path):
    rng = np.random.default_rng(3)
    curves = {(h, m): list(np.sort(rng.uniform(3, 40, 5))[::-1] * (1 + m))
              for h in (0, 4, 6, 12) for m in (0.5, 1.5, 2.5)}
    std = rng.uniform(0.1, 1.0, len(curves))
    _write_run(tmp_path, "sweep_learn", "learn", curves, "zero")
    _write_run(tmp_path, "sweep_loo_gpr", "loo", {k: [e / 3 for e in v]
                                                  for k, v in curves.items()}, "gpr", std)
    section = sweep_section(tmp_path)
    text = section.text
    for name, frame in section.tables.items():  # as the script writes them
        frame.to_csv(tmp_path / name, index=False)
    out = {name: pd.read_csv(tmp_path / f"{name}.csv")
           for name in ("epochs_vs_e_c", "uncertainty", "tips", "uncertainty_spearman")}
    # one panel per task: the payload's runs alone here
    assert len(plot_epochs_vs_e_c(section.tables["epochs_vs_e_c.csv"]).axes) == 1
    assert len(plot_uncertainty(section.tables["uncertainty.csv"]).axes) == 1
    # Spearman read back against scipy on the per-instance columns it was computed from
    inst = out["uncertainty"]
    gp = inst[inst["initial"] == "gpr"]
    stats = out["uncertainty_spearman"].set_index(["tool_mass", "against"])
    rho, p = scipy.stats.spearmanr(gp["gp_std"], gp["e_p_first"])
    assert stats.loc[("all", "e_p_first"), "rho"] == pytest.approx(rho, rel=1e-12)
    assert stats.loc[("all", "e_p_first"), "p"] == pytest.approx(p, rel=1e-9)
    assert stats.loc[("all", "e_p_first"), "n"] == 12
    heavy = gp[gp["tool_mass"] == 2.5]
    rho_heavy = scipy.stats.spearmanr(heavy["gp_std"], heavy["e_p_first"]).statistic
    assert stats.loc[("2.5", "e_p_first"), "rho"] == pytest.approx(rho_heavy, rel=1e-12)
    # every gp_std of the run is in the table, by instance
    by = gp.set_index(["hole", "tool_mass"])["gp_std"]
    for (h, m), s in zip(curves, std, strict=True):
        assert by.loc[(h, m)] == pytest.approx(s, rel=1e-12)
    # tips: holes 0, 4, 12 of the four are tips
    tips = out["tips"].set_index(["initial", "group"])
    assert tips.loc[("gpr", "tip holes"), "instances"] == 9
    assert tips.loc[("zero", "interior holes"), "e_p_first_mean"] == pytest.approx(
        np.mean([curves[(6, m)][0] for m in (0.5, 1.5, 2.5)]))
    assert tips.loc[("zero", "extreme masses"), "instances"] == 8
    # the section, appended between its markers, quotes the table's numbers
    body = with_section("# Title\n\ntext\n", SWEEP_BEGIN, SWEEP_END, text, append=True)
    assert body.startswith("# Title") and SWEEP_BEGIN in body
    assert f"rho = {rho:.2f}" in text and text in body
    again = sweep_section(tmp_path).text
    assert again == text
    assert with_section(body, SWEEP_BEGIN, SWEEP_END, again, append=True) == body  # in place


def test_committed_spearman_table_matches_its_instances():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "results" / "generalization"
    if not (root / "uncertainty_spearman.csv").exists():
        pytest.skip("results/generalization has no uncertainty tables")
    stats = pd.read_csv(root / "uncertainty_spearman.csv")
    inst = pd.read_csv(root / "uncertainty.csv")
    for r in stats.itertuples():
        gp = inst[(inst["task"] == r.task) & (inst["initial"] == "gpr")]
        if r.tool_mass != "all":
            gp = gp[np.isclose(gp["tool_mass"], float(r.tool_mass))]
        rho, p = scipy.stats.spearmanr(gp["gp_std"], gp[r.against])
        assert len(gp) == r.n
        assert r.rho == pytest.approx(rho, rel=1e-9, abs=1e-12)
        assert r.p == pytest.approx(p, rel=1e-6)
