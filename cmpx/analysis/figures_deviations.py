"""The figure of ``results/deviations/``: mean e_p per epoch under each deviation."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.output.atomic import atomic_open  # noqa: E402


def plot_deviations(curves: pd.DataFrame, summary: pd.DataFrame, path: Path) -> None:
    """``deviations.png``: mean e_p per epoch and variant (band: min-max over the holes), e_c.

    Parameters
    ----------
    curves : DataFrame
        ``curves.csv`` (:data:`cmpx.analysis.deviations.CURVE_COLUMNS`).
    summary : DataFrame
        ``deviations.csv``, one row per variant.
    path : Path
        The PNG written (whole or not at all).
    """
    e_c = float(summary["e_c"].iloc[0])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for k, r in enumerate(summary.to_dict("records")):
        g = curves[curves["variant"] == r["variant"]]
        stats = g.groupby("epoch")["e_p"].agg(["mean", "min", "max"])
        ax.plot(stats.index, stats["mean"], "-o", ms=3, color=f"C{k}",
                label=f"{r['variant']}: {r['description']}")
        ax.fill_between(stats.index, stats["min"], stats["max"], color=f"C{k}", alpha=0.12)
    ax.axhline(e_c, color="k", ls="--", lw=1, label=f"e_c = {e_c:g}")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("mean e_p over the holes (band: min-max)")
    ax.set_title(f"Protocol (a), {summary['holes'].iloc[0]} holes from an empty database: "
                 "deviations from the paper's parameters", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
