"""The figures of ``results/rl/``: ``curves.png`` and ``loo.png``.

e_p against the number of executions, and the leave-one-out from RL-learned TPs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.rl_vs_ilc import INITS  # noqa: E402


def plot_rl(curve: pd.DataFrame, loo: pd.DataFrame, e_c: float, out: Path) -> None:
    """``curves.png`` and, when there is a leave-one-out table, ``loo.png`` into ``out``.

    Parameters
    ----------
    curve : DataFrame
        :func:`cmpx.analysis.rl_vs_ilc.curves`.
    loo : DataFrame
        :func:`cmpx.analysis.rl_vs_ilc.loo_table` (empty: no ``loo.png``).
    e_c : float
        The threshold, drawn [m summed over the steps].
    out : Path
        The output directory.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, init in zip(axes, ("zero", "database"), strict=True):
        for label, g in curve.groupby("condition", sort=False):
            if (init == "zero") != ("zero" in label):
                continue
            line, = ax.plot(g["executions"], g["median_e_p"], label=label)
            ax.fill_between(g["executions"], g["min_e_p"], g["max_e_p"], alpha=0.15,
                            color=line.get_color())
        ax.axhline(e_c, color="k", ls="--", lw=0.8, label=f"e_c = {e_c:g}")
        ax.set_xscale("log")
        ax.set_xlabel("executions (ILC epochs, RL rollouts)")
        ax.set_title(INITS[init])
        ax.legend(fontsize=8)
    axes[0].set_ylabel("e_p (eq 21): ILC per epoch, RL best so far\n(median, range over instances)")
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    plt.close(fig)
    if loo.empty:
        return
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    labels = list(dict.fromkeys(loo["database"]))
    for ax, col, name in ((axes[0], "e_p_first", "loo: e_p of the first execution"),
                          (axes[1], "epochs", "loo: epochs to e_c"),
                          (axes[2], "tp_rms_difference_to_ilc_nm",
                           "the database's TP vs the ILC TP, rms [Nm]")):
        data = [loo[loo["database"] == lab][col].to_numpy() for lab in labels]
        for k, v in enumerate(data):
            ax.scatter(np.full(len(v), k) + np.linspace(-0.15, 0.15, len(v)), v, s=18)
            ax.hlines(np.median(v), k - 0.3, k + 0.3, color="k")
        ax.set_xticks(range(len(labels)), labels)
        ax.set_title(name, fontsize=10)
        if col == "e_p_first":
            ax.axhline(e_c, color="k", ls="--", lw=0.8)
    fig.tight_layout()
    fig.savefig(out / "loo.png", dpi=120)
    plt.close(fig)
