"""Learning past e_c, recorded epoch by epoch.

With ``learner.stop_at_e_c=false`` every hole learns on to ``learner.max_epochs``
(learning does not depend on e_c, which only decides when to stop), so one run
gives each hole's whole e_p curve (eq 21), and the required epochs at any e_c
follow from the curve (:func:`cmpx.convergence.epochs_to_threshold`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from cmpx.config import CmpxConf
from cmpx.execution import LearningGains
from cmpx.learner import EpochReport, HoleResult, Setup, learn_holes
from cmpx.protocols import selected_holes, zeros

#: One row per (hole, epoch): what :func:`learn_curves` records of an execution.
CURVE_COLUMNS = ["case", "hole", "epoch", "e_p", "max_error_mm", "final_depth_mm",
                 "max_contact_force_n", "osc_mm", "osc_hz", "tau_f_max_nm", "saturated_steps",
                 "failed"]
#: The band of the oscillation measure [Hz]: above the movement's own content
#: (a 2 s approach, a 1.5 s descent), below the 100 Hz log's Nyquist.
OSC_BAND = (1.0, 10.0)


def detrend(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``e`` less its least-squares straight line in ``t``.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times [s] (or indices).
    e : ndarray, shape (K, ...)
        The signal.

    Returns
    -------
    ndarray, shape (K, ...)
    """
    A = np.stack([np.ones_like(t, dtype=float), t], axis=1)
    flat = e.reshape(len(t), -1)
    coef, *_ = np.linalg.lstsq(A, flat, rcond=None)
    return (flat - A @ coef).reshape(e.shape)


def oscillation(t: np.ndarray, e: np.ndarray, band=OSC_BAND) -> tuple[float, float]:
    """RMS amplitude and peak frequency of the tracking error within ``band``.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Uniform sample times [s].
    e : ndarray, shape (K, 3)
        The tracking error [m].
    band : (float, float)
        [Hz].

    Returns
    -------
    rms : float
        [m], the band's share of the mean square (Parseval) summed over x, y, z,
        after a linear trend is removed; NaN when fewer than 4 samples or no
        frequency falls in the band.
    peak : float
        [Hz], the frequency of the band's largest power.
    """
    if len(t) < 4:
        return float("nan"), float("nan")
    dt = float(t[1] - t[0])
    spec = np.fft.rfft(detrend(t, e), axis=0)
    f = np.fft.rfftfreq(len(t), dt)
    keep = (f >= band[0]) & (f <= band[1])
    if not keep.any():
        return float("nan"), float("nan")
    power = (np.abs(spec) ** 2).sum(axis=1) * 2 / len(t) ** 2
    rms = float(np.sqrt(power[keep].sum()))
    return rms, float(f[keep][np.argmax(power[keep])])


def execution_rows(report: EpochReport, cases: Sequence[int]) -> list[dict]:
    """One row (columns CURVE_COLUMNS) per simulation of one epoch.

    Parameters
    ----------
    report : EpochReport
        The epoch, as :func:`cmpx.learner.learn_holes` reports it.
    cases : sequence of int, shape (B,)
        The position of each simulation in the list of holes learned.

    Returns
    -------
    list of dict
        e_p (eq 21) [m summed over steps]; the execution's max tracking error,
        final depth below the hole's top (about ``task.insertion_depth`` when
        the peg went in, ~0 when it sat on the surface) [mm] and max contact
        force [N]; ``osc_mm``, ``osc_hz``, the 1-10 Hz part of the tracking
        error (:func:`oscillation`); ``tau_f_max_nm``, the largest |tau_f| of
        any joint (the TP's size); torque-limited steps; failed.
    """
    ex = report.execution
    rows = []
    for b, hole in enumerate(report.holes):
        osc, hz = oscillation(ex.log["t"][b], ex.log["e"][b])
        rows.append({"case": int(cases[b]), "hole": int(hole), "epoch": int(report.epochs[b]),
                     "e_p": float(ex.e_p[b]),
                     "max_error_mm": 1e3 * float(ex.max_error[b]),
                     "final_depth_mm": 1e3 * float(ex.final_depth[b]),
                     "max_contact_force_n": float(ex.max_contact_force[b]),
                     "osc_mm": 1e3 * osc, "osc_hz": hz,
                     "tau_f_max_nm": float(np.abs(ex.log["tau_f"][b]).max()),
                     "saturated_steps": int(ex.saturated_steps[b]),
                     "failed": bool(ex.failed[b])})
    return rows


def learn_curves(conf: CmpxConf, holes: Sequence[int] | None = None,
                 learning: LearningGains | None = None,
                 on_epoch=None) -> tuple[pd.DataFrame, list[HoleResult]]:
    """Learn ``holes`` from zero TPs (protocol (a)) in one batch and record every epoch.

    Parameters
    ----------
    conf : CmpxConf
        The run's config; with ``learner.stop_at_e_c`` false every hole runs
        ``learner.max_epochs`` epochs (unless its simulation fails).
    holes : sequence of int, optional
        Indices into ``task.holes`` (may repeat, e.g. with ``learning``);
        default ``task.only`` or every hole.
    learning : LearningGains, optional
        Per-hole gains of eq 15 (arrays of shape (len(holes), 1)); default the
        config's.
    on_epoch : callable, optional
        Also called with every :class:`~cmpx.learner.EpochReport`.

    Returns
    -------
    curves : DataFrame
        One row per (case, epoch), columns CURVE_COLUMNS, sorted by case and
        epoch; ``case`` is the position in ``holes``.
    results : list of HoleResult
        In the order of ``holes``.
    """
    setup = Setup.from_conf(conf)
    holes = selected_holes(setup) if holes is None else list(holes)
    rows: list[dict] = []

    def record(report: EpochReport) -> None:
        rows.extend(execution_rows(report, report.index))
        if on_epoch is not None:
            on_epoch(report)

    results = learn_holes(setup, holes, zeros(setup, len(holes)), "zero", on_epoch=record,
                          learning=learning)
    df = pd.DataFrame(rows, columns=CURVE_COLUMNS)
    return df.sort_values(["case", "epoch"], kind="stable").reset_index(drop=True), results
