"""The figure of ``results/robust/``: both laws' long runs, e_p per epoch and hole."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

#: Each law's panel title.
TITLES = {"robust": "learner=robust (Q-filtered)", "default": "the paper's law (defaults)"}


def plot_long_runs(longs: dict[str, pd.DataFrame], path: Path) -> None:
    """``long_run.png``: e_p per epoch and hole, one panel per law, log scale, e_c drawn.

    Parameters
    ----------
    longs : dict of str to DataFrame
        law (``robust``, ``default``) -> its ``long_run_<law>.csv`` (hole,
        epoch, e_p [m summed over the steps], e_c).
    path : Path
        The PNG written.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (law, long) in zip(axes, longs.items(), strict=True):
        for hole, g in long.groupby("hole"):
            ax.semilogy(g["epoch"], g["e_p"], lw=1, color=plt.cm.viridis(hole / 12))
        ax.axhline(float(long["e_c"].iloc[0]), color="k", ls="--", lw=1, label="e_c")
        ax.set_title(TITLES[law])
        ax.set_xlabel("epoch")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("e_p (eq 21) [m, summed over 4001 steps]")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
