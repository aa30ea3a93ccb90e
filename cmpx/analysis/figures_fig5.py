"""The paper's Fig. 5 (``fig5.png``) drawn from its epochs table.

The mean and standard error of the required epochs per protocol, one bar per
generalizer, and the paper's values as read from its text.
``experiments/fig5.py`` draws it from the command line.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.summaries import PAPER_APPROX, group_label  # noqa: E402
from cmpx.output.atomic import atomic_open  # noqa: E402

#: Columns fig5 needs in every input.
REQUIRED = ("protocol", "seed", "hole", "epochs", "converged", "initial")
#: Bar colours per protocol (loo bars get successive shades).
COLORS = {
    "learn": ["#8c8c8c"],
    "loo": ["#2f6db5", "#7fa9dc", "#b9d0ee"],
    "expand": ["#3c9a5f", "#86c79c", "#c3e4cd"],
}
OTHER_COLOR = "#c9a227"
PAPER_COLOR = "#c0392b"


def _tick_label(row: pd.Series) -> str:
    label = group_label(row["protocol"], row["generalizer"])
    # two lines each: "(b) leave-one-out," / "GPR"
    for long, short in (("without a database", "without\na database"),
                        ("gradually building the database", "gradually building\nthe database"),
                        ("leave-one-out, ", "leave-one-out,\n")):
        label = label.replace(long, short)
    se = "" if math.isnan(row["se_epochs"]) else f" ± {row['se_epochs']:.2f}"
    status = ("all converged" if row["not_converged"] == 0
              else f"{row['not_converged']} not converged (at max epochs)")
    n = f"n = {row['n']}" + (f" ({row['seeds']} seeds)" if row["seeds"] > 1 else "")
    return f"{label}\n\n{row['mean_epochs']:.2f}{se} epochs\n{n}\n{status}"


def plot_fig5(table: pd.DataFrame, path: Path) -> None:
    """``fig5.png``: a bar per row of ``table`` with its error bar, the paper's value beside it.

    Parameters
    ----------
    table : DataFrame
        :func:`cmpx.analysis.summaries.epochs_table`.
    path : Path
        The PNG written (whole or not at all).
    """
    n_bars = len(table)
    fig, ax = plt.subplots(figsize=(max(6.5, 2.1 * n_bars + 1.5), 5.6))
    xs = list(range(n_bars))
    shade = {p: 0 for p in COLORS}
    colors = []
    for protocol in table["protocol"]:
        if protocol in COLORS:
            palette = COLORS[protocol]
            colors.append(palette[min(shade[protocol], len(palette) - 1)])
            shade[protocol] += 1
        else:
            colors.append(OTHER_COLOR)
    se = table["se_epochs"].fillna(0.0)
    ax.bar(xs, table["mean_epochs"], width=0.6, color=colors, edgecolor="black", linewidth=0.8,
           label="this reproduction: mean ± SE", zorder=2)
    ax.errorbar(xs, table["mean_epochs"], yerr=se, fmt="none", ecolor="black", elinewidth=1.4,
                capsize=7, capthick=1.4, zorder=3)

    # the paper's values, as read from its text: a marker (with its range for (c))
    first = True
    for x, protocol in zip(xs, table["protocol"], strict=True):
        if protocol not in PAPER_APPROX:
            continue
        low, high = PAPER_APPROX[protocol]
        mid = 0.5 * (low + high)
        label = "paper (approx., from its text; (c): 2-3)" if first else None
        ax.errorbar([x + 0.2], [mid], yerr=[[mid - low], [high - mid]], fmt="D", ms=9,
                    mfc="white", mec=PAPER_COLOR, mew=2, ecolor=PAPER_COLOR, elinewidth=2,
                    capsize=5, capthick=2, label=label, zorder=4)
        first = False

    top = max(float((table["mean_epochs"] + se).max()), 5.0)
    ax.set_ylim(0, top * 1.22)
    ax.set_xlim(-0.6, n_bars - 0.4)
    ax.set_xticks(xs)
    ax.set_xticklabels([_tick_label(r) for _, r in table.iterrows()], fontsize=9.5)
    ax.set_ylabel("required epochs", fontsize=11)
    pooled = " × seeds" if (table["seeds"] > 1).any() else ""
    ax.set_title("Required epochs for TP learning (cf. the paper's Fig. 5)\n"
                 f"bars: mean, error bars: standard error over holes{pooled}", fontsize=11)
    ax.yaxis.grid(True, color="0.88", zorder=0)
    ax.set_axisbelow(True)
    ax.legend(loc="upper right", fontsize=9.5, framealpha=0.95)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=150)
    plt.close(fig)
