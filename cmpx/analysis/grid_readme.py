"""The stability grid's README, ``results/stability/README.md``.

Does gamma < 1 (eq 19) predict which learning gains keep converging? Every
number computed from the grid's tables and the identified models.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cmpx.analysis.grid import EARLY, GROWING, threshold_scores
from cmpx.analysis.grid_inputs import IDENTIFICATION
from cmpx.analysis.grid_readme_models import identification_section, method_section
from cmpx.analysis.grid_text import (
    SHORT,
    VARIANT_LABELS,
    fmt_cell,
    fmt_count,
    fmt_gains,
    fmt_range,
)


def format_summary(summary: pd.DataFrame) -> str:
    """The table ``experiments/stability_grid.py`` prints, and per variant how well
    gamma < 1 and the best threshold predict ``converging``.

    Parameters
    ----------
    summary : DataFrame
        ``grid.csv``.

    Returns
    -------
    str
    """
    cols = ["variant", "alpha_t", "beta_t", "gamma", "omega_peak", "outcome",
            "holes_converging", "e_p_first", "e_p_min", "epoch_min", "e_p_last",
            "rebound_max", "omega_error_median", "ratio_movement", "decay_early_median"]
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        lines = [summary[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}")]
    for r in threshold_scores(summary):
        lines.append(
            f"{r['variant']}: gamma < 1 at {r['below_one']}/{r['points']} grid points, "
            f"converging at {r['converging']}/{r['points']}; 'gamma < 1 <=> converging' "
            f"right at {100 * r['hit']:.0f} %; the best threshold, gamma <= "
            f"{r['best_threshold']:.3f}, right at {100 * r['best_hit']:.0f} %; "
            f"Spearman(gamma, rebound) = {r['spearman']:.2f}; converging gamma "
            f"{r['gamma_converging'][0]:.3f}-{r['gamma_converging'][1]:.3f}, not converging "
            f"{r['gamma_other'][0]:.3f}-{r['gamma_other'][1]:.3f}")
    return "\n".join(lines)


def _grid_tables(summary: pd.DataFrame) -> list[str]:
    lines = []
    for variant, s in summary.groupby("variant", sort=False):
        alphas, betas = sorted(s["alpha_t"].unique()), sorted(s["beta_t"].unique())
        cell = {(r.alpha_t, r.beta_t): f"{fmt_cell(r.gamma)} {SHORT.get(r.outcome, r.outcome)}"
                for r in s.itertuples()}
        lines += [f"{VARIANT_LABELS.get(variant, variant)}:", "",
                  "| α_t \\ β_t | " + " | ".join(f"{b:g}" for b in betas) + " |",
                  "| --- |" + " --- |" * len(betas)]
        lines += [f"| {a:g} | " + " | ".join(cell.get((a, b), "–") for b in betas) + " |"
                  for a in alphas]
        lines.append("")
    return lines


def _misses(s: pd.DataFrame, t: float) -> str:
    conv = s["outcome"] == "converging"
    high = s[conv & (s["gamma"] > t)]
    low = s[~conv & (s["gamma"] <= t)]
    parts = []
    if len(high):
        parts.append("converging above it: " + ", ".join(
            f"{fmt_gains(r.alpha_t, r.beta_t)} at γ = {r.gamma:.3g}" for r in high.itertuples()))
    if len(low):
        parts.append("failing at or below it: " + ", ".join(
            f"{fmt_gains(r.alpha_t, r.beta_t)} {r.outcome} at γ = {r.gamma:.3g}"
            for r in low.itertuples()))
    return "; ".join(parts) if parts else "none"


def _results(summary: pd.DataFrame, epochs: int, conf, scores: list[dict]) -> list[str]:
    """The README's findings, one bullet each: gamma < 1 as a yes/no test, as a graded
    measure, the frequency, the early rate and the cap."""
    from cmpx.stability import RegressionSettings

    lc = conf.learner
    variant = "capped" if lc.max_covariance is not None else "uncapped"
    # the defaults' grid point, when the grid has it
    d = summary[(summary["variant"] == variant) & (summary["alpha_t"] == lc.alpha_t)
                & (summary["beta_t"] == lc.beta_t)]
    T = RegressionSettings.from_conf(conf).duration
    return [*_yes_no(scores, epochs), *_graded(summary, epochs, conf, scores, d, variant),
            *_frequency(summary, scores, T, d), *_early_rate(summary, T, d, variant),
            *_cap(summary)]


def _yes_no(scores: list[dict], epochs: int) -> list[str]:
    """gamma < 1 as a yes/no test of convergence."""
    named = " and ".join(f"{r['converging']} of {r['points']} ({r['variant']})" for r in scores)
    out = []
    if all(r["below_one"] == 0 for r in scores) and any(r["converging"] for r in scores):
        out.append(
            "- **As a yes/no test, γ < 1 predicts nothing here.** It holds at no grid point, "
            f"yet {named} grid points converge for {epochs} epochs. Eq 19 is a sufficient "
            "condition for monotone convergence of an LTI idealisation. When it is violated "
            "by a few per cent, the mid-band error grows so slowly (at most by γ per epoch, "
            "from a small seed) that the low-frequency error, which falls faster, dominates "
            f"for {epochs} epochs.")
    else:
        out.append("- **γ < 1 as a yes/no test:** "
                   + "; ".join(f"{r['variant']}: γ < 1 at {r['below_one']} of {r['points']}, "
                               f"converging {r['converging']}, the rule right at "
                               f"{100 * r['hit']:.0f} %" for r in scores) + ".")
    return out


def _graded(summary: pd.DataFrame, epochs: int, conf, scores: list[dict], d: pd.DataFrame,
            variant: str) -> list[str]:
    """gamma as a graded measure: its rank correlation with the rebound, the best threshold."""
    rhos = " and ".join((f"{r['spearman']:.2f}" if np.isfinite(r["spearman"])
                         else "undefined (a constant)") + f" ({r['variant']})" for r in scores)
    good = all(r["spearman"] >= 0.8 for r in scores)
    head = "As a graded measure, γ ranks the gains well." if good else "As a graded measure:"
    text = [f"- **{head}** The Spearman "
            "correlation (`scipy.stats.spearmanr`) between γ and the worst hole's rebound "
            f"e_p({epochs})/min e_p (`rebound_max`) is {rhos}. The threshold t of the rule "
            "\"converging when γ ≤ t\" that is right most often (t over the grid's γ, the "
            "smallest of the best):"]
    for r in scores:
        s = summary[summary["variant"] == r["variant"]]
        t = r["best_threshold"]
        ranges = [f"{name}: " + (f"γ = {fmt_range(*g)}" if np.isfinite(g[0]) else "none")
                  for name, g in (("converging points", r["gamma_converging"]),
                                  ("the others", r["gamma_other"]))]
        rule = (f"γ ≤ {t:.4g} classifies {100 * r['best_hit']:.0f} % correctly (misses: "
                f"{_misses(s, t)})" if np.isfinite(t) else
                f"no γ of the grid is a useful threshold: calling every point failing is right "
                f"at {100 * r['best_hit']:.0f} %")
        text.append(f"{r['variant']}, {ranges[0]}, {ranges[1]}; {rule}.")
    thresholds = [r["best_threshold"] for r in scores if np.isfinite(r["best_threshold"])]
    if thresholds:
        text.append(f"Roughly, γ ≲ {fmt_range(min(thresholds), max(thresholds), '.2g')} keeps "
                    f"converging for {epochs} epochs.")
    lc = conf.learner
    if len(d):
        r = d.iloc[0]
        text.append(f"The project's defaults ({lc.alpha_t:g}, {lc.beta_t:g}, {variant}), at "
                    f"γ = {r['gamma']:.3g}, are {r['outcome']}: the worst hole's e_p at epoch "
                    f"{epochs} is {100 * (r['rebound_max'] - 1):.0f} % above its minimum.")
    return [" ".join(text)]


def _frequency(summary: pd.DataFrame, scores: list[dict], T: float,
               d: pd.DataFrame) -> list[str]:
    """Whether the error that grows again is at the frequency of the ratio's peak."""
    out = []
    res = 2 * np.pi / T
    freq = []
    for r in scores:
        s = summary[(summary["variant"] == r["variant"]) & (summary["outcome"] != "converging")]
        s = s[np.isfinite(s["omega_error_median"])]
        near = int((np.abs(s["omega_error_median"] - s["omega_peak"]) <= res).sum())
        freq.append((r["variant"], near, len(s)))
    if any(n for _, _, n in freq):
        capped = [(k, n) for v, k, n in freq if v == "capped" and n]
        verdict = " is predicted" if capped and capped[0][0] >= 0.75 * capped[0][1] else ""
        text = [f"- **The frequency{verdict}.** Where the error grows again, the dominant "
                "frequency of the tracking error in the last epoch (`omega_error_median`) is "
                "within the "
                f"{res:.2g} rad/s resolution of a {T:g} s epoch of the frequency of the ratio's "
                "peak (`omega_peak`) at the growing or diverged points: "
                + " and ".join(f"{k} of {n} ({v})"
                               for v, k, n in freq if n)
                + " (`grid.png`, third column)."]
        c = summary[summary["variant"] == "capped"]
        if len(c):
            top = c[c["beta_t"] == c["beta_t"].max()]
            peak = fmt_range(top["omega_peak"].min(), top["omega_peak"].max())
            seen = fmt_range(top["omega_error_median"].min(), top["omega_error_median"].max())
            text.append(f"For example, for β_t = {top['beta_t'].iloc[0]:g} (capped) the peak is "
                        f"at {peak} rad/s and the observed error at {seen} rad/s.")
        if len(d):
            w = float(d.iloc[0]["omega_peak"])
            text.append(f"At the defaults the peak is at {w:.3g} rad/s ≈ {w / (2 * np.pi):.2g} Hz; "
                        "the same gains learned past convergence are in "
                        "`results/long_run/long_run.csv`, whose `osc_hz` column is the frequency "
                        "of the 1–10 Hz tracking error `osc_mm` in each epoch.")
        out.append(" ".join(text))
    return out


