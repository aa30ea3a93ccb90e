"""The stability grid's figure, ``grid.png``.

Per variant of the regression: gamma and the learner's outcome per gain, the
rebound against gamma, the predicted against the observed frequency and early
convergence.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.grid import EARLY, GROWING, threshold_scores  # noqa: E402
from cmpx.output.atomic import atomic_open  # noqa: E402

#: The outcomes' colours.
COLORS = {"converging": "tab:green", "growing": "tab:orange", "diverged": "tab:red"}


def plot_grid(summary: pd.DataFrame, path: Path) -> None:
    """``grid.png``: one row of four panels per variant of the regression.

    Parameters
    ----------
    summary : DataFrame
        ``grid.csv`` (:func:`cmpx.analysis.grid.summarize`).
    path : Path
        The PNG written (whole or not at all).
    """
    variants = list(dict.fromkeys(summary["variant"]))
    fig, axes = plt.subplots(len(variants), 4, figsize=(20, 4.6 * len(variants)),
                             squeeze=False)
    for row, variant in zip(axes, variants, strict=True):
        s = summary[summary["variant"] == variant]
        _gamma_map(fig, row[0], s, variant)
        _rebound(row[1], s)
        _frequency(row[2], s)
        _early_rate(row[3], s)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def _gamma_map(fig, ax, s: pd.DataFrame, variant: str) -> None:
    """gamma over the grid (colour, log) with each point's outcome."""
    colors = COLORS
    alphas = sorted(s["alpha_t"].unique())
    betas = sorted(s["beta_t"].unique())
    G = np.full((len(alphas), len(betas)), np.nan)
    out = np.empty((len(alphas), len(betas)), dtype=object)
    for _, r in s.iterrows():
        i, j = alphas.index(r["alpha_t"]), betas.index(r["beta_t"])
        G[i, j], out[i, j] = r["gamma"], r["outcome"]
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


def _rebound(ax, s: pd.DataFrame) -> None:
    """The worst hole's rebound against gamma."""
    colors = COLORS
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


def _frequency(ax, s: pd.DataFrame) -> None:
    """The frequency of the ratio's peak against the error's dominant one."""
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


def _early_rate(ax, s: pd.DataFrame) -> None:
    """eq 18's ratio at the movement's fundamental against the early decay of e_p."""
    colors = COLORS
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
