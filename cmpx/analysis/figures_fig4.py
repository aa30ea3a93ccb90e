"""The paper's Fig. 4 (``fig4.png``) drawn from runs' ``summary.csv`` rows.

The hole positions, each a circle marked with its required epochs, for (a)
learn, (b) leave-one-out and (c) expand, whose panel also gives the learning
order.

With several seeds each circle holds the hole's mean epochs over the seeds;
the order drawn in (c) is that of the lowest seed. A hole with a row that did
not converge is drawn with a red dashed outline. ``experiments/fig4.py``
draws it from the command line.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from cmpx.analysis.summaries import (  # noqa: E402
    GENERALIZER_ORDER,
    generalizer_label,
    group_label,
)
from cmpx.output.atomic import atomic_open  # noqa: E402

#: Columns fig4 needs in every input.
REQUIRED = ("protocol", "seed", "hole", "x", "y", "order", "epochs", "converged", "initial")
PANELS = ("learn", "loo", "expand")
#: Circle radius in data units [m]; the holes sit on a 5 cm grid.
RADIUS = 0.0165
NOT_CONVERGED_COLOR = "#d62728"
CMAP = "YlOrRd"


def choose_generalizer(rows: pd.DataFrame, wanted: str) -> tuple[str | None, bool]:
    """(generalizer to draw, whether it is the one wanted)."""
    present = list(rows["generalizer"].unique())
    if not present:
        return None, True
    if wanted in present:
        return wanted, True
    ranked = sorted(present, key=lambda g: (GENERALIZER_ORDER.index(g)
                                            if g in GENERALIZER_ORDER else len(GENERALIZER_ORDER),
                                            g))
    return ranked[0], False


def per_hole(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per hole: x, y, mean epochs over seeds, any not converged, order."""
    first_seed = rows["seed"].min()
    order = rows[rows["seed"] == first_seed].groupby("hole")["order"].first()
    holes = rows.groupby("hole").agg(x=("x", "first"), y=("y", "first"),
                                     epochs=("epochs", "mean"),
                                     all_converged=("converged", "all"),
                                     seeds=("seed", "nunique"))
    holes["order"] = order.reindex(holes.index)
    return holes.reset_index()


def orders_differ(rows: pd.DataFrame) -> bool:
    per_seed = rows.pivot_table(index="hole", columns="seed", values="order", aggfunc="first")
    return bool(per_seed.nunique(axis=1, dropna=False).gt(1).any())


def draw_panel(ax, rows: pd.DataFrame, title: str, norm, cmap, *, several_seeds: bool,
               show_order: bool, note: str = "") -> None:
    ax.set_aspect("equal")
    ax.grid(True, color="0.9", zorder=0)
    ax.set_axisbelow(True)
    if rows.empty:
        ax.set_title(f"{title}\n(no rows)", fontsize=10.5)
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center",
                color="0.5", fontsize=12)
        return
    holes = per_hole(rows)
    mean = rows["epochs"].mean()
    n = len(rows)
    stats = f"mean {mean:.2f} epochs (n = {n}" + (" hole x seed rows)" if several_seeds else ")")
    ax.set_title(f"{title}\n{stats}" + (f"\n{note}" if note else ""), fontsize=10.5)

    if show_order and holes["order"].notna().any():
        path = holes.dropna(subset=["order"]).sort_values("order")
        ax.plot(path["x"], path["y"], ls="--", lw=1.0, color="0.45", zorder=1)
    for _, h in holes.iterrows():
        ok = bool(h["all_converged"])
        face = cmap(norm(h["epochs"]))
        ax.add_patch(plt.Circle((h["x"], h["y"]), RADIUS, facecolor=face,
                                edgecolor="black" if ok else NOT_CONVERGED_COLOR,
                                linewidth=1.2 if ok else 2.2,
                                linestyle="-" if ok else "--", zorder=2))
        value = f"{h['epochs']:.1f}" if several_seeds else f"{h['epochs']:.0f}"
        dark = norm(h["epochs"]) > 0.65
        ax.text(h["x"], h["y"], value, ha="center", va="center", zorder=3,
                fontsize=10 if several_seeds else 11.5, fontweight="bold",
                color="white" if dark else "black")
        if show_order and not np.isnan(h["order"]):
            ax.annotate(f"{h['order']:.0f}", (h["x"], h["y"]),
                        xytext=(h["x"] + 0.83 * RADIUS, h["y"] + 0.83 * RADIUS),
                        ha="center", va="center", fontsize=8, color="#1f3f7a", zorder=4,
                        bbox={"boxstyle": "square,pad=0.15", "fc": "white", "ec": "#1f3f7a",
                              "lw": 0.8})


