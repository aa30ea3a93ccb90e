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
from cmpx.output.atomic import atomic_open  # noqa: E402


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
              f"right at {100 * r['hit']:.0f} %; the best threshold, gamma < "
              f"{r['best_threshold']:.3f}, right at {100 * r['best_hit']:.0f} %; "
              f"Spearman(gamma, rebound) = {r['spearman']:.2f}; converging gamma "
              f"{r['gamma_converging'][0]:.3f}-{r['gamma_converging'][1]:.3f}, not converging "
              f"{r['gamma_other'][0]:.3f}-{r['gamma_other'][1]:.3f}")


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
    if args.plot_only:
        summary = pd.read_csv(args.out / "grid.csv")
        plot(summary, args.out / "grid.png")
        print_table(summary)
        return 0
    try:
        confs = {v: compose_conf(["nthread=1", *VARIANTS[v], *args.overrides])
                 for v in args.variants}
    except OverrideError as exc:
        print(f"stability_grid.py: error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    grid = [(float(a), float(b)) for a in args.alphas for b in args.betas]
    margins = margins_for(confs, grid)
    parts, all_curves = [], []
    for variant in confs:
        curves, freq = simulate(["nthread=1", *VARIANTS[variant], *args.overrides], grid,
                                args.holes, args.epochs, variant)
        all_curves.append(curves)
        parts.append(summarize(curves, freq, margins))
    curves = pd.concat(all_curves, ignore_index=True)
    summary = pd.concat([p[0] for p in parts], ignore_index=True)
    holes = pd.concat([p[1] for p in parts], ignore_index=True)
    args.out.mkdir(parents=True, exist_ok=True)
    for frame, name in ((curves, "grid_epochs.csv"), (holes, "grid_holes.csv"),
                        (summary, "grid.csv")):
        with atomic_open(args.out / name, newline="") as f:
            frame.to_csv(f, index=False, float_format="%.6g")
    plot(summary, args.out / "grid.png")
    print_table(summary)
    print(f"wall time {time.perf_counter() - start:.0f} s; outputs in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