def _early_rate(summary: pd.DataFrame, T: float, d: pd.DataFrame, variant: str) -> list[str]:
    """The early decay of e_p against eq 18's ratio at the movement's fundamental."""
    from scipy import stats

    out = []
    c = summary[summary["variant"] == "capped"]
    if len(c) > 1:
        obs, pred = c["decay_early_median"], c["ratio_movement"]
        diff = np.abs(obs - pred)
        rho = stats.spearmanr(pred, obs).statistic if pred.nunique() > 1 else np.nan
        picks = [c.iloc[0]] + ([d.iloc[0]] if len(d) and variant == "capped" else []) + [c.iloc[-1]]
        examples = ", ".join(f"{p['decay_early_median']:.3g} against {p['ratio_movement']:.3g} "
                             f"at {fmt_gains(p['alpha_t'], p['beta_t'])}" for p in picks)
        out.append(
            f"- **The early rate{' is predicted' if diff.median() < 0.05 else ''}.** With the "
            f"cap, the observed decay of e_p per epoch over epochs 1–{EARLY} "
            "(`decay_early_median`) against |E_i/E_{i−1}| of eq 18 at the movement's "
            f"fundamental 2π/{T:g} s (`ratio_movement`; `grid.png`, fourth column): Spearman "
            f"{rho:.2f}, median |difference| {diff.median():.2g} (largest {diff.max():.2g}) over "
            f"the {len(c)} points. For example, {examples}.")
    return out


