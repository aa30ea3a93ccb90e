"""The long-run figures, ``results/long_run/long_run*.png``.

e_p per hole and epoch past convergence, above the oscillation of the tracking
error.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.output.atomic import atomic_open  # noqa: E402


def plot_long_run(df: pd.DataFrame, path: Path, title: str,
                  insertion_depth_mm: float = 35.0) -> None:
    """Top: e_p per hole (log y), e_c, the convergence epochs (stars), the
    executions whose peg did not go in (crosses). Bottom: the 1-10 Hz
    oscillation of the tracking error.

    Parameters
    ----------
    df : DataFrame
        :func:`cmpx.analysis.long_run.collect`'s curves.
    path : Path
        The PNG written (whole or not at all).
    title : str
    insertion_depth_mm : float
        ``task.insertion_depth`` [mm]: a final depth below half of it is a miss.
    """
    e_c = float(df["e_c"].iloc[0])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                  gridspec_kw={"height_ratios": [2.2, 1]})
    for k, (hole, g) in enumerate(df.groupby("hole", sort=True)):
        color = f"C{k}"
        ax.plot(g["epoch"], g["e_p"], "-o", ms=3, color=color, label=f"hole {hole}")
        ax2.plot(g["epoch"], g["osc_mm"], "-", color=color)
        c = int(g["converged_at"].iloc[0])
        if c:
            y = float(g.loc[g["epoch"] == c, "e_p"].iloc[0])
            ax.plot([c], [y], marker="*", ms=14, color=color, mec="k", zorder=5)
            for a in (ax, ax2):
                a.axvline(c, color=color, lw=0.8, ls=":")
        miss = g[g["final_depth_mm"] < 0.5 * insertion_depth_mm]
        ax.plot(miss["epoch"], miss["e_p"], "x", ms=9, mew=2, color=color, zorder=6)
    ax.axhline(e_c, color="k", ls="--", lw=1, label=f"e_c = {e_c:g}")
    ax.set_yscale("log")
    ax.set_ylabel("e_p (eq 21) [m, summed over steps]")
    ax.set_title(title, fontsize=9)
    ax.plot([], [], "k*", ms=10, ls="none", label="first e_p <= e_c")
    ax.plot([], [], "kx", ms=8, mew=2, ls="none", label="peg not inserted")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax2.set_xlabel("epoch")
    ax2.set_yscale("log")
    ax2.set_ylabel("1-10 Hz error RMS [mm]")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def plot_setting(df: pd.DataFrame, conf, png: Path, label: str, extra_epochs: int) -> None:
    """:func:`plot_long_run` with the setting's title (its gains, cap and kernel width)."""
    lc = conf.learner
    plot_long_run(df, png, f"long run ({label}), {extra_epochs} epochs past convergence\n"
         f"alpha_t={lc.alpha_t:g}, beta_t={lc.beta_t:g}, max_covariance={lc.max_covariance}, "
         f"kernel_width={lc.kernel_width}",
         1e3 * conf.task.insertion_depth)
