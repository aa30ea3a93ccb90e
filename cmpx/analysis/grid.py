"""Does gamma < 1 (eq 19) predict which learning gains keep converging?

On a grid of (alpha_t, beta_t) the learner runs a fixed number of epochs at a
few holes without stopping (``learner.stop_at_e_c=false``), every grid point
and hole in one batch (eq 15's gains per simulation), from an empty database.
For each variant of the regression gamma of eq 19 is computed with P
identified on the simulated robot and Q identified from that variant of the
regression (:mod:`cmpx.stability`).

Outcome of a hole, from its e_p curve: ``diverged``, a simulation failed or
e_p at the last epoch >= e_p at the first; ``growing``, e_p at the last epoch
> GROWING x its minimum (it fell, then rose again); ``converging`` otherwise.
A grid point's outcome is the worst over its holes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from cmpx.analysis.compose import compose_conf
from cmpx.analysis.curves import detrend, learn_curves
from cmpx.config import CmpxConf
from cmpx.execution import LearningGains

#: name -> Hydra overrides of the regression's variants.
VARIANTS = {"capped": ["learner.max_covariance=1.0"],
            "uncapped": ["learner.max_covariance=null"]}
GROWING = 1.25  # e_p(last) / min e_p above this: growing
TAIL = 5  # epochs of the late growth factor
EARLY = 5  # epochs of the early decay factor
ORDER = {"converging": 0, "growing": 1, "diverged": 2}
#: The rate of the error log the dominant frequency is taken from [Hz].
LOG_RATE_HZ = 200
#: One row per (variant, grid point, hole, epoch) of ``grid_epochs.csv``.
EPOCH_COLUMNS = ["variant", "alpha_t", "beta_t", "hole", "epoch", "e_p", "saturated_steps",
                 "failed"]


def classify(e_p: np.ndarray, failed: bool) -> str:
    """A hole's outcome (see the module's docstring).

    Parameters
    ----------
    e_p : ndarray, shape (E,)
        e_p of eq 21 per epoch [m summed over steps]; NaN after a failure.
    failed : bool
        A simulation of the hole failed.

    Returns
    -------
    str
        ``converging``, ``growing`` or ``diverged``.
    """
    if failed or not np.all(np.isfinite(e_p)) or e_p[-1] >= e_p[0]:
        return "diverged"
    return "growing" if e_p[-1] > GROWING * e_p.min() else "converging"


def growth_factor(e_p: np.ndarray, tail: int = TAIL) -> float:
    """The late growth factor of e_p per epoch.

    Parameters
    ----------
    e_p : ndarray, shape (E,)
    tail : int
        The last epochs fitted.

    Returns
    -------
    float
        exp of the least-squares slope of log e_p over the last ``tail``
        epochs: a mode that grows by gamma per epoch and dominates the error
        gives about gamma; NaN with fewer than 2 epochs.
    """
    y = np.log(np.maximum(e_p[-tail:], 1e-12))
    return float(np.exp(np.polyfit(np.arange(len(y)), y, 1)[0])) if len(y) > 1 else np.nan


def decay_early(e_p: np.ndarray, epochs: int = EARLY) -> float:
    """The early decay factor of e_p per epoch.

    Parameters
    ----------
    e_p : ndarray, shape (E,)
    epochs : int
        The first epochs taken.

    Returns
    -------
    float
        The geometric-mean factor per epoch by which e_p falls over the first
        ``epochs`` (compared with |E_i / E_{i-1}| of eq 18); NaN with fewer than 2.
    """
    n = min(epochs, len(e_p))
    return float((e_p[n - 1] / e_p[0]) ** (1.0 / (n - 1))) if n > 1 else np.nan


def dominant_frequency(e: np.ndarray, dt: float, band=(1.0, 60.0)) -> float:
    """The largest spectral peak of a tracking error.

    Parameters
    ----------
    e : ndarray, shape (K, 3)
        The error [m] at uniform steps ``dt`` [s].
    band : (float, float)
        [rad/s].

    Returns
    -------
    float
        [rad/s] of the peak of the Hann-windowed, detrended power within ``band``.
    """
    x = detrend(np.arange(len(e), dtype=float), e)
    spec = (np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)) ** 2).sum(axis=1)
    w = 2 * np.pi * np.fft.rfftfreq(len(x), dt)
    keep = (w >= band[0]) & (w <= band[1])
    return float(w[keep][np.argmax(spec[keep])])


def simulate(overrides: Sequence[str], grid: Sequence[tuple[float, float]],
             holes: Sequence[int], epochs: int, variant: str) -> tuple[pd.DataFrame, dict]:
    """Learn every (grid point, hole) for ``epochs`` epochs in one batch.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides of ``cmpx learn`` (the variant's included).
    grid : sequence of (alpha_t, beta_t)
    holes : sequence of int
    epochs : int
    variant : str
        Written in the ``variant`` column.

    Returns
    -------
    curves : DataFrame
        One row per (grid point, hole, epoch), columns EPOCH_COLUMNS, epoch by
        epoch; e_p NaN from a failed execution on.
    freq : dict
        (alpha_t, beta_t, hole) -> the dominant frequency [rad/s] of the
        tracking error in the last epoch.
    """
    conf = compose_conf([*overrides, "learner.stop_at_e_c=false", f"learner.max_epochs={epochs}",
                         f"log.rate_hz={LOG_RATE_HZ}"])
    cases = [(float(a), float(b), int(h)) for (a, b) in grid for h in holes]
    gains = LearningGains(np.array([c[0] for c in cases])[:, None],
                          np.array([c[1] for c in cases])[:, None])
    last: dict[int, np.ndarray] = {}

    def keep_error(report) -> None:
        for b, k in enumerate(report.index):
            last[int(k)] = report.execution.log["e"][b]

    df, _ = learn_curves(conf, [c[2] for c in cases], learning=gains, on_epoch=keep_error)
    full = pd.MultiIndex.from_product([range(len(cases)), range(1, epochs + 1)],
                                      names=["case", "epoch"])
    df = df.set_index(["case", "epoch"]).reindex(full).reset_index()
    df["failed"] = df.groupby("case")["failed"].transform(
        lambda f: f.fillna(True).astype(bool).cummax())
    df.loc[df["failed"], "e_p"] = np.nan
    df["saturated_steps"] = df["saturated_steps"].fillna(0).astype(int)
    df["variant"] = variant
    df["alpha_t"] = df["case"].map(lambda k: cases[k][0])
    df["beta_t"] = df["case"].map(lambda k: cases[k][1])
    df["hole"] = df["case"].map(lambda k: cases[k][2])
    df = df.sort_values(["epoch", "case"], kind="stable").reset_index(drop=True)
    dt = conf.robot.timestep * max(1, int(round(1.0 / (conf.log.rate_hz * conf.robot.timestep))))
    freq = {cases[k]: dominant_frequency(e, dt) for k, e in last.items()}
    return df[EPOCH_COLUMNS], freq


def margins_for(confs: dict[str, CmpxConf], grid: Sequence[tuple[float, float]]) -> dict:
    """gamma of eq 19 and the ratio of eq 18 at the movement's fundamental.

    Parameters
    ----------
    confs : dict of str to CmpxConf
        The config of each variant.
    grid : sequence of (alpha_t, beta_t)

    Returns
    -------
    dict
        (variant, alpha_t, beta_t) -> (Margin, |ratio| at 2 pi / duration, the
        slowest content of one epoch's error).
    """
    from cmpx import stability as st

    out = {}
    for variant, conf in confs.items():
        P, C, _ = st.plant_for(conf)
        settings = st.RegressionSettings.from_conf(conf)
        Q, _ = st.regression_for(settings, conf.stability.bandwidth)
        band = (conf.stability.band_low, conf.stability.band_high)
        w_low = np.array([2 * np.pi / settings.duration])
        for a, b in grid:
            K = st.learning_gain(a, b)
            out[(variant, a, b)] = (st.gamma(P, C, K, Q, band),
                                    float(np.abs(st.convergence_ratio(w_low, P, C, K, Q))[0]))
    return out


def summarize(curves: pd.DataFrame, freq: dict, margins: dict) -> tuple[pd.DataFrame,
                                                                       pd.DataFrame]:
    """The grid's tables.

    Parameters
    ----------
    curves : DataFrame
        Rows of :func:`simulate` of one variant.
    freq : dict
        (alpha_t, beta_t, hole) -> dominant frequency [rad/s].
    margins : dict
        As :func:`margins_for` returns.

    Returns
    -------
    grid : DataFrame
        One row per grid point (``grid.csv``).
    holes : DataFrame
        One row per grid point and hole (``grid_holes.csv``).
    """
    rows, per_hole = [], []
    for (variant, a, b), g in curves.groupby(["variant", "alpha_t", "beta_t"], sort=False):
        outcomes, rebounds, growth, omegas, decays = [], [], [], [], []
        for h, gh in g.groupby("hole"):
            e = gh.sort_values("epoch")["e_p"].to_numpy()
            fail = bool(gh["failed"].any())
            outcomes.append(classify(e, fail))
            rebounds.append(np.inf if fail else float(e[-1] / np.nanmin(e)))
            growth.append(np.nan if fail else growth_factor(e))
            omegas.append(freq.get((a, b, h), np.nan) if freq else np.nan)
            decays.append(decay_early(e))
            per_hole.append({"variant": variant, "alpha_t": a, "beta_t": b, "hole": h,
                             "outcome": outcomes[-1], "rebound": rebounds[-1],
                             "growth_late": growth[-1], "decay_early": decays[-1],
                             "omega_error": omegas[-1]})
        m, ratio_low = margins[(variant, a, b)]
        worst = max(outcomes, key=ORDER.get)
        e_all = g.groupby("epoch")["e_p"].mean()
        rows.append({
            "variant": variant, "alpha_t": a, "beta_t": b, "gamma": m.gamma,
            "omega_peak": m.omega_peak, "epoch_loop_stable": m.epoch_loop_stable,
            "predicted": "converging" if m.converges else "not guaranteed",
            "outcome": worst, "holes_converging": outcomes.count("converging"),
            "holes": len(outcomes),
            "e_p_first": float(e_all.iloc[0]), "e_p_min": float(e_all.min()),
            "epoch_min": int(e_all.idxmin()), "e_p_last": float(e_all.iloc[-1]),
            "rebound_max": float(np.max(rebounds)),
            "growth_late_median": float(np.nanmedian(growth)) if np.any(np.isfinite(growth))
            else np.nan,
            "omega_error_median": float(np.nanmedian(omegas)) if freq else np.nan,
            "ratio_movement": ratio_low,
            "decay_early_median": float(np.nanmedian(decays)),
            "saturated_steps": int(g["saturated_steps"].sum()),
            "failed_holes": int(g.groupby("hole")["failed"].any().sum()),
        })
    return pd.DataFrame(rows), pd.DataFrame(per_hole)


def threshold_scores(summary: pd.DataFrame) -> list[dict]:
    """Per variant: how well gamma < 1 (and the best threshold) predicts ``converging``.

    Parameters
    ----------
    summary : DataFrame
        Rows of :func:`summarize`'s grid table.

    Returns
    -------
    list of dict
        variant, points, below_one (gamma < 1), converging, hit (fraction right
        of "gamma < 1 <=> converging"), best_threshold (the smallest of the
        grid's gammas t for which "gamma <= t <=> converging" is right most
        often; -inf when calling every point failing does best), best_hit (that fraction), spearman
        (:func:`scipy.stats.spearmanr` of gamma against rebound_max, inf as
        1e6; NaN when either is constant), and the gamma ranges (min, max) of
        the converging and the other points (NaN when there are none).
    """
    from scipy import stats

    out = []
    for variant, s in summary.groupby("variant", sort=False):
        conv = s["outcome"] == "converging"
        hit = float(((s["gamma"] < 1) == conv).mean())
        rebound = s["rebound_max"].replace(np.inf, 1e6)
        rho = (stats.spearmanr(s["gamma"], rebound).statistic  # undefined when constant
               if s["gamma"].nunique() > 1 and rebound.nunique() > 1 else np.nan)
        # The rule "converging when gamma <= t" for t over the grid's gammas (-inf:
        # every point failing); the first best, so the smallest t of those that do best.
        best = max(((float(np.mean((s["gamma"] <= g) == conv)), float(g))
                    for g in np.r_[-np.inf, np.unique(s["gamma"])]), key=lambda x: x[0])
        out.append({"variant": variant, "points": len(s), "below_one": int((s["gamma"] < 1).sum()),
                    "converging": int(conv.sum()), "hit": hit, "best_threshold": float(best[1]),
                    "best_hit": best[0], "spearman": float(rho),
                    "gamma_converging": (float(s.loc[conv, "gamma"].min()),
                                         float(s.loc[conv, "gamma"].max())),
                    "gamma_other": (float(s.loc[~conv, "gamma"].min()),
                                    float(s.loc[~conv, "gamma"].max()))})
    return out


def learn_grid(overrides: dict[str, list[str]], confs: dict[str, CmpxConf],
               grid: Sequence[tuple[float, float]], holes: Sequence[int],
               epochs: int) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """The learner and gamma at every grid point, for each variant of the regression.

    Parameters
    ----------
    overrides : dict of str to list of str
        variant -> its Hydra overrides of ``cmpx learn``.
    confs : dict of str to CmpxConf
        variant -> those overrides composed.
    grid : sequence of (alpha_t, beta_t)
    holes : sequence of int
    epochs : int

    Returns
    -------
    summary, holes, curves : DataFrame
        ``grid.csv``, ``grid_holes.csv`` and ``grid_epochs.csv``
        (:func:`summarize`, :func:`simulate`), the variants one after the other.
    """
    margins = margins_for(confs, grid)
    parts, all_curves = [], []
    for variant in confs:
        frames, freq = simulate(overrides[variant], grid, holes, epochs, variant)
        all_curves.append(frames)
        parts.append(summarize(frames, freq, margins))
    return (pd.concat([p[0] for p in parts], ignore_index=True),
            pd.concat([p[1] for p in parts], ignore_index=True),
            pd.concat(all_curves, ignore_index=True))