def _cap(summary: pd.DataFrame) -> list[str]:
    """What the covariance cap does to gamma and to the outcome."""
    out = []
    if {"capped", "uncapped"} <= set(summary["variant"]):
        keys = ["alpha_t", "beta_t"]
        m = summary[summary["variant"] == "capped"].merge(
            summary[summary["variant"] == "uncapped"], on=keys, suffixes=("_c", "_u"))
        higher = int((m["gamma_u"] > m["gamma_c"]).sum())
        worse = int(((m["outcome_u"] == "diverged") & (m["outcome_c"] == "converging")).sum())
        lead = ("The cap matters as the criterion says it should: "
                if higher == len(m) and worse else "The cap: ")
        out.append(f"- {lead}uncapped γ exceeds capped γ at {fmt_count(higher, len(m))} of the "
                   f"{len(m)} gains, and uncapped learning diverges at {worse} gains where capped "
                   "learning converges.")
    return out


def _learning_commands(summary: pd.DataFrame, scores: list[dict], epochs: int) -> str:
    c = summary[summary["variant"] == "capped"]
    warned = int((c["gamma"] >= 1).sum())
    lines = [
        "## For the learning commands",
        "",
        "`cmpx learn`, `cmpx loo` and `cmpx expand` log the criterion for their gains on one "
        "line",
        "(`cmpx.stability.log_cached_check`, called in `cmpx/commands/protocols.py`), from "
        "models cached on disk",
        "only: a learning command never identifies. The cache is `<cache>/stability/` "
        "(`cmpx.stability.store`,",
        "`<cache>` from `cmpx.cache.trusted_cache_dir()`): `plant-<fingerprint>.json` holds T "
        "and C, keyed by",
        "a hash of the compiled scene, the hole, the controller's gains, the identification's "
        "settings, the",
        "library versions and the identifying code (`plant_fingerprint`); "
        "`regression-<key>.json` holds one Q,",
        "keyed by the regression's settings, the signal, the versions and the code "
        "(`regression_key`). A file is",
        "parsed as JSON, never unpickled, and read only if only the user can have written it; "
        "a missing,",
        "untrusted or malformed file is a cache miss. On a miss the command logs that "
        "`cmpx stability` with",
        "the same overrides computes the models, and goes on. `cmpx stability`, "
        "`cmpx.stability.check(conf)`",
        "(γ, the peak frequency and `warning()`) and `stability_margin(conf)` (γ alone) "
        "identify P and Q on a",
        "miss and write the cache.",
    ]
    if len(c):
        lines.append(f"`warning()` fires at γ ≥ 1: at {fmt_count(warned, len(c))} of the {len(c)} "
                     "capped grid points"
                     + (", the defaults included" if warned == len(c) else "") + ".")
        r = next((r for r in scores if r["variant"] == "capped"), None)
        if r is not None and np.isfinite(r["best_threshold"]):
            lines.append(f"`warning(threshold=t)` with t just above {r['best_threshold']:.4g} "
                         f"(the threshold above) flags the gains the rule calls failing within "
                         f"{epochs} epochs, right at {100 * r['best_hit']:.0f} % of the grid.")
    return "\n".join(lines) + "\n"


