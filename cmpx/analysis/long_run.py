"""Long-run behaviour of the learner: learning on past convergence.

Each hole is learned from an empty database; once e_p <= e_c is first met it
learns ``extra_epochs`` more epochs (a hole that never meets e_c stops at
``learner.max_epochs``). The question: does e_p stay below e_c, or does it
drift up or oscillate?
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from cmpx.analysis.compose import compose_conf
from cmpx.analysis.curves import learn_curves
from cmpx.config import CmpxConf
from cmpx.convergence import epochs_to_threshold

#: One row per (hole, epoch) of ``long_run*.csv``.
COLUMNS = ["hole", "epoch", "e_p", "e_c", "converged_at", "max_error_mm", "final_depth_mm",
           "max_contact_force_n", "osc_mm", "osc_hz", "tau_f_max_nm", "saturated_steps",
           "failed"]
#: One row per hole of :func:`summarize`.
SUMMARY_COLUMNS = ["hole", "converged_at", "epochs_after", "stayed_below", "epochs_above",
                   "first_above", "max_after", "final", "slope", "missed", "osc_at_conv",
                   "osc_final", "osc_hz_final", "tau_f_at_conv", "tau_f_final",
                   "saturated_epochs", "failed"]
#: The settings of ``results/long_run``: file suffix -> Hydra overrides.
SETTINGS: dict[str, list[str]] = {
    "": [],
    "uncapped": ["learner.max_covariance=null"],
    "b5": ["learner.beta_t=5"],
    "uncapped_b5": ["learner.max_covariance=null", "learner.beta_t=5"],
}


def collect(overrides: Sequence[str], holes: Sequence[int],
            extra_epochs: int) -> tuple[pd.DataFrame, CmpxConf]:
    """Learn ``holes`` from zero TPs up to ``extra_epochs`` past convergence.

    The holes learn together with ``learner.stop_at_e_c=false`` for
    ``max_epochs + extra_epochs`` epochs; each keeps its epochs up to its
    convergence plus ``extra_epochs``, or up to ``max_epochs`` if it did not
    converge within them (a hole's numbers do not depend on its batch-mates).

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides of ``cmpx learn``.
    holes : sequence of int
        Indices into ``task.holes``.
    extra_epochs : int
        Epochs past the first e_p <= e_c.

    Returns
    -------
    curves : DataFrame
        One row per (hole, epoch), columns COLUMNS (``converged_at``: the
        required epochs, 0 when the hole never converged).
    conf : CmpxConf
        The config as given (``max_epochs`` and ``stop_at_e_c`` as composed).
    """
    conf = compose_conf(overrides)
    limit = conf.learner.max_epochs
    run = compose_conf([*overrides, "learner.stop_at_e_c=false",
                        f"learner.max_epochs={limit + extra_epochs}"])
    df, _ = learn_curves(run, holes)
    keep = []
    converged_at = {}
    for case, g in df.groupby("case", sort=True):
        count, ok = epochs_to_threshold(g["e_p"].to_numpy()[:limit], conf.learner.e_c)
        end = int(count) + extra_epochs if ok else limit
        keep.append(g[g["epoch"] <= end])
        converged_at[case] = int(count) if ok else 0
    df = pd.concat(keep)
    df["e_c"] = conf.learner.e_c
    df["converged_at"] = df["case"].map(converged_at).astype(int)
    df = df.sort_values(["hole", "epoch"], kind="stable").reset_index(drop=True)
    return df[COLUMNS], conf


def summarize(df: pd.DataFrame, tail: int = 15, insertion_depth_mm: float = 35.0) -> pd.DataFrame:
    """Per hole: what e_p did after its convergence epoch.

    Parameters
    ----------
    df : DataFrame
        Curves as :func:`collect` returns them.
    tail : int
        Epochs of the trend fit.
    insertion_depth_mm : float
        ``task.insertion_depth`` [mm].

    Returns
    -------
    DataFrame
        One row per hole, columns SUMMARY_COLUMNS: ``first_above``, the first
        epoch after convergence with e_p > e_c (0: none); ``slope``, the
        least-squares slope of e_p over the last ``tail`` epochs run (e_p
        units per epoch), NaN with fewer than 2 epochs after convergence;
        ``missed``, epochs after convergence whose final depth is less than
        half ``insertion_depth_mm`` (the peg did not go in); ``osc_*``,
        ``tau_f_*``, the oscillation and TP size at the convergence epoch and
        at the last epoch.
    """
    out = []
    for hole, g in df.groupby("hole", sort=True):
        g = g.sort_values("epoch")
        c = int(g["converged_at"].iloc[0])
        e_c = float(g["e_c"].iloc[0])
        after = g[g["epoch"] > c] if c else g.iloc[0:0]
        n = len(after)
        last = after.tail(tail)
        slope = (float(np.polyfit(last["epoch"], last["e_p"], 1)[0])
                 if len(last) >= 2 else float("nan"))
        above = after[after["e_p"] > e_c]
        at_conv = g[g["epoch"] == c].iloc[0] if c else g.iloc[-1] * np.nan
        out.append({
            "hole": int(hole), "converged_at": c, "epochs_after": n,
            "stayed_below": bool(c and n and above.empty),
            "epochs_above": len(above),
            "first_above": int(above["epoch"].iloc[0]) if len(above) else 0,
            "max_after": float(after["e_p"].max()) if n else float("nan"),
            "final": float(g["e_p"].iloc[-1]),
            "slope": slope,
            "missed": int((after["final_depth_mm"] < 0.5 * insertion_depth_mm).sum()),
            "osc_at_conv": float(at_conv["osc_mm"]), "osc_final": float(g["osc_mm"].iloc[-1]),
            "osc_hz_final": float(g["osc_hz"].iloc[-1]),
            "tau_f_at_conv": float(at_conv["tau_f_max_nm"]),
            "tau_f_final": float(g["tau_f_max_nm"].iloc[-1]),
            "saturated_epochs": int((g["saturated_steps"] > 0).sum()),
            "failed": bool(g["failed"].any()),
        })
    return pd.DataFrame(out, columns=SUMMARY_COLUMNS)


def format_table(summary: pd.DataFrame, e_c: float, extra_epochs: int, tail: int,
                 label: str) -> str:
    """The summary as the script prints it (and ``results/long_run/README.md`` quotes it)."""
    lines = [f"long run ({label}): e_c {e_c:g}, {extra_epochs} epochs past convergence; "
             f"slope over the last {tail} epochs",
             "(osc: RMS of the 1-10 Hz tracking error, mm; |tau_f|: max over joints, Nm; "
             "conv -> last epoch)",
             "  hole  conv.at  after  stayed<=e_c  above  1st.above  max_after    final"
             "  slope/ep  missed      osc [mm]  osc.Hz   |tau_f| [Nm]  sat.ep  failed"]
    for r in summary.itertuples():
        conv = str(r.converged_at) if r.converged_at else "never"
        first = str(r.first_above) if r.first_above else "-"
        lines.append(f"  {r.hole:4d}  {conv:>7}  {r.epochs_after:5d}  "
                     f"{'yes' if r.stayed_below else 'NO':>11}  {r.epochs_above:5d}  "
                     f"{first:>9}  {r.max_after:9.2f}  {r.final:7.2f}  {r.slope:+8.3f}  "
                     f"{r.missed:6d}  {r.osc_at_conv:5.2f} -> {r.osc_final:5.2f}  "
                     f"{r.osc_hz_final:6.1f}  {r.tau_f_at_conv:5.1f} -> {r.tau_f_final:5.1f}  "
                     f"{r.saturated_epochs:6d}  {'YES' if r.failed else 'no':>6}")
    return "\n".join(lines)


def check_holes(conf: CmpxConf, holes: Sequence[int]) -> None:
    """Raise :class:`cmpx.analysis.compose.OverrideError` (one line naming ``--holes``)
    when an index of ``holes`` is not one of ``conf.task.holes``."""
    from cmpx.analysis.compose import OverrideError

    if any(not 0 <= h < len(conf.task.holes) for h in holes):
        raise OverrideError(f"--holes: an index is out of range for "
                            f"{len(conf.task.holes)} holes")


README = """# Long-run behaviour: {extra} epochs past convergence

Written by `{command}` (this file included),
at holes {holes}, e_c = {e_c:g}: each hole learned from an empty database
and, after its first e_p <= e_c, {extra} epochs more (`learner.stop_at_e_c=false`).
Each CSV row: one epoch of one hole (e_p, max error, final depth, max contact
force, the RMS of the 1-10 Hz tracking error "osc", its frequency, max |tau_f|,
saturated steps); each PNG: e_p per hole (star: convergence, cross: peg not
inserted) above the oscillation. The tables the script printed:

```
{printed}
```
"""


def readme(command: str, holes: Sequence[int], e_c: float, extra_epochs: int,
           tables: Sequence[str]) -> str:
    """``results/long_run/README.md``.

    Parameters
    ----------
    command : str
        The command that wrote it.
    holes : sequence of int
    e_c : float
    extra_epochs : int
    tables : sequence of str
        :func:`format_table` of every setting, in order.

    Returns
    -------
    str
    """
    return README.format(extra=extra_epochs, holes=", ".join(map(str, holes)), e_c=e_c,
                         printed="\n".join(tables), command=command)
