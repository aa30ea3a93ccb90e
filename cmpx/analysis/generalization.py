"""Generalization beyond the floor of one epoch: the required epochs against e_c,
the layout's tips against its interior, and the GP's uncertainty against the
error of its estimate.

The learning does not depend on e_c, which only decides when to stop, so a run
with ``learner.stop_at_e_c=false`` gives each task instance's whole e_p curve
(eq 21), and the epochs at any threshold follow from it by the one rule,
:func:`cmpx.convergence.epochs_to_threshold`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
import scipy.stats

from cmpx.convergence import epochs_to_threshold

#: The layout's tips: the corners of the diamond of ``task.holes`` (near, right, left, far).
TIP_HOLES = (0, 4, 8, 12)
#: Columns of :func:`epochs_against_e_c`.
SWEEP_COLUMNS = ["initial", "tool_mass", "e_c_factor", "e_c", "instances", "converged",
                 "epochs_mean", "epochs_sem", "epochs_max"]
#: Columns of :func:`tips_table`.
TIPS_COLUMNS = ["initial", "group", "holes", "tool_masses", "instances", "converged",
                "e_p_first_mean", "epochs_mean", "epochs_half_e_c_mean"]


def curves(epochs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """The e_p curves of one protocol's rows of an ``epochs.csv``.

    Parameters
    ----------
    epochs : DataFrame
        An ``epochs.csv`` (columns ``protocol``, ``hole``, ``tool_mass``,
        ``epoch``, ``e_p``).
    protocol : str
        ``learn``, ``loo`` or ``expand``.

    Returns
    -------
    DataFrame, shape (I, E)
        e_p [m, summed over an execution's steps] indexed by (hole, tool_mass),
        one column per epoch 1..E; NaN where an instance ran fewer epochs.

    Raises
    ------
    ValueError
        When the protocol has no rows, or an instance has an epoch twice.
    """
    rows = epochs[epochs["protocol"] == protocol]
    if rows.empty:
        raise ValueError(f"no {protocol!r} rows in the epochs table")
    if rows.duplicated(["hole", "tool_mass", "epoch"]).any():
        raise ValueError(f"an instance has an epoch twice in the {protocol!r} rows")
    table = rows.pivot(index=["hole", "tool_mass"], columns="epoch", values="e_p")
    return table.reindex(columns=range(1, int(rows["epoch"].max()) + 1)).sort_index()


def required_epochs(e_p: pd.DataFrame, e_c: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cmpx.convergence.epochs_to_threshold` of each instance's curve as run.

    Parameters
    ----------
    e_p : DataFrame, shape (I, E)
        :func:`curves`; an instance that ran fewer epochs (its simulation
        failed) has NaN after its last.
    e_c : float
        The threshold.

    Returns
    -------
    epochs : ndarray of int, shape (I,)
        The first epoch with e_p <= e_c, or the epochs the instance ran.
    converged : ndarray of bool, shape (I,)
    """
    values = e_p.to_numpy(dtype=float)
    n = np.empty(len(values), int)
    ok = np.empty(len(values), bool)
    for i, curve in enumerate(values):
        ran = curve[: int(np.max(np.nonzero(~np.isnan(curve))[0], initial=0)) + 1]
        n[i], ok[i] = epochs_to_threshold(ran, e_c)
    return n, ok


def epochs_against_e_c(e_p: pd.DataFrame, e_c: float, factors: Sequence[float],
                       initial: str) -> pd.DataFrame:
    """The required epochs at each threshold ``factor * e_c``, by tool mass and overall.

    Parameters
    ----------
    e_p : DataFrame, shape (I, E)
        :func:`curves` of one run.
    e_c : float
        The frozen threshold [m, summed over the steps].
    factors : sequence of float
        The thresholds as multiples of ``e_c``.
    initial : str
        The initial TP's name (``zero``, ``gpr``, ``lwr``, ``mean``), copied to
        every row.

    Returns
    -------
    DataFrame
        Columns :data:`SWEEP_COLUMNS`, one row per (factor, tool mass), the
        overall row's ``tool_mass`` ``"all"``: ``converged`` counts the
        instances whose curve met the threshold; the others are counted at the
        epochs they ran (so the mean is then a lower bound).
    """
    masses = e_p.index.get_level_values("tool_mass").to_numpy()
    rows = []
    for factor in factors:
        threshold = float(factor) * e_c
        n, ok = required_epochs(e_p, threshold)
        for mass in ["all", *sorted(set(masses.tolist()))]:
            pick = np.ones(len(n), bool) if mass == "all" else masses == mass
            part = n[pick].astype(float)
            rows.append({"initial": initial, "tool_mass": mass,
                         "e_c_factor": float(factor), "e_c": threshold,
                         "instances": int(pick.sum()), "converged": int(ok[pick].sum()),
                         "epochs_mean": part.mean(),
                         "epochs_sem": part.std(ddof=1) / np.sqrt(len(part))
                         if len(part) > 1 else 0.0,
                         "epochs_max": int(part.max())})
    return pd.DataFrame(rows, columns=SWEEP_COLUMNS)


def instance_table(summary: pd.DataFrame, e_p: pd.DataFrame, e_c: float,
                   tips: Sequence[int] = TIP_HOLES) -> pd.DataFrame:
    """One row per instance of a run: where it sits, and how it learned.

    Parameters
    ----------
    summary : DataFrame
        The run's ``summary.csv`` rows of one protocol (``hole``,
        ``tool_mass``, ``initial``, ``epochs``, ``converged``, ``e_p_first``
        and, for a GP leave-one-out, ``gp_std``).
    e_p : DataFrame
        :func:`curves` of the same rows.
    e_c : float
        The frozen threshold; ``epochs_half_e_c`` counts to 0.5 * e_c.
    tips : sequence of int
        The tip holes.

    Returns
    -------
    DataFrame
        ``summary``'s columns by (hole, tool_mass), with ``tip`` (a tip hole),
        ``extreme_mass`` (the lightest or the heaviest of the run's masses,
        False with one mass), ``epochs_half_e_c`` and ``converged_half_e_c``.
    """
    out = summary.set_index(["hole", "tool_mass"]).sort_index()
    half, ok = required_epochs(e_p.loc[out.index], 0.5 * e_c)
    out = out.assign(epochs_half_e_c=half, converged_half_e_c=ok).reset_index()
    masses = sorted(out["tool_mass"].unique())
    out["tip"] = out["hole"].isin(list(tips))
    out["extreme_mass"] = (out["tool_mass"].isin([masses[0], masses[-1]])
                           if len(masses) > 1 else False)
    return out


def tips_table(instances: pd.DataFrame) -> pd.DataFrame:
    """First-execution e_p and epochs at the tips against the interior.

    Parameters
    ----------
    instances : DataFrame
        :func:`instance_table` of one or more runs (``initial`` tells them
        apart).

    Returns
    -------
    DataFrame
        Columns :data:`TIPS_COLUMNS`; per initial TP the groups ``tip holes``
        and ``interior holes`` (every mass), and with several masses
        ``extreme masses`` and ``middle masses`` (every hole).
    """
    rows = []
    for initial, run in instances.groupby("initial", sort=False):
        groups = [("tip holes", run["tip"]), ("interior holes", ~run["tip"])]
        if run["extreme_mass"].any():
            groups += [("extreme masses", run["extreme_mass"]),
                       ("middle masses", ~run["extreme_mass"])]
        for name, pick in groups:
            part = run[pick]
            rows.append({"initial": initial, "group": name,
                         "holes": " ".join(str(h) for h in sorted(part["hole"].unique())),
                         "tool_masses": " ".join(f"{m:g}" for m in
                                                 sorted(part["tool_mass"].unique())),
                         "instances": len(part), "converged": int(part["converged"].sum()),
                         "e_p_first_mean": part["e_p_first"].mean(),
                         "epochs_mean": part["epochs"].mean(),
                         "epochs_half_e_c_mean": part["epochs_half_e_c"].mean()})
    return pd.DataFrame(rows, columns=TIPS_COLUMNS)


def spearman(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Spearman's rank correlation of x and y and its two-sided p-value
    (:func:`scipy.stats.spearmanr`; the p-value from the t distribution with
    n - 2 degrees of freedom, as scipy gives it); NaN, NaN when x or y is constant."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if np.ptp(x) == 0 or np.ptp(y) == 0:  # no ranks to correlate (e.g. every count 1)
        return float("nan"), float("nan")
    result = scipy.stats.spearmanr(x, y)
    return float(result.statistic), float(result.pvalue)