def readme(summary: pd.DataFrame, holes: pd.DataFrame, curves: pd.DataFrame, ident, conf,
           out: Path, command: str) -> str:
    """README.md of the grid, every number computed from its arguments.

    Parameters
    ----------
    summary, holes, curves : DataFrame
        ``grid.csv``, ``grid_holes.csv``, ``grid_epochs.csv``.
    ident : dict or None
        :func:`read_identification`; None: the README names the command.
    conf : CmpxConf
        The defaults (the learner's gains, the ``stability`` section, the
        movement's duration).
    out : Path
        The output directory, named in the commands.
    command : str
        The command that wrote the file.

    Returns
    -------
    str
    """
    epochs = int(curves["epoch"].max())
    hole_ids = sorted(int(h) for h in holes["hole"].unique())
    scores = threshold_scores(summary)
    n_a, n_b = summary["alpha_t"].nunique(), summary["beta_t"].nunique()
    run_stability = f"cmpx stability hydra.run.dir={out / 'cmpx_stability'}"
    parts = [
        "# The stability check of Section III-C (eqs 18–20, Fig. 1), in our model",
        "",
        f"Written by `{command}` (this file included) from `grid.csv`, `grid_holes.csv`,",
        "`grid_epochs.csv` (the learner on the grid, and `grid.png`) and "
        "`cmpx_stability/identification.json`",
        f"(written by `{run_stability}`, the run at the defaults).",
        "`python experiments/stability_grid.py --from-csv` rewrites this file and `grid.png` "
        "from those files",
        "without simulating.",
        "",
        method_section(ident, conf),
    ]
    if ident is None:
        parts.append(f"`{IDENTIFICATION}` is missing: run `{run_stability}`, then "
                     f"`python experiments/stability_grid.py --from-csv --out {out}` to add the "
                     "identified models and γ at the paper's gains.\n")
    else:
        parts.append(identification_section(ident, conf))
    parts += [
        "## Does γ < 1 predict the gains that keep converging? (`grid.csv`, `grid.png`)",
        "",
        f"We ran the learner for {epochs} epochs at holes {', '.join(map(str, hole_ids))}, from "
        f"an empty database, on a {n_a} × {n_b} grid of",
        "(α_t, β_t) (`grid_epochs.csv`: e_p per epoch; `grid_holes.csv`: each hole's outcome). "
        "A grid point's outcome",
        "is that of its worst hole. The rules were fixed before the run: *diverged* means a "
        f"simulation failed or e_p({epochs}) ≥ e_p(1);",
        f"*growing* means e_p({epochs}) > {GROWING:g} × min e_p; otherwise the point is "
        "*converging*. Each cell shows γ and the outcome:",
        "",
        *_grid_tables(summary),
        "The results:",
        "",
        *_results(summary, epochs, conf, scores),
        "",
        _learning_commands(summary, scores, epochs),
    ]
    return "\n".join(parts)
