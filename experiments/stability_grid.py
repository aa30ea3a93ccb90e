"""Does gamma < 1 (eq 19) predict which learning gains keep converging?

On a grid of (alpha_t, beta_t) the learner runs ``--epochs`` epochs at a few
holes without stopping (learning does not depend on e_c, which only decides
when to stop), every grid point and hole in ONE batch (eq 15's gains are
per-simulation arrays), from an empty database; for each variant of the
regression (``capped``: the defaults, P capped at 1; ``uncapped``: eq 14 as
printed) gamma of eq 19 is computed with P identified on the simulated robot
and Q identified from that variant of our regression (cmpx/stability.py).

Outcome of a hole, from its e_p curve (fixed before looking at the results):
``diverged`` -- a simulation failed or e_p at the last epoch >= e_p at the
first; ``growing`` -- e_p at the last epoch > 1.25 x its minimum (it fell, then
rose again: oscillation or creep); ``converging`` -- otherwise. A grid point's
outcome is the worst over its holes. Also recorded: the late growth factor
per epoch (exp of the least-squares slope of log e_p over the last 5 epochs;
a mode that grows by gamma per epoch and dominates the error gives ~gamma)
and the dominant frequency of the tracking error in the last epoch (to
compare with the frequency where the ratio of eq 18 peaks).

    python experiments/stability_grid.py                   # ~5 min on 2 cores
    python experiments/stability_grid.py --variants capped --holes 6 --epochs 10
    python experiments/stability_grid.py --plot-only       # redraw from the CSVs

Also compared: the early decay of e_p (the geometric-mean factor per epoch
over epochs 1-5) with |E_i/E_{i-1}| of eq 18 at the movement's fundamental
2 pi / T, where most of the first epochs' error lies.

Writes ``<out>/grid.csv`` (one row per variant and grid point),
``<out>/grid_holes.csv`` (one row per grid point and hole),
``<out>/grid_epochs.csv`` (variant, alpha_t, beta_t, hole, epoch, e_p,
saturated_steps, failed), ``<out>/grid.png``, and prints a table.
Deterministic.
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
from scipy import stats  # noqa: E402

from cmpx import stability as st  # noqa: E402
from cmpx.config import CmpxConf  # noqa: E402

VARIANTS = {"capped": ["learner.max_covariance=1.0"],
            "uncapped": ["learner.max_covariance=null"]}
GROWING = 1.25  # e_p(last) / min e_p above this: growing
TAIL = 5  # epochs of the late growth factor
EARLY = 5  # epochs of the early decay factor
ORDER = {"converging": 0, "growing": 1, "diverged": 2}


def compose_conf(overrides: list[str]) -> CmpxConf:
    from hydra import compose, initialize_config_module

    from cmpx.config import register, to_conf

    register()
    with initialize_config_module("cmpx.configs", version_base="1.3"):
        return to_conf(compose("learn", overrides=list(overrides)))


def classify(e_p: np.ndarray, failed: bool) -> str:
    if failed or not np.all(np.isfinite(e_p)) or e_p[-1] >= e_p[0]:
        return "diverged"
    return "growing" if e_p[-1] > GROWING * e_p.min() else "converging"


def growth_factor(e_p: np.ndarray, tail: int = TAIL) -> float:
    y = np.log(np.maximum(e_p[-tail:], 1e-12))
    return float(np.exp(np.polyfit(np.arange(len(y)), y, 1)[0])) if len(y) > 1 else np.nan


def dominant_frequency(e: np.ndarray, dt: float, band=(1.0, 60.0)) -> float:
    """Frequency [rad/s] of the largest spectral peak of the error e (K, 3) within band."""
    x = _detrend(e)
    spec = (np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)) ** 2).sum(axis=1)
    w = 2 * np.pi * np.fft.rfftfreq(len(x), dt)
    keep = (w >= band[0]) & (w <= band[1])
    return float(w[keep][np.argmax(spec[keep])])


def _detrend(e: np.ndarray) -> np.ndarray:
    t = np.arange(len(e))
    coef = np.polyfit(t, e, 1)
    return e - (np.outer(t, coef[0]) + coef[1])


def simulate(conf: CmpxConf, grid: list[tuple[float, float]], holes: list[int], epochs: int,
             variant: str) -> tuple[pd.DataFrame, dict]:
    """Learn every (grid point, hole) for ``epochs`` epochs in one batch."""
    from cmpx.execution import LearningGains, execute
    from cmpx.learner import Setup

    setup = Setup.from_conf(conf)
    cases = [(a, b, h) for (a, b) in grid for h in holes]
    B = len(cases)
    alpha = np.array([c[0] for c in cases], dtype=float)[:, None]
    beta = np.array([c[1] for c in cases], dtype=float)[:, None]
    hole_idx = [c[2] for c in cases]
    sim = setup.scene_batch(hole_idx)  # this seed's robot (joint friction)
    ref = setup.reference.take(hole_idx)
    tp = setup.torque_primitive(B)
    gains = LearningGains(alpha, beta)
    stride = max(1, int(round(0.005 / conf.robot.timestep)))  # 200 Hz error log
    failed = np.zeros(B, dtype=bool)
    rows, last_error = [], None
    for epoch in range(1, epochs + 1):
        t0 = time.perf_counter()
        if conf.learner.reset_covariance:
            tp.reset_covariance()
        ex = execute(sim, ref, setup.gains, tp, gains, stride,
                     noise=setup.sensor_noise(hole_idx, epoch), engine=setup.engine)
        failed |= ex.failed
        for b, (a, be, h) in enumerate(cases):
            rows.append({"variant": variant, "alpha_t": a, "beta_t": be, "hole": h,
                         "epoch": epoch, "e_p": float(ex.e_p[b]) if not failed[b] else np.nan,
                         "saturated_steps": int(ex.saturated_steps[b]),
                         "failed": bool(failed[b])})
        last_error = ex.log["e"]
        print(f"  {variant} epoch {epoch}/{epochs}: {time.perf_counter() - t0:.1f} s, "
              f"median e_p {np.nanmedian(ex.e_p):.2f}", file=sys.stderr, flush=True)
    freq = {cases[b]: dominant_frequency(last_error[b], stride * conf.robot.timestep)
            for b in range(B)}
    return pd.DataFrame(rows), freq


def decay_early(e_p: np.ndarray, epochs: int = EARLY) -> float:
    """Geometric-mean factor per epoch by which e_p falls over the first epochs."""
    n = min(epochs, len(e_p))
    return float((e_p[n - 1] / e_p[0]) ** (1.0 / (n - 1))) if n > 1 else np.nan


def summarize(curves: pd.DataFrame, freq: dict, margins: dict) -> tuple[pd.DataFrame,
                                                                       pd.DataFrame]:
    """(one row per grid point, one row per grid point and hole)."""
    rows, per_hole = [], []
    for (variant, a, b), g in curves.groupby(["variant", "alpha_t", "beta_t"], sort=False):
        outcomes, rebounds, growth, omegas, decays = [], [], [], [], []
        for h, gh in g.groupby("hole"):
            e = gh.sort_values("epoch")["e_p"].to_numpy()
            fail = bool(gh["failed"].any())
            outcomes.append(classify(e, fail))
            rebounds.append(np.inf if fail else float(e[-1] / np.nanmin(e)))
            growth.append(np.nan if fail else growth_factor(e))
            omegas.append(freq.get((a, b, h), np.nan) if freq else np.nan)
            decays.append(decay_early(e))
            per_hole.append({"variant": variant, "alpha_t": a, "beta_t": b, "hole": h,
                             "outcome": outcomes[-1], "rebound": rebounds[-1],
                             "growth_late": growth[-1], "decay_early": decays[-1],
                             "omega_error": omegas[-1]})
        m, ratio_low = margins[(variant, a, b)]
        worst = max(outcomes, key=ORDER.get)
        e_all = g.groupby("epoch")["e_p"].mean()
        rows.append({
            "variant": variant, "alpha_t": a, "beta_t": b, "gamma": m.gamma,
            "omega_peak": m.omega_peak, "epoch_loop_stable": m.epoch_loop_stable,
            "predicted": "converging" if m.converges else "not guaranteed",
            "outcome": worst, "holes_converging": outcomes.count("converging"),
            "holes": len(outcomes),
            "e_p_first": float(e_all.iloc[0]), "e_p_min": float(e_all.min()),
            "epoch_min": int(e_all.idxmin()), "e_p_last": float(e_all.iloc[-1]),
            "rebound_max": float(np.max(rebounds)),
            "growth_late_median": float(np.nanmedian(growth)) if np.any(np.isfinite(growth))
            else np.nan,
            "omega_error_median": float(np.nanmedian(omegas)) if freq else np.nan,
            "ratio_movement": ratio_low,
            "decay_early_median": float(np.nanmedian(decays)),
            "saturated_steps": int(g["saturated_steps"].sum()),
            "failed_holes": int(g.groupby("hole")["failed"].any().sum()),
        })
    return pd.DataFrame(rows), pd.DataFrame(per_hole)


def margins_for(conf_by_variant: dict[str, CmpxConf], grid) -> dict:
    """(variant, alpha_t, beta_t) -> (Margin, |ratio| at the movement's fundamental
    2 pi / duration, the slowest content of one epoch's error)."""
    out = {}
    for variant, conf in conf_by_variant.items():
        P, C, _ = st.plant_for(conf)
        settings = st.RegressionSettings.from_conf(conf)
        Q, _ = st.regression_for(settings, conf.stability.bandwidth)
        band = (conf.stability.band_low, conf.stability.band_high)
        w_low = np.array([2 * np.pi / settings.duration])
        for a, b in grid:
            K = st.learning_gain(a, b)
            out[(variant, a, b)] = (st.gamma(P, C, K, Q, band),
                                    float(np.abs(st.convergence_ratio(w_low, P, C, K, Q))[0]))
    return out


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
        rho = stats.spearmanr(s["gamma"], s["rebound_max"].replace(np.inf, 1e6)).statistic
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_table(summary: pd.DataFrame) -> None:
    cols = ["variant", "alpha_t", "beta_t", "gamma", "omega_peak", "outcome",
            "holes_converging", "e_p_first", "e_p_min", "epoch_min", "e_p_last",
            "rebound_max", "omega_error_median", "ratio_movement", "decay_early_median"]
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(summary[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    for variant, s in summary.groupby("variant", sort=False):
        hit = ((s["gamma"] < 1) == (s["outcome"] == "converging")).mean()
        rho = stats.spearmanr(s["gamma"], s["rebound_max"].replace(np.inf, 1e6)).statistic
        conv = s["outcome"] == "converging"
        best = max(((float(np.mean((s["gamma"] < g) == conv)), g)
                    for g in np.unique(s["gamma"]) + 1e-9), key=lambda x: x[0])
        print(f"{variant}: gamma < 1 at {int((s['gamma'] < 1).sum())}/{len(s)} grid points, "
              f"converging at {int(conv.sum())}/{len(s)}; 'gamma < 1 <=> converging' right "
              f"at {100 * hit:.0f} %; the best threshold, gamma < {best[1]:.3f}, right at "
              f"{100 * best[0]:.0f} %; Spearman(gamma, rebound) = {rho:.2f}; "
              f"converging gamma {s.loc[conv, 'gamma'].min():.3f}-"
              f"{s.loc[conv, 'gamma'].max():.3f}, not converging "
              f"{s.loc[~conv, 'gamma'].min():.3f}-{s.loc[~conv, 'gamma'].max():.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[5, 10, 20, 40, 80])
    ap.add_argument("--betas", type=float, nargs="+", default=[0, 2, 5, 10, 20, 40])
    ap.add_argument("--holes", type=int, nargs="+", default=[0, 6, 12])
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--overrides", nargs="*", default=[])
    ap.add_argument("--out", type=Path, default=Path("results/stability"))
    ap.add_argument("--plot-only", action="store_true", help="redraw from <out>/grid.csv")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        summary = pd.read_csv(args.out / "grid.csv")
        plot(summary, args.out / "grid.png")
        print_table(summary)
        return 0
    start = time.perf_counter()
    grid = [(float(a), float(b)) for a in args.alphas for b in args.betas]
    confs = {v: compose_conf(["nthread=1", *VARIANTS[v], *args.overrides])
             for v in args.variants}
    margins = margins_for(confs, grid)
    curves, freqs = [], {}
    for variant, conf in confs.items():
        c, f = simulate(conf, grid, args.holes, args.epochs, variant)
        curves.append(c)
        freqs.update({(variant, *k): v for k, v in f.items()})
    curves = pd.concat(curves, ignore_index=True)
    parts = [summarize(curves[curves["variant"] == v],
                       {k[1:]: x for k, x in freqs.items() if k[0] == v}, margins)
             for v in confs]
    summary = pd.concat([p[0] for p in parts], ignore_index=True)
    holes = pd.concat([p[1] for p in parts], ignore_index=True)
    curves.to_csv(args.out / "grid_epochs.csv", index=False, float_format="%.6g")
    holes.to_csv(args.out / "grid_holes.csv", index=False, float_format="%.6g")
    summary.to_csv(args.out / "grid.csv", index=False, float_format="%.6g")
    plot(summary, args.out / "grid.png")
    print_table(summary)
    print(f"wall time {time.perf_counter() - start:.0f} s; outputs in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
