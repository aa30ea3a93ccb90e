"""The measured effect of each deviation from the paper's printed parameters.

Protocol (a) (every selected hole from an empty database, in one batch) runs
under a few variants of the learner, each for all its epochs
(``learner.stop_at_e_c=false``); the required epochs then follow from the e_p
curves against the calibrated e_c of the config
(:func:`cmpx.convergence.epochs_to_threshold`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from cmpx.analysis.compose import compose_conf
from cmpx.analysis.curves import learn_curves
from cmpx.convergence import epochs_to_threshold

#: name -> (what it is, Hydra overrides).
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "defaults": ("h_i from spacing, P cap 1, beta_t 20", []),
    "width_d1": ("kernel_width = 1 (paper's d)", ["learner.kernel_width=1.0"]),
    "uncapped_b20": ("eq 14 as printed, beta_t 20 (paper)",
                     ["learner.max_covariance=null", "learner.beta_t=20"]),
    "uncapped_b5": ("eq 14 as printed, beta_t 5",
                    ["learner.max_covariance=null", "learner.beta_t=5"]),
    "capped_b5": ("P cap 1, beta_t 5", ["learner.max_covariance=1.0", "learner.beta_t=5"]),
}
#: The epochs whose mean e_p is reported.
REPORT_EPOCHS = (1, 5, 10, 20)
#: One row per (variant, hole, epoch) of ``curves.csv``.
CURVE_COLUMNS = ["variant", "hole", "epoch", "e_p", "final_depth_mm", "saturated_steps",
                 "failed"]


def summary_columns(report_epochs: Sequence[int] = REPORT_EPOCHS) -> list[str]:
    """The columns of ``deviations.csv``."""
    return (["variant", "description", "overrides", "e_c", "holes", "epochs_run",
             "epochs_mean", "epochs_sem", "converged"]
            + [f"e_p_mean_{e}" for e in report_epochs]
            + ["e_p_mean_min", "epoch_of_min", "drift", "holes_relapsed", "holes_missed_end",
               "holes_rose", "holes_saturated", "holes_failed", "diverged", "wall_s"])


def curves_of(overrides: Sequence[str], variant: str, epochs: int) -> pd.DataFrame:
    """Protocol (a) for ``epochs`` epochs without stopping.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides of ``cmpx learn`` (the variant's included).
    variant : str
        The name written in the ``variant`` column.
    epochs : int
        ``learner.max_epochs`` of the run.

    Returns
    -------
    DataFrame
        One row per (hole, epoch), columns CURVE_COLUMNS, sorted by hole and epoch.
    """
    conf = compose_conf([*overrides, "learner.stop_at_e_c=false", f"learner.max_epochs={epochs}"])
    df, _ = learn_curves(conf)
    df.insert(0, "variant", variant)
    return df.sort_values(["hole", "epoch"], kind="stable").reset_index(drop=True)[CURVE_COLUMNS]


def summarize(variant: str, curves: pd.DataFrame, e_c: float, epochs_run: int,
              report_epochs: Sequence[int] = REPORT_EPOCHS,
              insertion_depth_mm: float = 35.0) -> dict:
    """One row of ``deviations.csv`` from a variant's curves.

    Parameters
    ----------
    variant : str
        A key of VARIANTS (or any name).
    curves : DataFrame
        The variant's rows of :func:`curves_of`.
    e_c : float
        The threshold the epochs are counted against [m summed over steps].
    epochs_run : int
        The epochs each hole ran (fewer where a simulation failed).
    report_epochs : sequence of int
        The epochs whose mean e_p is given.
    insertion_depth_mm : float
        ``task.insertion_depth`` [mm].

    Returns
    -------
    dict
        Keys summary_columns() but ``wall_s``: the required epochs' mean and
        SE over the holes (a hole that never met e_c counts at the epochs it
        ran); ``drift``, mean e_p at the last epoch over its minimum over the
        epochs (1: no upward drift); ``holes_relapsed``, holes that met e_c and
        exceeded it at a later epoch; ``holes_missed_end``, holes whose peg did
        not go in (final depth under half ``insertion_depth_mm``) at the last
        epoch; ``holes_rose``, holes whose e_p at some epoch after the first
        exceeds their epoch-1 value; ``holes_saturated``, holes with a
        torque-limited step; ``diverged``, any hole rose, saturated or failed.
    """
    counts = [epochs_to_threshold(g.sort_values("epoch")["e_p"].to_numpy(), e_c)
              for _, g in curves.groupby("hole", sort=True)]
    epochs = np.array([int(c) for c, _ in counts])
    converged = np.array([bool(ok) for _, ok in counts])
    wide = curves.pivot_table(index="hole", columns="epoch", values="e_p")
    wide = wide.reindex(columns=range(1, epochs_run + 1)).to_numpy()
    n = len(epochs)
    mean_curve = np.nanmean(wide, axis=0)
    rose = (np.nan_to_num(wide[:, 1:], nan=-np.inf) > wide[:, :1]).any(axis=1)
    later = np.arange(epochs_run)[None, :] >= epochs[:, None]  # epochs after the first <= e_c
    relapsed = converged & (later & (np.nan_to_num(wide, nan=-np.inf) > e_c)).any(axis=1)
    sat = curves.groupby("hole")["saturated_steps"].max() > 0
    failed = curves.groupby("hole")["failed"].any()
    last_rows = curves.sort_values("epoch").groupby("hole").tail(1)
    missed = int((last_rows["final_depth_mm"] < 0.5 * insertion_depth_mm).sum())
    description, overrides = VARIANTS.get(variant, ("", []))
    row = {"variant": variant, "description": description, "overrides": " ".join(overrides),
           "e_c": e_c, "holes": n, "epochs_run": epochs_run,
           "epochs_mean": float(epochs.mean()),
           "epochs_sem": float(epochs.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
           "converged": int(converged.sum())}
    for e in report_epochs:
        row[f"e_p_mean_{e}"] = float(mean_curve[e - 1]) if e <= epochs_run else float("nan")
    k = int(np.nanargmin(mean_curve))
    last = mean_curve[~np.isnan(mean_curve)][-1]
    row.update({"e_p_mean_min": float(mean_curve[k]), "epoch_of_min": k + 1,
                "drift": float(last / mean_curve[k]), "holes_relapsed": int(relapsed.sum()),
                "holes_missed_end": missed,
                "holes_rose": int(rose.sum()), "holes_saturated": int(sat.sum()),
                "holes_failed": int(failed.sum()),
                "diverged": bool(rose.any() or sat.any() or failed.any())})
    return row


def run_variants(variants: Sequence[str], epochs: int = 20, overrides: Sequence[str] = (),
                 report_epochs: Sequence[int] = REPORT_EPOCHS,
                 log: Callable[[str], None] = print) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every variant in turn.

    Parameters
    ----------
    variants : sequence of str
        Keys of VARIANTS.
    epochs : int
        Epochs run per variant.
    overrides : sequence of str
        Hydra overrides applied to every variant (before its own).
    report_epochs : sequence of int
        The epochs whose mean e_p is given.
    log : callable
        Given one line per variant as it finishes.

    Returns
    -------
    summary : DataFrame
        One row per variant, columns summary_columns(); epochs counted against
        the calibrated e_c of the config.
    curves : DataFrame
        Every variant's rows of :func:`curves_of`.
    """
    rows, all_curves = [], []
    for name in variants:
        given = [*overrides, *VARIANTS[name][1]]
        conf = compose_conf(given)
        start = time.perf_counter()
        curves = curves_of(given, name, epochs)
        row = summarize(name, curves, conf.learner.e_c, epochs, report_epochs,
                        1e3 * conf.task.insertion_depth)
        row["wall_s"] = round(time.perf_counter() - start, 1)
        log(f"{name}: {row['epochs_mean']:.2f} +- {row['epochs_sem']:.2f} epochs, "
            f"{row['converged']}/{row['holes']} converged ({row['wall_s']:.0f} s)")
        rows.append(row)
        all_curves.append(curves)
    return (pd.DataFrame(rows, columns=summary_columns(report_epochs)),
            pd.concat(all_curves, ignore_index=True))


def format_table(summary: pd.DataFrame, report_epochs: Sequence[int] = REPORT_EPOCHS) -> str:
    """The summary as the script prints it (and ``results/deviations/README.md`` quotes it)."""
    e_c = summary["e_c"].iloc[0]
    head = "  ".join(f"{'e_p@' + str(e):>7}" for e in report_epochs)
    lines = [f"protocol (a), {summary['holes'].iloc[0]} holes, "
             f"{summary['epochs_run'].iloc[0]} epochs run, counted against e_c = {e_c:g} "
             "(not converged: counted as the epochs run)",
             f"  {'variant':<13} {'epochs':>13}  {'conv':>5}  {head}  {'min (ep)':>12}  "
             "drift  relapsed  missed@end  rose  sat  fail  diverged"]
    for r in summary.to_dict("records"):
        eps = "  ".join(f"{r[f'e_p_mean_{e}']:7.2f}" for e in report_epochs)
        lines.append(
            f"  {r['variant']:<13} {r['epochs_mean']:6.2f} +- {r['epochs_sem']:4.2f}  "
            f"{str(r['converged']) + '/' + str(r['holes']):>5}  {eps}  "
            f"{r['e_p_mean_min']:7.2f} ({r['epoch_of_min']:2d})  {r['drift']:5.2f}  "
            f"{r['holes_relapsed']:8d}  {r['holes_missed_end']:10d}  {r['holes_rose']:4d}  "
            f"{r['holes_saturated']:3d}  {r['holes_failed']:4d}  "
            f"{'YES' if r['diverged'] else 'no':>8}")
    return "\n".join(lines)


README = """# The measured effect of each deviation from the paper's parameters

Written by `{command}` (this file included): protocol (a),
all {holes} holes from an empty database, {epochs} epochs each without stopping
(`learner.stop_at_e_c=false`), the required epochs counted from the curves
against the frozen e_c = {e_c:g} (learning does not depend on e_c).
`deviations.csv`: one row per variant; `curves.csv`: variant, hole, epoch,
e_p (and final depth, saturation); `deviations.png`: mean e_p per epoch. The
table the script printed:

```
{printed}
```
"""


def readme(summary: pd.DataFrame, command: str) -> str:
    """``results/deviations/README.md``: what the files are, and :func:`format_table`.

    Parameters
    ----------
    summary : DataFrame
        ``deviations.csv``, one row per variant.
    command : str
        The command that wrote it.

    Returns
    -------
    str
    """
    return README.format(
        holes=int(summary["holes"].iloc[0]), epochs=int(summary["epochs_run"].iloc[0]),
        e_c=float(summary["e_c"].iloc[0]), printed=format_table(summary), command=command)