def plot_fig4(df: pd.DataFrame, path: Path, loo_generalizer: str,
              expand_generalizer: str) -> None:
    """``fig4.png``: the three panels, one circle per hole, a shared colour bar.

    Parameters
    ----------
    df : DataFrame
        The rows of :func:`cmpx.analysis.summaries.load_summaries` (REQUIRED
        and ``generalizer``).
    path : Path
        The PNG written (whole or not at all).
    loo_generalizer, expand_generalizer : str
        The generalizer drawn in panel (b) and in panel (c); when absent the
        first present, the panel saying which.
    """
    several_seeds = df["seed"].nunique() > 1
    selected = _panels(df, loo_generalizer, expand_generalizer, several_seeds)
    shown = pd.concat([r for r, _, _ in selected.values()])
    if shown.empty:
        shown = df
    means = shown.groupby(["protocol", "hole"])["epochs"].mean()
    lo, hi = float(np.floor(means.min())), float(np.ceil(means.max()))
    if hi <= lo:
        hi = lo + 1.0
    norm = plt.Normalize(min(lo, 1.0), hi)
    cmap = plt.get_cmap(CMAP)

    fig, axes = plt.subplots(1, 3, figsize=(13.5, 5.3), sharex=True, sharey=True)
    fig.subplots_adjust(left=0.06, right=0.9, top=0.82, bottom=0.2, wspace=0.1)
    for ax, protocol in zip(axes, PANELS, strict=True):
        rows, title, note = selected[protocol]
        draw_panel(ax, rows, title, norm, cmap, several_seeds=several_seeds,
                   show_order=protocol == "expand", note=note)
        ax.set_xlabel("x [m] (robot base frame)")
    axes[0].set_ylabel("y [m] (robot base frame)")

    xs, ys = df["x"], df["y"]
    pad = 2.8 * RADIUS
    axes[0].set_xlim(xs.min() - pad, xs.max() + pad)
    axes[0].set_ylim(ys.min() - pad, ys.max() + pad)

    what = "mean epochs over seeds" if several_seeds else "required epochs"
    handles = [
        Line2D([], [], marker="o", ls="none", ms=13, mfc=cmap(norm(hi)), mec="black",
               label=f"hole; the number in it: {what}"),
        Line2D([], [], marker="s", ls="--", color="0.45", ms=7, mfc="white", mec="#1f3f7a",
               label="(c): learning order (the sequence of building the database)"),
    ]
    if not shown["converged"].all():
        handles.insert(1, Line2D([], [], marker="o", ls="none", ms=13, mfc="white",
                                 mec=NOT_CONVERGED_COLOR, mew=2,
                                 label="not converged in a run (counted at max_epochs)"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9.5,
               frameon=False)
    # the panels' final extent (equal aspect) is known only once drawn
    fig.canvas.draw()
    box = axes[-1].get_position()
    cax = fig.add_axes((box.x1 + 0.012, box.y0, 0.012, box.height))
    cbar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax)
    cbar.set_label("epochs")
    n_holes = df["hole"].nunique()
    fig.suptitle(f"TP learning for the peg-in-hole task at the {n_holes} hole positions "
                 "(cf. the paper's Fig. 4)", fontsize=12)
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=150)
    plt.close(fig)


def _panels(df: pd.DataFrame, loo_generalizer: str, expand_generalizer: str,
            several_seeds: bool) -> dict[str, tuple[pd.DataFrame, str, str]]:
    """protocol -> (its rows drawn, the panel's title, a note) for each of PANELS."""
    selected: dict[str, tuple[pd.DataFrame, str, str]] = {}
    for protocol in PANELS:
        rows = df[df["protocol"] == protocol]
        note = ""
        if protocol == "learn":
            title = group_label(protocol, "none")
        else:
            wanted = loo_generalizer if protocol == "loo" else expand_generalizer
            gen, as_wanted = choose_generalizer(rows, wanted)
            if gen is None:
                title = group_label(protocol, wanted)
            else:
                rows = rows[rows["generalizer"] == gen]
                title = group_label(protocol, gen)
                if not as_wanted:
                    note = f"({generalizer_label(wanted) or wanted} not in the inputs)"
            if protocol == "expand" and several_seeds and not rows.empty and orders_differ(rows):
                note = (note + " " if note else "") + \
                    f"(order: seed {rows['seed'].min()}; the seeds' orders differ)"
        selected[protocol] = (rows, title, note)
    return selected
