"""The reach experiment: its runs, the GP against the mean per goal, and (c)'s orders.

``experiments/reach.py`` runs protocols (a), (b) with the GPR, the mean and
the LWR on (a)'s database, and (c) with each ``task.order`` policy, all at
``task=reach``'s defaults; this module says which runs those are
(:data:`RUNS`), and from their ``summary.csv`` tables builds the per-goal
table of first-execution e_p (:func:`goal_table`), how the GP/mean ratio goes
with a goal's distance from the database's other goals (:func:`ratio_trend`),
the order policies' table (:func:`order_table`), the figure
(:func:`plot_goals`) and the README (:func:`readme`).

Units: positions in m, e_p as in eq 21 (m summed over the execution's steps).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: The runs, in order: name -> (command, overrides besides ``task=reach``, the run it needs).
#: ``{learn}`` stands for the learn run's database.
RUNS = {
    "learn": ("learn", [], None),
    "loo_gpr": ("loo", ["database.path={learn}"], "learn"),
    "loo_mean": ("loo", ["database.path={learn}", "database.generalizer=mean"], "learn"),
    "loo_lwr": ("loo", ["database.path={learn}", "database.generalizer=lwr"], "learn"),
    "expand_spanning": ("expand", ["task.order=spanning"], None),
    "expand_uncertainty": ("expand", ["task.order=uncertainty"], None),
    "expand_random": ("expand", ["task.order=random"], None),
}
#: The (c) runs and the order policy each ran.
ORDERS = {"expand_spanning": "spanning", "expand_uncertainty": "uncertainty",
          "expand_random": "random"}


def run_args(name: str, runs_dir: Path, overrides: list[str]) -> list[str]:
    """The ``cmpx`` arguments of run ``name`` (:data:`RUNS`) into ``runs_dir/name``."""
    command, extra, _ = RUNS[name]
    database = runs_dir / "learn" / "database.npz"
    return [command, "task=reach", *overrides, *(e.format(learn=database) for e in extra),
            f"hydra.run.dir={runs_dir / name}"]


def goal_table(gpr: pd.DataFrame, mean: pd.DataFrame, start) -> pd.DataFrame:
    """First-execution e_p of the GPR against the mean's, per goal, and the goal's
    distances from the other goals (the leave-one-out database's).

    Parameters
    ----------
    gpr, mean : DataFrame
        The ``summary.csv`` of ``loo`` with each (columns hole, x, y, z, e_p_first).
    start : array_like, shape (3,)
        ``task.start`` [m], where every movement begins.

    Returns
    -------
    DataFrame
        One row per goal: hole, x, y, z [m], e_p_gpr, e_p_mean, ratio (GPR /
        mean), nearest and mean_distance [m] to the other goals, and
        from_start [m], the movement's length.
    """
    g = gpr.set_index("hole").sort_index()
    m = mean.set_index("hole").loc[g.index]
    xyz = g[["x", "y", "z"]].to_numpy(dtype=float)
    # to the nanometre: equal spacings of a grid tie (their float differences need not)
    d = np.round(np.linalg.norm(xyz[:, None] - xyz[None], axis=-1), 9)
    others = ~np.eye(len(xyz), dtype=bool)
    return pd.DataFrame({
        "hole": g.index, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
        "e_p_gpr": g["e_p_first"].to_numpy(), "e_p_mean": m["e_p_first"].to_numpy(),
        "ratio": g["e_p_first"].to_numpy() / m["e_p_first"].to_numpy(),
        "nearest": np.where(others, d, np.inf).min(axis=1),
        "mean_distance": (d * others).sum(axis=1) / others.sum(axis=1),
        "from_start": np.linalg.norm(xyz - np.asarray(start, dtype=float), axis=1),
    })


def ratio_trend(goals: pd.DataFrame) -> dict[str, float]:
    """Spearman's rho of the GP/mean ratio against each distance of :func:`goal_table`
    (NaN where the distance does not vary, e.g. the nearest on a regular grid)."""
    from scipy.stats import spearmanr

    out = {}
    for column in ("nearest", "mean_distance", "from_start"):
        values = goals[column].to_numpy()
        out[column] = float("nan") if np.ptp(values) < 1e-12 else float(
            spearmanr(values, goals["ratio"]).statistic)
    return out


def order_table(summaries: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Protocol (c)'s epochs per ``task.order`` policy.

    Parameters
    ----------
    summaries : dict of str to DataFrame
        Run name (:data:`ORDERS`) -> its ``summary.csv``.

    Returns
    -------
    DataFrame
        One row per policy: order, n goals, mean_epochs, se_epochs (ddof 1
        over sqrt n), converged, mean first-execution e_p.
    """
    rows = []
    for name, policy in ORDERS.items():
        s = summaries[name]
        rows.append({"order": policy, "n": len(s), "mean_epochs": float(s["epochs"].mean()),
                     "se_epochs": float(s["epochs"].std(ddof=1) / np.sqrt(len(s))),
                     "converged": int(s["converged"].astype(str).eq("True").sum()),
                     "e_p_first": float(s["e_p_first"].mean())})
    return pd.DataFrame(rows)


def plot_goals(goals: pd.DataFrame, path: Path) -> None:
    """The goals as a top view per height, coloured by the GP/mean ratio (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heights = sorted(goals["z"].unique())
    fig, axes = plt.subplots(1, len(heights), figsize=(3.2 * len(heights) + 1.5, 4.0),
                             sharex=True, sharey=True, squeeze=False, layout="constrained")
    lo, hi = float(goals["ratio"].min()), float(goals["ratio"].max())
    for ax, z in zip(axes[0], heights, strict=True):
        at = goals[np.isclose(goals["z"], z)]
        dots = ax.scatter(at["y"], at["x"], c=at["ratio"], cmap="viridis", vmin=lo, vmax=hi,
                          s=260, edgecolors="k")
        for _, r in at.iterrows():
            ax.annotate(f"{r['ratio']:.2f}", (r["y"], r["x"]), ha="center", va="center",
                        fontsize=7, color="w")
        ax.set_title(f"z = {z:.2f} m")
        ax.margins(0.18)
        ax.set_xlabel("y [m]")
        ax.invert_xaxis()  # seen from above, the robot behind
    axes[0][0].set_ylabel("x [m]")
    fig.colorbar(dots, ax=axes[0].tolist(), label="first e_p, GPR / mean")
    fig.suptitle("task=reach, leave-one-out: GPR against the database's mean per goal")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def readme(table: pd.DataFrame, goals: pd.DataFrame, trend: dict[str, float],
           orders: pd.DataFrame, learned_e_p: float, command: str) -> str:
    """``results/reach/README.md``: what was run and what it gave; ``learned_e_p``
    is the mean e_p of (a)'s last epochs, what the database's TPs themselves give."""
    def row(protocol, generalizer):
        r = table[(table["protocol"] == protocol) & (table["generalizer"] == generalizer)]
        return r.iloc[0]

    a, gpr, mean = row("learn", "none"), row("loo", "gpr"), row("loo", "mean")
    e_gpr, e_mean = goals["e_p_gpr"].mean(), goals["e_p_mean"].mean()
    nearest = "constant (a regular grid)" if np.isnan(trend["nearest"]) else \
        f"{trend['nearest']:.2f}"
    lines = [
        "# task=reach: the Fig. 5 protocols over a 3D grid of goals", "",
        f"Made by `{command}` (`experiments/reach.py`, over `cmpx.analysis.reach`); "
        "every run at `task=reach`'s defaults (configs/task/reach.yaml: "
        f"{len(goals)} goals, e_c calibrated for the task), seed 0.", "",
        "| protocol | mean epochs ± SE | converged |", "| --- | --- | --- |",
        *[f"| {r['label']} | {r['mean_epochs']:.2f} ± {r['se_epochs']:.2f} | "
          f"{r['converged']}/{r['n']} |" for _, r in table.iterrows()], "",
        "Leave-one-out, first-execution e_p (mean over the goals): "
        f"GPR {e_gpr:.2f}, mean {e_mean:.2f}, ratio {e_gpr / e_mean:.3f} "
        f"(per goal {goals['ratio'].min():.2f} to {goals['ratio'].max():.2f}, median "
        f"{goals['ratio'].median():.2f}; `goals.csv`, `goals.png`). Epochs: GPR "
        f"{gpr['mean_epochs']:.2f}, mean {mean['mean_epochs']:.2f}, (a) "
        f"{a['mean_epochs']:.2f}: GPR/mean {gpr['mean_epochs'] / mean['mean_epochs']:.2f}, "
        f"GPR/(a) {gpr['mean_epochs'] / a['mean_epochs']:.2f}. The database's TPs are "
        f"learned only to e_c: at their own goals they give e_p {learned_e_p:.2f} (mean "
        "of (a)'s last epochs), about what the mean of them gives elsewhere, and above "
        "the GPR's first execution: no estimate from them can be expected far below "
        "that.", "",
        "The ratio against the goal's distance from the other goals (Spearman's rho): "
        f"mean distance {trend['mean_distance']:.2f}, nearest {nearest}; against the "
        f"movement's length (the goal's distance from task.start) {trend['from_start']:.2f}.",
        "",
        "Protocol (c) by `task.order`:", "",
        "| order | mean epochs ± SE | converged | mean first e_p |", "| --- | --- | --- | --- |",
        *[f"| {r['order']} | {r['mean_epochs']:.2f} ± {r['se_epochs']:.2f} | "
          f"{r['converged']}/{r['n']} | {r['e_p_first']:.2f} |" for _, r in orders.iterrows()],
        "",
    ]
    return "\n".join(lines)
