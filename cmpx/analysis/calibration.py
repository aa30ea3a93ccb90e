"""Calibrating e_c, the convergence threshold on e_p (eq 21).

The paper's Fig. 5(a): learning from an empty database needs about five
epochs on average over the 13 holes. Learning does not depend on e_c (it only
decides when to stop), so one run of protocol (a) that never stops early
(``learner.stop_at_e_c=false``) gives every hole's e_p curve, and from the
curves follows exactly the e_c at which the mean required epochs
(:func:`cmpx.convergence.epochs_to_threshold`) come closest to the target.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cmpx.convergence import epochs_to_threshold

#: The paper's mean required epochs of protocol (a) (Section V, Fig. 5).
TARGET = 5.0


class CurvesError(ValueError):
    """An epochs.csv that cannot be calibrated on; its message is one line naming the file."""


def calibrate(curves: np.ndarray, target: float = TARGET) -> tuple[float, float, float, float]:
    """The e_c whose mean required epochs come closest to ``target``.

    Parameters
    ----------
    curves : ndarray, shape (H, E)
        e_p of eq 21 [m summed over steps] of H holes at epochs 1..E.
    target : float
        The mean required epochs wanted.

    Returns
    -------
    e_c : float
        The midpoint of [lo, hi).
    mean : float
        The mean required epochs at ``e_c``.
    lo, hi : float
        Every e_c in [lo, hi) gives the same counts; ``lo`` and ``hi`` are
        consecutive values of ``curves`` (the smaller e_c on a tie).
    """
    candidates = np.unique(curves)
    means = np.array([epochs_to_threshold(curves, c)[0].mean() for c in candidates])
    best = np.argmin(np.abs(means - target) + 1e-9 * candidates)  # ties: the smaller e_c
    lo = candidates[best]
    hi = candidates[best + 1] if best + 1 < len(candidates) else lo
    e_c = 0.5 * (lo + hi)
    return float(e_c), float(epochs_to_threshold(curves, e_c)[0].mean()), float(lo), float(hi)


def curves_from(epochs_csv: Path) -> tuple[np.ndarray, list[int], float]:
    """The e_p curves of a learn run that did not stop early.

    Parameters
    ----------
    epochs_csv : Path
        The run's ``epochs.csv``.

    Returns
    -------
    curves : ndarray, shape (H, E)
        e_p per hole and epoch.
    holes : list of int, length H
    steps : float
        Steps per execution (e_p over the mean tracking error [m]).

    Raises
    ------
    CurvesError
        When the file has no learn rows, or a hole stopped before the others.
    """
    try:
        df = pd.read_csv(epochs_csv)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise CurvesError(f"{epochs_csv}: not a readable CSV ({type(exc).__name__})") from None
    missing = [c for c in ("protocol", "hole", "epoch", "e_p", "mean_error_mm")
               if c not in df.columns]
    if missing:
        raise CurvesError(f"{epochs_csv}: missing column(s) {', '.join(missing)}")
    df = df[df["protocol"] == "learn"]
    if df.empty:
        raise CurvesError(f"{epochs_csv}: no rows of protocol learn")
    wide = df.pivot_table(index="hole", columns="epoch", values="e_p")
    if wide.isna().any().any():
        raise CurvesError(f"{epochs_csv}: some hole stopped early; "
                          "run with learner.stop_at_e_c=false")
    steps = float((df["e_p"] / (df["mean_error_mm"] / 1e3)).median())
    return wide.to_numpy(), list(wide.index), steps


def format_calibration(curves: np.ndarray, holes: list[int], steps: float,
                       frozen: float) -> str:
    """What ``experiments/calibrate_e_c.py`` prints: the calibrated e_c, the interval
    of e_c that gives the same counts, the counts, and whether ``frozen`` lies in it.

    Parameters
    ----------
    curves : ndarray, shape (H, E)
        :func:`curves_from`'s e_p curves.
    holes : list of int
        Their holes.
    steps : float
        Steps of one execution.
    frozen : float
        The config's e_c.

    Returns
    -------
    str
    """
    from cmpx.convergence import epochs_to_threshold

    e_c, mean, lo, hi = calibrate(curves)
    counts, _ = epochs_to_threshold(curves, e_c)
    inside = lo <= frozen < hi
    return "\n".join([
        f"e_c = {e_c:.4f} (any value in [{lo:.4f}, {hi:.4f}) gives the same counts)",
        f"mean epochs at e_c: {mean:.2f} over {len(holes)} holes; per hole: "
        f"{dict(zip(holes, counts.tolist(), strict=True))}",
        f"e_p is summed over {steps:.0f} steps: e_c is a mean tracking error of "
        f"{1e3 * e_c / steps:.2f} mm",
        f"the config's e_c = {frozen:g} {'lies' if inside else 'does NOT lie'} in "
        f"[{lo:.4f}, {hi:.4f})"])
