"""Does gamma < 1 (eq 19) predict which learning gains keep converging?

On a grid of (alpha_t, beta_t) the learner runs ``--epochs`` epochs at a few
holes without stopping (``learner.stop_at_e_c=false``), every grid point and
hole in ONE batch (eq 15's gains are
per-simulation arrays), from an empty database; for each variant of the
regression (``capped``: the defaults, P capped at 1; ``uncapped``: eq 14 as
printed) gamma of eq 19 is computed with P identified on the simulated robot
and Q identified from that variant of our regression (``cmpx.stability``; the
metrics are in ``cmpx.analysis.grid``).

Outcome of a hole, from its e_p curve (fixed before looking at the results):
``diverged`` -- a simulation failed or e_p at the last epoch >= e_p at the
first; ``growing`` -- e_p at the last epoch > 1.25 x its minimum (it fell, then
rose again: oscillation or creep); ``converging`` -- otherwise. A grid point's
outcome is the worst over its holes. Also recorded: the late growth factor
per epoch (exp of the least-squares slope of log e_p over the last 5 epochs;
a mode that grows by gamma per epoch and dominates the error gives ~gamma)
and the dominant frequency of the tracking error in the last epoch (to
compare with the frequency where the ratio of eq 18 peaks).

    python experiments/stability_grid.py                   # ~3 min on 2 cores
    python experiments/stability_grid.py --variants capped --holes 6 --epochs 10
    python experiments/stability_grid.py --from-csv        # no simulation: from the CSVs

Also compared: the early decay of e_p (the geometric-mean factor per epoch
over epochs 1-5) with |E_i/E_{i-1}| of eq 18 at the movement's fundamental
2 pi / T, where most of the first epochs' error lies.

Writes ``<out>/grid.csv`` (one row per variant and grid point),
``<out>/grid_holes.csv`` (one row per grid point and hole),
``<out>/grid_epochs.csv`` (variant, alpha_t, beta_t, hole, epoch, e_p,
saturated_steps, failed), ``<out>/grid.png``, prints a table, and writes
``<out>/README.md``: every number in it computed from those CSVs and from
``<out>/cmpx_stability/identification.json`` (the models ``cmpx stability
hydra.run.dir=<out>/cmpx_stability`` identified; without it the README names
that command). ``--from-csv`` (alias ``--plot-only``) reads the CSVs instead of
simulating and rewrites ``grid.png`` and ``README.md``. Deterministic.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.compose import OverrideError, compose_conf  # noqa: E402
from cmpx.analysis.grid import (  # noqa: E402
    EARLY,
    GROWING,
    VARIANTS,
    margins_for,
    simulate,
    summarize,
    threshold_scores,
)
from cmpx.output.atomic import atomic_open, atomic_write  # noqa: E402


def plot(summary: pd.DataFrame, path: Path) -> None:
    variants = list(dict.fromkeys(summary["variant"]))
    fig, axes = plt.subplots(len(variants), 4, figsize=(20, 4.6 * len(variants)),
                             squeeze=False)
    colors = {"converging": "tab:green", "growing": "tab:orange", "diverged": "tab:red"}
    for row, variant in zip(axes, variants, strict=True):
        s = summary[summary["variant"] == variant]
        alphas = sorted(s["alpha_t"].unique())
        betas = sorted(s["beta_t"].unique())
        G = np.full((len(alphas), len(betas)), np.nan)
        out = np.empty((len(alphas), len(betas)), dtype=object)
        for _, r in s.iterrows():
            i, j = alphas.index(r["alpha_t"]), betas.index(r["beta_t"])
            G[i, j], out[i, j] = r["gamma"], r["outcome"]
        ax = row[0]
        im = ax.imshow(np.log10(G), origin="lower", cmap="viridis", aspect="auto",
                       interpolation="nearest")
        for i, j in itertools.product(range(len(alphas)), range(len(betas))):
            ax.text(j, i, f"{G[i, j]:.2f}\n{out[i, j]}", ha="center", va="center",
                    fontsize=7, color=colors.get(out[i, j], "k"),
                    bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1})
        ax.set_xticks(range(len(betas)), [f"{b:g}" for b in betas])
        ax.set_yticks(range(len(alphas)), [f"{a:g}" for a in alphas])
        ax.set_xlabel(r"$\beta_t$")
        ax.set_ylabel(r"$\alpha_t$")
        ax.set_title(f"{variant}: $\\gamma$ (colour, log) and the learner's outcome")
        fig.colorbar(im, ax=ax, label=r"log$_{10}\gamma$")
        ax = row[1]
        for outcome, c in colors.items():
            k = s["outcome"] == outcome
            ax.scatter(s.loc[k, "gamma"], np.minimum(s.loc[k, "rebound_max"], 1e3), c=c,
                       label=outcome, s=30)
        ax.axvline(1.0, color="k", lw=1)
        ax.axhline(GROWING, color="0.5", ls="--", lw=1)
        if s["gamma"].max() > 2:
            ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\gamma$ (eq 19)")
        ax.set_ylabel(r"worst hole: $e_p$(last) / min $e_p$")
        ax.legend(fontsize=8)
        rho = threshold_scores(s)[0]["spearman"]
        ax.set_title(f"rebound vs $\\gamma$ (Spearman {rho:.2f})")
        ax.grid(True, which="both", alpha=0.3)
        ax = row[2]
        k = s["outcome"] != "converging"
        ax.scatter(s.loc[k, "omega_peak"], s.loc[k, "omega_error_median"], c="tab:orange",
                   label="growing / diverged")
        ax.scatter(s.loc[~k, "omega_peak"], s.loc[~k, "omega_error_median"], c="tab:green",
                   label="converging")
        lim = [1, 60]
        ax.plot(lim, lim, "k:", lw=1)
        ax.set_xlim(lim)
        ax.set_ylim(lim)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\omega$ of the ratio's peak [rad/s]")
        ax.set_ylabel("dominant frequency of the error, last epoch [rad/s]")
        ax.set_title("predicted vs observed frequency")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax = row[3]
        for outcome, c in colors.items():
            k = s["outcome"] == outcome
            ax.scatter(s.loc[k, "ratio_movement"], s.loc[k, "decay_early_median"], c=c,
                       label=outcome, s=30)
        lo = float(min(s["ratio_movement"].min(), s["decay_early_median"].min())) - 0.05
        ax.plot([lo, 1.0], [lo, 1.0], "k:", lw=1)
        ax.set_xlabel("|ratio| of eq 18 at 2$\\pi$/T (the movement's fundamental)")
        ax.set_ylabel(f"observed e_p decay per epoch, epochs 1-{EARLY} (median hole)")
        ax.set_title("predicted vs observed early convergence")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def print_table(summary: pd.DataFrame) -> None:
    cols = ["variant", "alpha_t", "beta_t", "gamma", "omega_peak", "outcome",
            "holes_converging", "e_p_first", "e_p_min", "epoch_min", "e_p_last",
            "rebound_max", "omega_error_median", "ratio_movement", "decay_early_median"]
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(summary[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    for r in threshold_scores(summary):
        print(f"{r['variant']}: gamma < 1 at {r['below_one']}/{r['points']} grid points, "
              f"converging at {r['converging']}/{r['points']}; 'gamma < 1 <=> converging' "
              f"right at {100 * r['hit']:.0f} %; the best threshold, gamma <= "
              f"{r['best_threshold']:.3f}, right at {100 * r['best_hit']:.0f} %; "
              f"Spearman(gamma, rebound) = {r['spearman']:.2f}; converging gamma "
              f"{r['gamma_converging'][0]:.3f}-{r['gamma_converging'][1]:.3f}, not converging "
              f"{r['gamma_other'][0]:.3f}-{r['gamma_other'][1]:.3f}")


# ---------------------------------------------------------------------------
# README.md: every number below is computed from the CSVs and identification.json
# ---------------------------------------------------------------------------

#: Where ``cmpx stability hydra.run.dir=<out>/cmpx_stability`` writes its models.
IDENTIFICATION = Path("cmpx_stability") / "identification.json"
#: The grid's CSVs, in the order they are read.
CSVS = ("grid.csv", "grid_holes.csv", "grid_epochs.csv")
#: Short names of the Q of ``identification.json`` in the text.
Q_NAMES = {"paper_eq20": "eq 20", "ours_capped": "our capped Q",
           "ours_uncapped": "our uncapped Q", "ours_paper_settings": "our Q at d = 1"}
VARIANT_LABELS = {"capped": "capped (the defaults)", "uncapped": "uncapped (eq 14 as printed)"}
SHORT = {"converging": "conv", "growing": "grow", "diverged": "div"}
#: The sweep of gains evaluated on the identified models alone (no learning).
SWEEP_ALPHAS = np.logspace(-1, 2, 13)
SWEEP_BETAS = np.r_[0.0, np.logspace(-1, np.log10(50.0), 10)]
#: Where the mechanism is compared with a mass, P ~ 1 / (m s^2) [rad/s].
MASS_BAND = (10.0, 150.0)
_SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


class InputError(ValueError):
    """A file the README is made from is missing or malformed."""


def _num(v: float) -> str:
    """4 significant digits, never in exponent notation."""
    return f"{v:.0f}" if abs(v) >= 1e4 else f"{v:.4g}"


def _poly(c) -> str:
    n, terms = len(c) - 1, []
    for k, v in enumerate(c):
        p = n - k
        if v == 0 and n > 0:
            continue
        var = "" if p == 0 else ("s" if p == 1 else "s" + str(p).translate(_SUPERSCRIPT))
        mag = _num(abs(v))
        body = var if (mag == "1" and var) else f"{mag}{' ' if var else ''}{var}"
        terms.append(("- " if v < 0 else "+ ") + body)
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def _tf(tf) -> str:
    """``num / (den)``, the numerator in parentheses when it has several terms."""
    num = _poly(tf.num)
    return f"{num if len(tf.num) == 1 else f'({num})'} / ({_poly(tf.den)})"


def _gains(a: float, b: float) -> str:
    return f"({a:g}, {b:g})"


def _cell(gamma: float) -> str:
    return f"{gamma:.2f}" if gamma < 100 else f"{gamma:.0f}"


def _range(lo: float, hi: float, fmt: str = ".3g") -> str:
    a, b = format(lo, fmt), format(hi, fmt)
    return a if a == b else f"{a}–{b}"


def _count(k: int, n: int) -> str:
    return "none" if k == 0 else ("all" if k == n else f"{k}")


def read_csvs(out: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """grid.csv, grid_holes.csv and grid_epochs.csv of ``out``.

    Raises
    ------
    InputError
        Naming the file that is missing or not a table of the grid.
    """
    frames = []
    for name, needed in zip(CSVS, (["variant", "alpha_t", "beta_t", "gamma", "outcome"],
                                   ["variant", "alpha_t", "beta_t", "hole", "outcome"],
                                   ["variant", "epoch", "hole", "e_p"]), strict=True):
        path = out / name
        try:
            frame = pd.read_csv(path)
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise InputError(f"{path}: {type(exc).__name__}") from exc
        missing = [c for c in needed if c not in frame.columns]
        if missing or frame.empty:
            raise InputError(f"{path}: not a table of stability_grid.py (missing column "
                             f"{missing[0] if missing else 'rows'})")
        frames.append(frame)
    return frames[0], frames[1], frames[2]


def read_identification(path: Path):
    """The models ``cmpx stability`` identified, or None when ``path`` is absent.

    Returns
    -------
    dict or None
        The parsed JSON with the transfer functions as
        :class:`cmpx.stability.TransferFunction`: ``T``, ``P``, ``C`` and
        ``Q`` (name -> TransferFunction).

    Raises
    ------
    InputError
        When the file exists but is not an identification (a key or a
        transfer function missing or malformed).
    """
    import json

    from cmpx.stability import TransferFunction

    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
        d["T"] = TransferFunction.from_dict(d["plant"]["closed_loop"])
        d["P"] = TransferFunction.from_dict(d["plant"]["plant"])
        d["C"] = TransferFunction.from_dict(d["plant"]["controller"])
        d["Q"] = {k: TransferFunction.from_dict(q) for k, q in d["q"].items()}
        # the two Q the text compares
        missing = [k for k in ("paper_eq20", "ours_capped")
                   if k not in d["Q"] or "gamma" not in d["gamma"].get(k, {})]
        if missing:
            raise KeyError(missing[0])
        d["band"] = tuple(float(v) for v in d["band"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not an identification of `cmpx stability` "
                         f"({type(exc).__name__}: {exc})") from exc
    return d


def _method(ident, conf) -> str:
    axis = conf.stability.axis
    if ident is None:
        c = "K_p + K_d s"
    else:
        kd, kp = ident["C"].num
        c = f"K_p + K_d s = {_num(kp)} + {_num(kd)} s"
    return (f"The method is in the docstring of the package `cmpx/stability/`. In short: the\n"
            f"1-DOF loop is the tip's {axis} axis; **C** = {c} (the compliant gains, K_d the\n"
            f"{axis}{axis} entry of the critically damped task-space damping at the start pose);\n"
            "**K** = α_t + β_t s in N/m (the Jacobian of eq 15 drops out in task space: each\n"
            "joint's regression is the same linear operator, and J̄ᵀJᵀ = I); **Q** = ε → τ_f of\n"
            "the online regression over one movement; **P** = mechanism, force → tip position.\n")


def _identification(ident, conf) -> str:
    from cmpx.stability import band_grid

    st = conf.stability
    pl = ident["plant"]
    cl = pl["closed_loop"]
    P, T = ident["P"], ident["T"]
    poles = ", ".join(f"{complex(p).real:.3g}" if complex(p).imag == 0 else f"{complex(p):.3g}"
                      for p in pl["plant_poles"])
    w = np.logspace(*np.log10(MASS_BAND), 200)
    mass = 1.0 / (np.abs(P.freqresp(w)) * w ** 2)
    g = ident["gamma"]
    welch = {k: abs(g[k]["gamma"] - g[k]["gamma_measured_T"]) for k in ("paper_eq20", "ours_capped")
             if "gamma_measured_T" in g[k]}
    lines = [
        "## The identified models (`cmpx_stability/identification.json`)",
        "",
        "**P, from the simulated robot.** The compliant controller holds the start pose and",
        f"a feed-forward force along {st.axis} (τ_f = Jᵀ F, which is how the TP's torque acts) "
        "excites it:",
        f"a {st.chirp_f0:g}–{st.chirp_f1:g} Hz, {st.amplitude:g} N log chirp plus a random force "
        f"(up to {st.bandwidth:g} rad/s) for estimation, and",
        "another random force held out for validation (the `stability` section of the config).",
        "What this measures is T = Y/U′ = P/(1 + PC). A third-order model fitted by output-error",
        "least squares:",
        "",
        f"    T = {_tf(T)}     fit {cl['fit_estimation']:.1f} % (estimation), "
        f"{cl['fit_validation']:.1f} % (held out)",
        f"    P = T/(1 − CT) = {_tf(P)},  poles {poles}",
        "",
        f"(Λ_{st.axis}{st.axis} = {pl['task_inertia']:.3g} kg; between {MASS_BAND[0]:g} and "
        f"{MASS_BAND[1]:g} rad/s P ≈ 1/(m s²) with m = "
        f"{_range(mass.min(), mass.max(), '.2f')} kg.)",
        "How much of the misfit is joint friction shows when the identification is repeated",
        "without it: `cmpx stability robot.frictionloss=0 hydra.run.dir=<dir>`. The ratio of "
        "eq 18 equals",
        "1/(1 + TKQ), so it depends on P and C only through T.",
    ]
    if welch:
        lines += [
            "A check that needs no model: γ computed with T's measured frequency response "
            "(Welch;",
            "`gamma_measured_T` in the JSON) differs from the model's by "
            + " and ".join(f"{d:.2g} for {Q_NAMES.get(k, k)}" for k, d in welch.items())
            + " (dots in",
            "`cmpx_stability/fig1.png`; the fit is in `cmpx_stability/plant.png`).",
        ]
    lines += [
        "",
        "**Q, from our regression, identified as the paper did**: the update (eqs 13–14, from",
        "w = 0, P = 1) is driven over one movement by known random errors, and a third-order",
        "transfer function ε → τ_f is fitted (half the realisations fitted, half held out):",
        "",
        "| Q | fit est. / held out | DC gain | transfer function |",
        "| --- | --- | --- | --- |",
    ]
    for k, q in ident["q"].items():
        fit = (f"{q['fit_estimation']:.1f} / {q['fit_validation']:.1f} %"
               if "fit_validation" in q else f"{q['fit_estimation']:.1f} % (paper)")
        lines.append(f"| {q['label']} | {fit} | {ident['Q'][k].dc_gain:.3g} | "
                     f"{_tf(ident['Q'][k])} |")
    Qp, Qc = ident["Q"]["paper_eq20"], ident["Q"]["ours_capped"]
    lines += [
        "",
        f"With the cap, our regression's high-frequency gain (the leading numerator coefficient) "
        f"is {Qc.num[0]:.3g}/s",
        f"against {Qp.num[0]:.4g}/s for eq 20, and its DC gain {Qc.dc_gain:.2g} against "
        f"{Qp.dc_gain:.2g} (`cmpx_stability/q_bode.png`).",
    ]
    qs = ident["q"]
    if "ours_uncapped" in qs:
        lines.append("Without the cap, covariance windup makes the regression strongly "
                     "time-varying, and the LTI model")
        lines.append(f"fits {qs['ours_uncapped']['fit_validation']:.0f} % of the held-out "
                     "response.")
    if "ours_paper_settings" in qs:
        lines.append(f"With the paper's printed d = 1 on our phase-spaced centres, the held-out "
                     f"fit is {qs['ours_paper_settings']['fit_validation']:.0f} %.")
    ours = [q["fit_estimation"] for k, q in qs.items() if k != "paper_eq20"]
    if ours and max(ours) < qs["paper_eq20"]["fit_estimation"]:
        lines.append(f"None of our variants reaches the paper's "
                     f"{qs['paper_eq20']['fit_estimation']:.1f} %, so that fit was not "
                     "obtained with kernels defined as ours are.")
    lines += ["", _gamma_at_paper_gains(ident, band_grid)]
    return "\n".join(lines) + "\n"


def _gamma_at_paper_gains(ident, band_grid) -> str:
    from cmpx.stability import gamma, learning_gain

    band, a, b = ident["band"], ident["alpha_t"], ident["beta_t"]
    g = ident["gamma"]
    lines = [f"## γ at the paper's gains (α_t = {a:g}, β_t = {b:g}, band Ω = "
             f"{band[0]:g}–{band[1]:g} rad/s)", "",
             "| Q | γ | at ω |", "| --- | --- | --- |"]
    for k, m in g.items():
        lines.append(f"| {ident['q'][k]['label']} | {m['gamma']:.4g} | "
                     f"{m['omega_peak']:.3g} rad/s |")
    lines.append("")
    fails = [k for k in ("paper_eq20", "ours_capped") if g[k]["gamma"] >= 1]
    if len(fails) == 2:
        lines.append("**In our model, the paper's parameters do not meet the criterion (19)**, "
                     "whether Q is the paper's eq 20 or our own (capped) regression.")
    else:
        lines.append("The criterion (19) at the paper's parameters: γ "
                     + "; ".join(f"{'≥' if g[k]['gamma'] >= 1 else '<'} 1 with "
                                 f"{Q_NAMES[k]}" for k in ("paper_eq20", "ours_capped")) + ".")
    # gamma over a wider sweep of gains, on the identified models alone.
    P, C, T = ident["P"], ident["C"], ident["T"]
    sweep, lag = {}, {}
    w = band_grid(band)
    for k in ("ours_capped", "paper_eq20"):
        Q = ident["Q"][k]
        ms = [(gamma(P, C, learning_gain(x, y), Q, band), x, y)
              for x in SWEEP_ALPHAS for y in SWEEP_BETAS]
        sweep[k] = ms
        phase = np.degrees(np.unwrap(np.angle(T.freqresp(w) * Q.freqresp(w))))
        lag[k] = w[phase < -90]
    n = len(SWEEP_ALPHAS) * len(SWEEP_BETAS)
    below = {k: sum(m.gamma < 1 for m, _, _ in ms) for k, ms in sweep.items()}
    low = {k: min(ms, key=lambda r: r[0].gamma) for k, ms in sweep.items()}
    smallest = all(r[1] == SWEEP_ALPHAS[0] and r[2] == SWEEP_BETAS[0] for r in low.values())
    sweep_text = (f"on a log grid of α_t ∈ [{SWEEP_ALPHAS[0]:g}, {SWEEP_ALPHAS[-1]:g}] and "
                  f"β_t ∈ {{0}} ∪ [{SWEEP_BETAS[1]:g}, {SWEEP_BETAS[-1]:g}] ({n} gains, "
                  "evaluated on the identified models)")
    if not any(below.values()):
        lines.append(f"No gains meet it either: {sweep_text}, γ > 1 everywhere, its smallest "
                     + " and ".join(f"{low[k][0].gamma:.4f} ({Q_NAMES.get(k, k)})"
                                    for k in low)
                     + (" at the smallest gains: γ only tends to 1 as α_t, β_t → 0."
                        if smallest else "."))
    else:
        lines.append(f"{sweep_text[0].upper()}{sweep_text[1:]}: γ < 1 at "
                     + " and ".join(f"{below[k]} of {n} ({Q_NAMES.get(k, k)})"
                                    for k in below) + ".")
    if all(len(v) for v in lag.values()):
        lines.append("The reason is that T·Q lags by more than 90° over "
                     + " and ".join(f"{_range(v.min(), v.max(), '.2g')} rad/s with "
                                    f"{Q_NAMES.get(k, k)}" for k, v in lag.items())
                     + " (the mid band included), and K = α_t + β_t s, whose lead is under 90°, "
                     "cannot supply enough.")
    peaks = [m.omega_peak for ms in sweep.values() for m, _, _ in ms]
    lines.append(f"Over the sweep the peak lies at {_range(min(peaks), max(peaks), '.2g')} rad/s, "
                 + ("inside the band, so it does not depend on the band's upper edge. "
                    if max(peaks) < band[1] else "reaching the band's edge. ")
                 + "Because Q is strictly proper, the ratio tends to 0 dB at high frequency.")
    return "\n".join(lines)


def _grid_tables(summary: pd.DataFrame) -> list[str]:
    lines = []
    for variant, s in summary.groupby("variant", sort=False):
        alphas, betas = sorted(s["alpha_t"].unique()), sorted(s["beta_t"].unique())
        cell = {(r.alpha_t, r.beta_t): f"{_cell(r.gamma)} {SHORT.get(r.outcome, r.outcome)}"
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
            f"{_gains(r.alpha_t, r.beta_t)} at γ = {r.gamma:.3g}" for r in high.itertuples()))
    if len(low):
        parts.append("failing at or below it: " + ", ".join(
            f"{_gains(r.alpha_t, r.beta_t)} {r.outcome} at γ = {r.gamma:.3g}"
            for r in low.itertuples()))
    return "; ".join(parts) if parts else "none"


def _results(summary: pd.DataFrame, epochs: int, conf, scores: list[dict]) -> list[str]:
    from scipy import stats

    from cmpx.stability import RegressionSettings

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
        ranges = [f"{name}: " + (f"γ = {_range(*g)}" if np.isfinite(g[0]) else "none")
                  for name, g in (("converging points", r["gamma_converging"]),
                                  ("the others", r["gamma_other"]))]
        rule = (f"γ ≤ {t:.4g} classifies {100 * r['best_hit']:.0f} % correctly (misses: "
                f"{_misses(s, t)})" if np.isfinite(t) else
                f"no γ of the grid is a useful threshold: calling every point failing is right "
                f"at {100 * r['best_hit']:.0f} %")
        text.append(f"{r['variant']}, {ranges[0]}, {ranges[1]}; {rule}.")
    thresholds = [r["best_threshold"] for r in scores if np.isfinite(r["best_threshold"])]
    if thresholds:
        text.append(f"Roughly, γ ≲ {_range(min(thresholds), max(thresholds), '.2g')} keeps "
                    f"converging for {epochs} epochs.")
    lc = conf.learner
    variant = "capped" if lc.max_covariance is not None else "uncapped"
    d = summary[(summary["variant"] == variant) & (summary["alpha_t"] == lc.alpha_t)
                & (summary["beta_t"] == lc.beta_t)]
    if len(d):
        r = d.iloc[0]
        text.append(f"The project's defaults ({lc.alpha_t:g}, {lc.beta_t:g}, {variant}), at "
                    f"γ = {r['gamma']:.3g}, are {r['outcome']}: the worst hole's e_p at epoch "
                    f"{epochs} is {100 * (r['rebound_max'] - 1):.0f} % above its minimum.")
    out.append(" ".join(text))
    T = RegressionSettings.from_conf(conf).duration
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
            text.append(f"For example, for β_t = {top['beta_t'].iloc[0]:g} (capped) the peak is at "
                        f"{_range(top['omega_peak'].min(), top['omega_peak'].max())} rad/s and the "
                        "observed error at " + _range(top["omega_error_median"].min(),
                                                      top["omega_error_median"].max())
                        + " rad/s.")
        if len(d):
            w = float(d.iloc[0]["omega_peak"])
            text.append(f"At the defaults the peak is at {w:.3g} rad/s ≈ {w / (2 * np.pi):.2g} Hz; "
                        "the same gains learned past convergence are in "
                        "`results/long_run/long_run.csv`, whose `osc_hz` column is the frequency "
                        "of the 1–10 Hz tracking error `osc_mm` in each epoch.")
        out.append(" ".join(text))
    c = summary[summary["variant"] == "capped"]
    if len(c) > 1:
        obs, pred = c["decay_early_median"], c["ratio_movement"]
        diff = np.abs(obs - pred)
        rho = stats.spearmanr(pred, obs).statistic if pred.nunique() > 1 else np.nan
        picks = [c.iloc[0]] + ([d.iloc[0]] if len(d) and variant == "capped" else []) + [c.iloc[-1]]
        examples = ", ".join(f"{p['decay_early_median']:.3g} against {p['ratio_movement']:.3g} "
                             f"at {_gains(p['alpha_t'], p['beta_t'])}" for p in picks)
        out.append(
            f"- **The early rate{' is predicted' if diff.median() < 0.05 else ''}.** With the "
            f"cap, the observed decay of e_p per epoch over epochs 1–{EARLY} "
            "(`decay_early_median`) against |E_i/E_{i−1}| of eq 18 at the movement's "
            f"fundamental 2π/{T:g} s (`ratio_movement`; `grid.png`, fourth column): Spearman "
            f"{rho:.2f}, median |difference| {diff.median():.2g} (largest {diff.max():.2g}) over "
            f"the {len(c)} points. For example, {examples}.")
    if {"capped", "uncapped"} <= set(summary["variant"]):
        keys = ["alpha_t", "beta_t"]
        m = summary[summary["variant"] == "capped"].merge(
            summary[summary["variant"] == "uncapped"], on=keys, suffixes=("_c", "_u"))
        higher = int((m["gamma_u"] > m["gamma_c"]).sum())
        worse = int(((m["outcome_u"] == "diverged") & (m["outcome_c"] == "converging")).sum())
        lead = ("The cap matters as the criterion says it should: "
                if higher == len(m) and worse else "The cap: ")
        out.append(f"- {lead}uncapped γ exceeds capped γ at {_count(higher, len(m))} of the "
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
        lines.append(f"`warning()` fires at γ ≥ 1: at {_count(warned, len(c))} of the {len(c)} "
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
        _method(ident, conf),
    ]
    if ident is None:
        parts.append(f"`{IDENTIFICATION}` is missing: run `{run_stability}`, then "
                     f"`python experiments/stability_grid.py --from-csv --out {out}` to add the "
                     "identified models and γ at the paper's gains.\n")
    else:
        parts.append(_identification(ident, conf))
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[5, 10, 20, 40, 80])
    ap.add_argument("--betas", type=float, nargs="+", default=[0, 2, 5, 10, 20, 40])
    ap.add_argument("--holes", type=int, nargs="+", default=[0, 6, 12])
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--overrides", nargs="*", default=[])
    ap.add_argument("--out", type=Path, default=Path("results/stability"))
    ap.add_argument("--from-csv", "--plot-only", dest="from_csv", action="store_true",
                    help="no simulation: redraw grid.png and rewrite README.md from the CSVs "
                         "in --out")
    args = ap.parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    command = " ".join(["python experiments/stability_grid.py",
                        *(a for a in given if a not in ("--from-csv", "--plot-only"))])
    try:
        defaults = compose_conf(["nthread=1", *args.overrides])
        ident = read_identification(args.out / IDENTIFICATION)
        if args.from_csv:
            summary, holes, curves = read_csvs(args.out)
        else:
            confs = {v: compose_conf(["nthread=1", *VARIANTS[v], *args.overrides])
                     for v in args.variants}
    except (OverrideError, InputError) as exc:
        print(f"stability_grid.py: error: {exc}", file=sys.stderr)
        return 2
    if not args.from_csv:
        start = time.perf_counter()
        grid = [(float(a), float(b)) for a in args.alphas for b in args.betas]
        margins = margins_for(confs, grid)
        parts, all_curves = [], []
        for variant in confs:
            frames, freq = simulate(["nthread=1", *VARIANTS[variant], *args.overrides], grid,
                                    args.holes, args.epochs, variant)
            all_curves.append(frames)
            parts.append(summarize(frames, freq, margins))
        curves = pd.concat(all_curves, ignore_index=True)
        summary = pd.concat([p[0] for p in parts], ignore_index=True)
        holes = pd.concat([p[1] for p in parts], ignore_index=True)
        args.out.mkdir(parents=True, exist_ok=True)
        for frame, name in ((curves, "grid_epochs.csv"), (holes, "grid_holes.csv"),
                            (summary, "grid.csv")):
            with atomic_open(args.out / name, newline="") as f:
                frame.to_csv(f, index=False, float_format="%.6g")
        print(f"wall time {time.perf_counter() - start:.0f} s")
        # The README is made from the CSVs as written (%.6g), as --from-csv makes it.
        summary, holes, curves = read_csvs(args.out)
    plot(summary, args.out / "grid.png")
    print_table(summary)
    atomic_write(args.out / "README.md",
                 readme(summary, holes, curves, ident, defaults, args.out, command))
    print(f"wrote {args.out / 'README.md'}, {args.out / 'grid.png'}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
