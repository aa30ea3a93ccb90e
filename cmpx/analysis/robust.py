"""The robust law's long-run checks, and the filter's floor in the model of eq 18.

The checks of a law's long run, fixed before the runs: after a hole's first
e_p <= e_c, does any later epoch exceed e_c (``relapsed``)? Is e_p at the last
epoch <= 1.1 times the hole's minimum (``within_1_1``)? The floor of a law is
the median e_p of its last TAIL epochs. Added after the runs, once a TP held
fixed had shown that one noisy execution decides ``within_1_1``:
``floor_over_best_window``, the floor over the smallest median of any TAIL
consecutive epochs.

What ``experiments/robust.py`` runs and writes is in its docstring; the
in-process runs are :mod:`cmpx.analysis.robust_runs`, the README
:mod:`cmpx.analysis.robust_readme`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: Epochs of each long run, learning on past e_c.
EPOCHS = 50
#: Epochs of the floor (the median of the last TAIL).
TAIL = 10
#: The two laws: name -> Hydra overrides.
LAWS = {"robust": ["learner=robust"], "default": []}
#: The columns of a run's ``epochs.csv`` kept in ``long_run_<law>.csv``.
LONG_COLUMNS = ["hole", "epoch", "e_p", "e_c", "mean_error_mm", "max_error_mm",
                "max_contact_force_n", "final_depth_mm", "failed"]
#: One row per hole of :func:`checks`.
CHECK_COLUMNS = ["law", "hole", "converged_at", "relapsed", "first_above", "min_e_p",
                 "epoch_of_min", "e_p_50", "e_p_50_over_min", "within_1_1", "floor_median",
                 "floor_over_best_window", "tail_scatter", "max_after_convergence"]

#: The variants of the robust law's long run, beside seed 0 as configured.
OTHER_SEEDS = ("seed 1", "seed 2")
VARIANTS = {"seed 1": ["seed=1"], "seed 2": ["seed=2"],
            "seed 0, no sensor noise": ["noise.position_std=0", "noise.velocity_std=0"],
            "seed 0, position noise only": ["noise.velocity_std=0"],
            "seed 0, velocity noise only": ["noise.position_std=0"]}

#: The seeds at which the TP is held fixed after the robust law's 50 epochs.
HELD_SEEDS = (0, 1, 2)
HELD_COLUMNS = ["seed", "phase", "hole", "epoch", "e_p", "e_c"]

#: The rotation axes of the orientation channel's check.
ROT_AXES = ("rx", "ry", "rz")

#: Frequencies [rad/s] at which the model's residual is tabulated: the movement's
#: fundamental (2 pi / 4 s), mid band, and the ratio's peak region.
FLOOR_OMEGA = (2 * np.pi / 4.0, 3.0, 5.0, 8.0, 10.0, 12.0)

#: Epochs of entry.csv's summary: the last 20 (31-50).
ENTRY_TAIL = 20
#: A peak contact force above this [N] in entry.csv's summary: the peg struck the block.
STRIKE_N = 500.0


def floor_over_best_window(e_p: np.ndarray, window: int = TAIL) -> float:
    """The median e_p of the last ``window`` epochs over the smallest median of any
    ``window`` consecutive epochs.

    Parameters
    ----------
    e_p : ndarray, shape (E,)
        e_p of eq 21 per epoch [m summed over steps].
    window : int
        Epochs per median; a shorter run is one window.

    Returns
    -------
    float
        1 when the run ends at its best, above 1 by how much it has drifted up
        since. A median over epochs, so one noisy execution moves it little
        (unlike e_p(last) / min).
    """
    window = min(window, len(e_p))
    medians = pd.Series(e_p).rolling(window).median().dropna().to_numpy()
    return float(medians[-1] / medians.min())


def checks(long: pd.DataFrame, law: str) -> pd.DataFrame:
    """The per-hole checks of the module docstring.

    Parameters
    ----------
    long : DataFrame
        One row per (hole, epoch): ``hole``, ``epoch``, ``e_p``, ``e_c``.
    law : str
        Copied to the ``law`` column.

    Returns
    -------
    DataFrame
        One row per hole, columns CHECK_COLUMNS (``converged_at`` 0: never).
    """
    rows = []
    for hole, g in long.groupby("hole"):
        g = g.sort_values("epoch")
        e, epoch = g["e_p"].to_numpy(), g["epoch"].to_numpy()
        e_c = float(g["e_c"].iloc[0])
        met = np.flatnonzero(e <= e_c)
        conv = int(epoch[met[0]]) if met.size else 0
        after = e[met[0] + 1:] if met.size else np.array([])
        above = np.flatnonzero(after > e_c)
        k = int(np.argmin(e))
        rows.append({
            "law": law, "hole": int(hole), "converged_at": conv,
            "relapsed": bool(above.size) if conv else True,
            "first_above": int(epoch[met[0] + 1 + above[0]]) if above.size else 0,
            "min_e_p": float(e[k]), "epoch_of_min": int(epoch[k]), "e_p_50": float(e[-1]),
            "e_p_50_over_min": float(e[-1] / e[k]), "within_1_1": bool(e[-1] <= 1.1 * e[k]),
            "floor_median": float(np.median(e[-TAIL:])),
            "floor_over_best_window": float(floor_over_best_window(e)),
            "tail_scatter": float(e[-TAIL:].std() / e[-TAIL:].mean()),
            "max_after_convergence": float(after.max()) if after.size else float("nan")})
    return pd.DataFrame(rows, columns=CHECK_COLUMNS)


def protocols_table(robust: Path, paper: Path) -> pd.DataFrame:
    """The Fig. 5 table of both laws side by side.

    Parameters
    ----------
    robust, paper : Path
        The ``table.csv`` of ``experiments/fig5.py`` with the robust law and
        with the paper's.

    Returns
    -------
    DataFrame
        One row per bar: both laws' mean and SE epochs, converged, the paper's value.
    """
    r, p = pd.read_csv(robust), pd.read_csv(paper)
    keys = ["protocol", "generalizer", "label"]
    m = p[keys + ["mean_epochs", "se_epochs", "converged", "paper_approx"]].merge(
        r[keys + ["mean_epochs", "se_epochs", "converged"]], on=keys,
        suffixes=("_paper_law", "_robust"))
    return m[keys + ["mean_epochs_paper_law", "se_epochs_paper_law", "mean_epochs_robust",
                     "se_epochs_robust", "converged_paper_law", "converged_robust",
                     "paper_approx"]]


def floor_model(identification: dict, timestep: float = 0.001) -> pd.DataFrame:
    """What the filter leaves of the first epoch's error, in the model of eq 18.

    The fixed point of ``E_i = F r E_{i-1} + (1 - F) R/(1 + PC + PKQ)``
    (:func:`cmpx.stability.lti.configured_ratio`) relative to the first
    epoch's error ``E_1 = R/(1 + PC)`` (TP zero) is
    ``(1 - F)(1 + PC) / ((1 - F)(1 + PC) + PKQ)``; 0 for the paper's law.

    Parameters
    ----------
    identification : dict
        The robust law's ``identification.json`` of ``cmpx stability``.
    timestep : float
        The control period the filter runs at [s].

    Returns
    -------
    DataFrame
        One row per FLOOR_OMEGA [rad/s]: the filter's gain F, eq 18's ratio,
        the configured ratio and the floor over the first epoch's error.
    """
    from cmpx import stability as st
    from cmpx.qfilter import magnitude

    TF = st.TransferFunction
    P, C = (TF.from_dict(identification["plant"][k]) for k in ("plant", "controller"))
    Q = TF.from_dict(identification["q"]["ours_capped"])
    K = st.learning_gain(identification["alpha_t"], identification["beta_t"])
    g = identification["gamma_configured"]
    w = np.asarray(FLOOR_OMEGA)
    s = 1j * w
    F = magnitude(w, g["q_filter_cutoff"], g["q_filter_order"], timestep)
    one_pc = 1 + P(s) * C(s)
    floor = np.abs((1 - F) * one_pc / ((1 - F) * one_pc + P(s) * K(s) * Q(s)))
    return pd.DataFrame({"omega": w, "filter_gain": F,
                         "ratio_eq18": np.abs(st.convergence_ratio(w, P, C, K, Q)),
                         "ratio_configured": F * np.abs(st.convergence_ratio(w, P, C, K, Q)),
                         "floor_over_first_epoch": floor})


def entry_summary(entry: pd.DataFrame, e_c: float) -> pd.DataFrame:
    """Where the peg enters the hole, summed up per friction setting and hole.

    Parameters
    ----------
    entry : DataFrame
        ``entry.csv`` (:func:`cmpx.analysis.robust_runs.entry_table`).
    e_c : float
        The threshold of the long-run checks.

    Returns
    -------
    DataFrame
        Per friction setting and hole, over the last ENTRY_TAIL epochs: the
        median orientation error [mrad] and lateral error [mm] at entry, the
        smallest corner margin [mm], the epochs with the corners over the
        chamfer (margin < 0) and with a strike (peak contact force >
        STRIKE_N), and the long-run checks on these runs' e_p.
    """
    rows = []
    for (label, hole), g in entry.groupby(["friction", "hole"], sort=False):
        tail = g[g.epoch > g.epoch.max() - ENTRY_TAIL]
        chk = checks(g.assign(e_c=e_c), label).iloc[0]
        rows.append({
            "friction": label, "hole": int(hole),
            "roll_mrad": tail.roll_mrad.median(), "pitch_mrad": tail.pitch_mrad.median(),
            "yaw_mrad": tail.yaw_mrad.median(),
            "lateral_mm": np.hypot(tail.lateral_x_mm, tail.lateral_y_mm).median(),
            "corner_margin_min_mm": tail.corner_margin_mm.min(),
            "over_chamfer_epochs": int((tail.corner_margin_mm < 0).sum()),
            "strike_epochs": int((tail.max_contact_force_n > STRIKE_N).sum()),
            "relapsed": bool(chk.relapsed), "e_p_50_over_min": chk.e_p_50_over_min,
            "within_1_1": bool(chk.within_1_1), "floor_median": chk.floor_median})
    return pd.DataFrame(rows)


def variant_checks(out: Path) -> pd.DataFrame | None:
    """The checks of the robust long run as configured and in every variant.

    Parameters
    ----------
    out : Path
        The output directory: ``long_run_robust.csv`` (seed 0 as configured)
        and ``long_run_robust_variants.csv`` (a ``variant`` column).

    Returns
    -------
    DataFrame or None
        :func:`checks` of each run with a ``variant`` column; None without
        the variants' CSV.
    """
    path = out / "long_run_robust_variants.csv"
    if not path.exists():
        return None
    runs = {"seed 0 (as configured)": pd.read_csv(out / "long_run_robust.csv")}
    variants = pd.read_csv(path)
    runs.update({name: variants[variants.variant == name] for name in VARIANTS})
    return pd.concat([checks(g, "robust").assign(variant=name) for name, g in runs.items()])


def held_checks(out: Path) -> pd.DataFrame | None:
    """The checks of each phase and seed of the TP held fixed.

    Parameters
    ----------
    out : Path
        The output directory holding ``held_fixed.csv`` (HELD_COLUMNS).

    Returns
    -------
    DataFrame or None
        :func:`checks` per (seed, phase) with ``seed``, ``phase`` and
        ``max_over_min`` (the largest e_p over the smallest of the held TP;
        NaN over a learning run, where the ratio is the learning's, not the
        noise's); None without the CSV.
    """
    path = out / "held_fixed.csv"
    if not path.exists():
        return None
    rows = []
    for (seed, phase), g in pd.read_csv(path).groupby(["seed", "phase"], sort=False):
        c = checks(g, "robust" if phase == "learning" else "robust, TP held fixed").assign(
            seed=seed, phase=phase)
        e_p = g.groupby("hole")["e_p"]
        c["max_over_min"] = ((e_p.max() / e_p.min()).to_numpy() if phase == "held fixed"
                             else np.nan)
        rows.append(c)
    return pd.concat(rows)


def static_compliance(record: dict) -> float:
    """T(0) times the axis' stiffness K_p (C(0)) of an ``identification.json``.

    Parameters
    ----------
    record : dict
        An ``identification.json`` of ``cmpx stability``.

    Returns
    -------
    float
        About 1 for the arm held by the PD alone; below 1 where friction
        holds back part of the excitation.
    """
    T, C = record["plant"]["closed_loop"], record["plant"]["controller"]
    return (T["num"][-1] / T["den"][-1]) * (C["num"][-1] / C["den"][-1])
