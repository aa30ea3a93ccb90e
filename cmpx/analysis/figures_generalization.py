"""The figures of the generalization sweep: ``epochs_vs_e_c.png``, ``uncertainty.png``.

Mean required epochs against e_c, and the GP's standard deviation against the
first-execution e_p.
"""

from __future__ import annotations

import pandas as pd

INITIAL_STYLE = {"zero": ("k", "o"), "mean": ("tab:orange", "s"), "lwr": ("tab:green", "^"),
                 "gpr": ("tab:blue", "D")}


def plot_epochs_vs_e_c(sweep: pd.DataFrame):
    """Mean required epochs against the threshold, one panel per task, one line per
    initial TP (all masses); a threshold that some instance never met is marked
    with an open red circle (its mean counts those at the epochs they ran).

    Returns
    -------
    matplotlib.figure.Figure
        Each panel's lines carry the initial TP's name as label; the marks are
        one line labelled ``not converged`` per panel.
    """
    from matplotlib.figure import Figure

    tasks = list(dict.fromkeys(sweep["task"]))
    fig = Figure(figsize=(5.2 * len(tasks), 4.0), layout="constrained")
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    for ax, task in zip(axes, tasks, strict=True):
        part = sweep[(sweep["task"] == task) & (sweep["tool_mass"] == "all")]
        for initial, rows in part.groupby("initial", sort=False):
            color, marker = INITIAL_STYLE.get(initial, ("grey", "."))
            ax.plot(rows["e_c_factor"], rows["epochs_mean"], color=color, marker=marker,
                    markersize=3.5, label=initial)
        short = part[part["converged"] < part["instances"]]
        ax.plot(short["e_c_factor"], short["epochs_mean"], linestyle="none", marker="o",
                markersize=9, markerfacecolor="none", markeredgecolor="red",
                label="not converged")
        n = int(part["instances"].max())
        ax.set_title(f"{task}: {n} instances")
        ax.set_xlabel("e_c / frozen e_c")
        ax.set_ylabel("mean epochs to e_p <= e_c")
        ax.axvline(1.0, color="grey", linewidth=0.8, linestyle=":")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def plot_uncertainty(instances: pd.DataFrame):
    """The GP's predictive standard deviation of each held-out instance's initial TP
    against its first-execution e_p, one panel per task; colour: tool mass,
    filled: interior hole, open: tip hole.

    Returns
    -------
    matplotlib.figure.Figure
        One point per GP leave-one-out instance (the ``gp_std`` rows).
    """
    from matplotlib.figure import Figure

    gp = instances[(instances["initial"] == "gpr") & instances["gp_std"].notna()]
    tasks = list(dict.fromkeys(gp["task"]))
    fig = Figure(figsize=(5.2 * len(tasks), 4.0), layout="constrained")
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    colors = ["tab:blue", "tab:orange", "tab:red", "tab:green", "tab:purple"]
    for ax, task in zip(axes, tasks, strict=True):
        part = gp[gp["task"] == task]
        for i, (mass, rows) in enumerate(part.groupby("tool_mass")):
            for tip, sel in rows.groupby("tip"):
                ax.plot(sel["gp_std"], sel["e_p_first"], linestyle="none", marker="o",
                        color=colors[i % len(colors)],
                        markerfacecolor="none" if tip else colors[i % len(colors)],
                        label=f"{mass:g} kg, {'tip' if tip else 'interior'}")
        ax.set_title(f"{task}: GP leave-one-out, {len(part)} instances")
        ax.set_xlabel("GP predictive std of the initial TP (mean over weights) [Nm]")
        ax.set_ylabel("first-execution e_p [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig
