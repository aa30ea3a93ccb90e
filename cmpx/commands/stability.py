"""``cmpx stability``: the stability check of Section III-C (eqs 18-20, Fig. 1).

Identifies P on the simulated robot and Q from our recursive regression (with
and without the covariance cap, and with the paper's own settings), prints
gamma of eq 19 for the configured gains (learner.alpha_t, beta_t) with each Q
(the paper's eq 20 and ours), and writes into the run directory:

* ``fig1.png`` -- |(1 + PC)/(1 + PC + PKQ)| in dB vs omega, one curve per Q,
  the 0 dB line and the band Omega shaded (the paper's Fig. 1);
* ``stability.csv`` -- omega [rad/s] and the ratio's magnitude per Q, and
  ``ratio_configured``: that of the law the config selects (our Q at the
  configured learner settings; for the robust law times the Q-filter's gain,
  :func:`cmpx.stability.lti.configured_ratio`);
* ``q_bode.csv``, ``q_bode.png`` -- |Q| and its phase, eq 20 beside ours;
* ``plant.png`` -- the identified closed loop T = P/(1 + PC) against the
  measured frequency response, and its held-out validation in time;
* ``identification.json`` -- every coefficient, fit and gamma,
  ``gamma_configured`` (gamma of ``ratio_configured``), ``q_filter_design``
  (the cutoff :func:`cmpx.stability.design.design_cutoff` gives for the
  configured filter order) and under ``cache`` the keys of P and of the
  configuration's own Q with their models.

P and every Q identified are cached in the user cache directory
(:mod:`cmpx.stability.store`), where ``cmpx learn``, ``loo`` and ``expand``
read the check for their gains; they never identify.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx import stability as st  # noqa: E402
from cmpx.config import CmpxConf  # noqa: E402
from cmpx.output.atomic import atomic_open, atomic_write  # noqa: E402

#: The paper's reported fit of eq 20 [%].
PAPER_Q_FIT = 98.8


def q_variants(conf: CmpxConf) -> dict[str, tuple[str, st.RegressionSettings | None]]:
    """The Qs compared.

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    dict
        name -> (label, settings); settings None: the paper's eq 20 itself.
    """
    cap = conf.learner.max_covariance if conf.learner.max_covariance is not None else 1.0
    return {
        "paper_eq20": ("paper, eq 20", None),
        "ours_capped": (f"ours, P capped at {cap:g}", st.RegressionSettings.from_conf(
            conf, max_covariance=cap)),
        "ours_uncapped": ("ours, eq 14 as printed (no cap)", st.RegressionSettings.from_conf(
            conf, max_covariance=None)),
        "ours_paper_settings": ("ours at the paper's d = 1, no cap",
                                st.RegressionSettings.from_conf(conf, kernel_width=1.0,
                                                                max_covariance=None)),
    }


@dataclass
class StabilityReport:
    """What ``cmpx stability`` found: the identified models and eq 19 at the config's gains.

    Attributes
    ----------
    conf : CmpxConf
        The config checked.
    plant : PlantIdentification
        P, C and T = P/(1 + PC) identified on the simulated robot.
    qs : dict
        name -> (label, Fit or None, Q): every Q compared (:func:`q_variants`;
        Fit None for the paper's eq 20).
    own_fit : Fit
        Q at the configuration's own learner settings (cached for the
        learning commands).
    channel : (str, float, str, float)
        The names and values of the axis' two learning gains (alpha_t, beta_t
        or alpha_r, beta_r).
    law : str
        The configured law's name.
    filter_gain : callable or None
        The Q-filter's gain over omega [rad/s], None for the paper's law.
    w_plot : ndarray, shape (m,)
        The frequencies of ``stability.csv`` [rad/s].
    ratios : dict of str to ndarray, shape (m,)
        |ratio of eq 18| per Q over ``w_plot``.
    margins : dict of str to Margin
        gamma of eq 19 per Q.
    configured : Margin
        gamma of the configured law (our Q, times the filter's gain).
    ratio_configured : ndarray, shape (m,)
        The configured law's |ratio| over ``w_plot``.
    design : CutoffDesign
        The Q-filter cutoff the design rule gives.
    w_meas : ndarray, shape (k,)
        The in-band frequencies of T's measured response (Welch) [rad/s].
    measured : dict of str to ndarray, shape (k,)
        |ratio| per Q with T measured (no model).
    measured_configured : ndarray, shape (k,)
        The configured law's |ratio| with T measured.
    cached : list of Path or None
        The cache files written (None where the cache was not writable).
    """

    conf: CmpxConf
    plant: st.PlantIdentification
    qs: dict
    own_fit: st.Fit
    channel: tuple[str, float, str, float]
    law: str
    filter_gain: object
    w_plot: np.ndarray
    ratios: dict
    margins: dict
    configured: st.Margin
    ratio_configured: np.ndarray
    design: object
    w_meas: np.ndarray
    measured: dict
    measured_configured: np.ndarray
    cached: list


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Identify P and Q, evaluate eq 19, write the outputs and cache P and Q.

    Parameters
    ----------
    conf : CmpxConf
    out_dir : pathlib.Path
        The run directory.
    """
    out_dir = Path(out_dir)
    start = time.perf_counter()
    report = compute(conf)
    write(report, out_dir)
    wall = time.perf_counter() - start
    print(format(report))
    print(f"wall time {wall:.1f} s; outputs in {out_dir}")


def compute(conf: CmpxConf) -> StabilityReport:
    """Identify P and every Q, and evaluate eqs 18-19 with each (caching P and Q).

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    StabilityReport
    """
    sc = conf.stability
    band = (sc.band_low, sc.band_high)
    alpha, beta, (a_name, b_name) = st.channel_gains(conf)
    K = st.learning_gain(alpha, beta)
    plant = st.identify_plant(conf)
    cached = [st.store_plant(plant)]
    P, C = plant.plant, plant.controller
    qs, own_fit = _regressions(conf, cached)
    Q_own, F = own_fit.tf, st.filter_gain(conf)
    w_plot = np.logspace(np.log10(band[0]), np.log10(max(10 * band[1], 500.0)), 1500)
    # The same ratio with T measured without a model (Welch), at its frequencies in the band.
    w_meas, T_meas = plant.measured_response()
    in_band = (w_meas >= band[0]) & (w_meas <= band[1])
    w_meas, T_meas = w_meas[in_band], T_meas[in_band]
    return StabilityReport(
        conf=conf, plant=plant, qs=qs, own_fit=own_fit, channel=(a_name, alpha, b_name, beta),
        law=st.law_name(conf) or "the paper's law", filter_gain=F, w_plot=w_plot,
        ratios={name: np.abs(st.convergence_ratio(w_plot, P, C, K, Q))
                for name, (_, _, Q) in qs.items()},
        margins={name: st.gamma(P, C, K, Q, band) for name, (_, _, Q) in qs.items()},
        configured=st.gamma(P, C, K, Q_own, band, filter_gain=F),
        ratio_configured=np.abs(st.configured_ratio(w_plot, P, C, K, Q_own, F)),
        design=st.design_cutoff(P, C, K, Q_own, band, conf.learner.q_filter_order,
                                conf.robot.timestep),
        w_meas=w_meas,
        measured={name: np.abs(st.ratio_from_closed_loop(T_meas, w_meas, K, Q))
                  for name, (_, _, Q) in qs.items()},
        measured_configured=np.abs(st.ratio_from_closed_loop(T_meas, w_meas, K, Q_own)
                                   * (1.0 if F is None else F(w_meas))),
        cached=cached)


def _regressions(conf: CmpxConf, cached: list) -> tuple[dict, st.Fit]:
    """Every Q of :func:`q_variants` identified (and cached, appended to ``cached``).

    Returns
    -------
    qs : dict
        name -> (label, Fit or None, Q).
    own_fit : Fit
        Q at the configuration's own settings.
    """
    bandwidth = conf.stability.bandwidth
    qs: dict[str, tuple[str, st.Fit | None, st.TransferFunction]] = {}
    own = st.RegressionSettings.from_conf(conf)
    own_fit = None  # Q at the configuration's own settings, for the cache
    for name, (label, settings) in q_variants(conf).items():
        if settings is None:
            qs[name] = (label, None, st.PAPER_Q)
        else:
            fit = st.identify_regression(settings, bandwidth)
            cached.append(st.store_regression(settings, bandwidth, st.SIGNAL_SEED, fit))
            qs[name] = (label, fit, fit.tf)
            own_fit = fit if settings == own else own_fit
    if own_fit is None:  # the configured learner is none of the variants compared
        own_fit = st.identify_regression(own, bandwidth)
        cached.append(st.store_regression(own, bandwidth, st.SIGNAL_SEED, own_fit))
    return qs, own_fit


def format(report: StabilityReport) -> str:
    """The text ``cmpx stability`` prints: the models, every Q, gamma with each.

    Parameters
    ----------
    report : StabilityReport

    Returns
    -------
    str
        Lines joined by newlines, without the wall-time line.
    """
    return "\n".join([*_format_models(report), *_format_gammas(report)])


def _format_models(report: StabilityReport) -> list[str]:
    """The printed lines on P and on every Q."""
    conf, plant, qs = report.conf, report.plant, report.qs
    sc, lc = conf.stability, conf.learner
    P, C, T = plant.plant, plant.controller, plant.closed_loop
    rotational = st.is_rotational(sc.axis)
    unit = ("rad/Nm", "kg m^2", "Nm/rad") if rotational else ("m/N", "kg", "N/m")
    lines = [
        f"P identified on the simulated robot {'about' if rotational else 'along'} "
        f"{plant.axis} at the start pose ({plant.seconds:.1f} s): "
        f"Lambda_{plant.axis}{plant.axis} = {plant.task_inertia:.4g} {unit[1]}, "
        f"C = {C.num[1]:g} + {C.num[0]:.2f} s [{unit[2]}]",
        f"  T = P/(1+PC) = {T.tf}   fit {T.fit_estimation:.1f} % (estimation), "
        f"{T.fit_validation:.1f} % (held out)",
        f"  P = {P}   poles {_roots(P.poles)}",
        f"\nQ, the recursive regression (N = {lc.n_kernels}, lambda = {lc.forgetting:g}, "
        f"movement {st.RegressionSettings.from_conf(conf).duration:g} s; ours driven by "
        f"noise up to {sc.bandwidth:g} rad/s)",
        f"  {'Q':<36} {'fit est/val %':>14} {'DC':>7}  coefficients"]
    for label, fit, Q in qs.values():
        fits = (f"{PAPER_Q_FIT:.1f} (paper)" if fit is None
                else f"{fit.fit_estimation:.1f} / {fit.fit_validation:.1f}")
        lines.append(f"  {label:<36} {fits:>14} {Q.dc_gain:7.2f}  {Q}")
    w_show = np.array([0.5, 1.0, 3.0, 10.0, 30.0])
    lines.append("  |Q| [dB] at " + ", ".join(f"{w:g}" for w in w_show) + " rad/s:")
    for label, _, Q in qs.values():
        mags = 20 * np.log10(np.abs(Q.freqresp(w_show)))
        lines.append(f"    {label:<34} " + "  ".join(f"{m:6.1f}" for m in mags))
    return lines


def _format_gammas(report: StabilityReport) -> list[str]:
    """The printed lines on gamma of eq 19, the configured law, the design and the cache."""
    sc = report.conf.stability
    band = (sc.band_low, sc.band_high)
    a_name, alpha, b_name, beta = report.channel
    w_meas, measured = report.w_meas, report.measured
    lines = [f"\ngamma of eq 19 over {band[0]:g}-{band[1]:g} rad/s for {a_name} = {alpha:g}, "
             f"{b_name} = {beta:g} (K = {alpha:g} + {beta:g} s); last column: the "
             "same with T measured (Welch), no model:"]
    for name, (label, _, _) in report.qs.items():
        m = report.margins[name]
        verdict = "met" if m.converges else "NOT met"
        loop = "" if m.epoch_loop_stable else ", loop within an epoch UNSTABLE"
        k = int(np.argmax(measured[name]))
        lines.append(f"  {label:<36} gamma = {m.gamma:.3f} at {m.omega_peak:5.1f} rad/s: "
                     f"criterion {verdict}{loop}   [measured T: {measured[name][k]:.3f} at "
                     f"{w_meas[k]:.1f} rad/s]")
    configured, design, mc = report.configured, report.design, report.measured_configured
    verdict = "met" if configured.converges else "NOT met"
    lines += [
        f"\nthe configured law ({report.law}), our Q at the configured settings: gamma = "
        f"{configured.gamma:.3f} at {configured.omega_peak:.1f} rad/s: criterion {verdict}"
        f"   [measured T: {mc.max():.3f} at {w_meas[np.argmax(mc)]:.1f} rad/s]",
        f"Q-filter design (cmpx.stability.design, order {design.order}, target "
        f"{design.target:g}): cutoff {design.cutoff:.4g} rad/s, binding at "
        f"{design.omega_binding:.3g} rad/s where eq 18's ratio is {design.ratio_at_binding:.3f}"]
    if all(path is not None for path in report.cached):
        lines.append(f"\nP and Q cached in {report.cached[0].parent} (plant "
                     f"{report.plant.fingerprint}): `cmpx learn`, `loo` and `expand` with "
                     "these settings read the check there")
    return lines


def write(report: StabilityReport, out_dir: Path) -> None:
    """``stability.csv``, ``fig1.png``, ``q_bode.*``, ``plant.png`` and
    ``identification.json`` into ``out_dir`` (made if missing).

    Parameters
    ----------
    report : StabilityReport
    out_dir : pathlib.Path
        The run directory.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r = report
    band = (r.conf.stability.band_low, r.conf.stability.band_high)
    atomic_write(out_dir / "stability.csv", pd.DataFrame(
        {"omega": r.w_plot, **{f"ratio_{n}": v for n, v in r.ratios.items()},
         "ratio_configured": r.ratio_configured}).to_csv(index=False, float_format="%.6g"))
    _fig1(out_dir / "fig1.png", r.w_plot, r.ratios, r.margins, r.qs, band, r.channel,
          (r.w_meas, r.measured),
          None if r.filter_gain is None else (r.ratio_configured, r.configured, r.law))
    _q_bode(out_dir, r.qs)
    _plant_figure(out_dir / "plant.png", r.plant)
    atomic_write(out_dir / "identification.json", json.dumps(record(r), indent=2))


def record(report: StabilityReport) -> dict:
    """``identification.json``: every coefficient, fit and gamma, and the cache's keys.

    Parameters
    ----------
    report : StabilityReport

    Returns
    -------
    dict
        JSON-ready.
    """
    r, lc, sc = report, report.conf.learner, report.conf.stability
    plant, w_meas = r.plant, r.w_meas
    a_name, alpha, b_name, beta = r.channel
    own = st.RegressionSettings.from_conf(r.conf)
    return {
        "band": [sc.band_low, sc.band_high], "alpha_t": lc.alpha_t, "beta_t": lc.beta_t,
        "alpha_r": lc.alpha_r, "beta_r": lc.beta_r, "axis": sc.axis,
        "channel_gains": {a_name: alpha, b_name: beta},
        "plant": plant.to_dict(),
        "q": {name: {"label": label, **(fit.to_dict() if fit is not None else {
            **Q.to_dict(), "fit_estimation": PAPER_Q_FIT, "dc_gain": Q.dc_gain})}
            for name, (label, fit, Q) in r.qs.items()},
        "gamma": {name: {"gamma": m.gamma, "omega_peak": m.omega_peak,
                         "epoch_loop_stable": m.epoch_loop_stable,
                         "gamma_measured_T": float(r.measured[name].max()),
                         "omega_peak_measured_T": float(w_meas[np.argmax(r.measured[name])])}
                  for name, m in r.margins.items()},
        "gamma_configured": {
            "gamma": r.configured.gamma, "omega_peak": r.configured.omega_peak,
            "epoch_loop_stable": r.configured.epoch_loop_stable, "law": r.law,
            "q_filter_cutoff": lc.q_filter_cutoff, "q_filter_order": lc.q_filter_order,
            "gamma_measured_T": float(r.measured_configured.max()),
            "omega_peak_measured_T": float(w_meas[np.argmax(r.measured_configured)])},
        "q_filter_design": {"cutoff": r.design.cutoff, "omega_binding": r.design.omega_binding,
                            "ratio_at_binding": r.design.ratio_at_binding,
                            "target": r.design.target, "order": r.design.order,
                            "dt": r.design.dt},
        "cache": {"plant": {plant.fingerprint: {"closed_loop": plant.closed_loop.tf.to_dict(),
                                                "controller": plant.controller.to_dict()}},
                  "regression": {st.regression_key(own, sc.bandwidth): r.own_fit.tf.to_dict()}},
    }


def _save(fig, path: Path, dpi: int) -> None:
    """Write a figure as PNG, whole or not at all, and close it."""
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)
    plt.close(fig)


def _roots(r: np.ndarray) -> str:
    """Roots as short text, conjugate pairs with their imaginary parts."""
    return ", ".join(f"{z.real:.3g}" if abs(z.imag) < 1e-9 else f"{z.real:.3g}{z.imag:+.3g}j"
                     for z in r)


def _fig1(path, w, ratios, margins, qs, band, lc, measured, configured=None) -> None:
    """The paper's Fig. 1: |E_i/E_{i-1}| of eq 18 in dB over omega, one curve per Q.

    Parameters
    ----------
    path : pathlib.Path
        The PNG to write.
    w : ndarray, shape (m,)
        Frequencies [rad/s].
    ratios : dict of str to ndarray, shape (m,)
        The ratio's magnitude per Q.
    margins : dict of str to Margin
        gamma of eq 19 per Q.
    qs : dict
        name -> (label, Fit or None, Q), as in :class:`StabilityReport`.
    band : (float, float)
        The band Omega [rad/s], shaded.
    lc : (str, float, str, float)
        The names and values of the axis' two gains (alpha_t, beta_t or
        alpha_r, beta_r), for the title.
    measured : (ndarray, dict of str to ndarray)
        Frequencies [rad/s] and the ratio's magnitude with T measured (no model).
    configured : (ndarray, Margin, str) or None
        The configured law's ratio, its gamma and its name, drawn when it is
        not the paper's law.
    """
    fig, ax = plt.subplots(figsize=(8, 5.6))
    styles = {"paper_eq20": ("k", "-"), "ours_capped": ("C0", "-"),
              "ours_uncapped": ("C3", "--"), "ours_paper_settings": ("C2", ":")}
    for name, r in ratios.items():
        color, ls = styles.get(name, (None, "-"))
        m = margins[name]
        fit = qs[name][1]
        q_fit = (f" (Q fit {PAPER_Q_FIT:.1f} %)" if fit is None
                 else f" (Q fit {fit.fit_validation:.0f} %)")
        ax.semilogx(w, 20 * np.log10(r), color=color, ls=ls, lw=1.6,
                    label=f"{qs[name][0]}{q_fit}: $\\gamma$ = {m.gamma:.3f}")
    if configured is not None:
        r, m, law = configured
        ax.semilogx(w, 20 * np.log10(r), color="C1", lw=2.2,
                    label=f"configured: {law}: $\\gamma$ = {m.gamma:.3f}")
    w_meas, mags = measured
    for name in ("paper_eq20", "ours_capped"):
        if name in mags:
            ax.semilogx(w_meas, 20 * np.log10(mags[name]), ".", color=styles[name][0], ms=4,
                        label=f"{qs[name][0]}, T measured (no model)")
    ax.axhline(0.0, color="0.3", lw=1.0)
    ax.axvspan(band[0], band[1], color="0.92", zorder=0, label=r"band $\Omega$")
    ax.set_xlabel(r"$\omega$ [rad/s]")
    ax.set_ylabel(r"$|(1 + PC)/(1 + PC + PKQ)|$ [dB]")
    (a_name, alpha, b_name, beta) = lc
    ax.set_title(f"Eq 19 with P identified in simulation, "
                 f"$\\{a_name}$ = {alpha:g}, $\\{b_name}$ = {beta:g}")
    ax.set_xlim(w[0], w[-1])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
              frameon=False)
    _save(fig, path, dpi=130)


def _q_bode(out_dir: Path, qs) -> None:
    """``q_bode.png`` and ``q_bode.csv``: |Q| and its phase [deg] over 0.1-1000 rad/s.

    Parameters
    ----------
    out_dir : pathlib.Path
        The run directory.
    qs : dict
        name -> (label, Fit or None, Q), as in :class:`StabilityReport`.
    """
    w = np.logspace(-1, 3, 600)
    cols = {"omega": w}
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, (label, fit, Q) in qs.items():
        h = Q.freqresp(w)
        cols[f"mag_{name}"] = np.abs(h)
        cols[f"phase_deg_{name}"] = np.degrees(np.unwrap(np.angle(h)))
        extra = "" if fit is None else f" (fit {fit.fit_validation:.0f} %)"
        a1.semilogx(w, 20 * np.log10(np.abs(h)), label=label + extra)
        a2.semilogx(w, cols[f"phase_deg_{name}"])
    a1.set_ylabel("|Q| [dB]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel(r"$\omega$ [rad/s]")
    a1.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    a1.set_title(r"Q, the recursive regression: $\varepsilon \to \tau_f$")
    _save(fig, out_dir / "q_bode.png", dpi=110)
    atomic_write(out_dir / "q_bode.csv",
                 pd.DataFrame(cols).to_csv(index=False, float_format="%.6g"))


def _plant_figure(path, plant: st.PlantIdentification) -> None:
    """``plant.png``: the fitted T against its measured frequency response (Welch),
    and the model against the simulated robot on the held-out random force.

    Parameters
    ----------
    path : pathlib.Path
        The PNG to write.
    plant : PlantIdentification
    """
    dt = plant.t[1] - plant.t[0]
    T = plant.closed_loop.tf
    fig, axes = plt.subplots(3, 1, figsize=(7, 8))
    # Measured frequency response: Welch estimate from the two random forces.
    w_meas, h = plant.measured_response()
    sel = w_meas <= 100.0
    w_meas, h = w_meas[sel], h[sel]
    w = np.logspace(-1, 2.5, 400)
    axes[0].loglog(w_meas, np.abs(h), "k.", ms=3, label="measured (Welch)")
    axes[0].loglog(w, np.abs(T.freqresp(w)), "C0", label="fitted T, third order")
    axes[0].set_ylabel("|T| [rad/Nm]" if st.is_rotational(plant.axis) else "|T| [m/N]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"T = Y/U' = P/(1+PC) along {plant.axis}: fit "
                      f"{plant.closed_loop.fit_estimation:.1f} % / "
                      f"{plant.closed_loop.fit_validation:.1f} % held out")
    axes[1].semilogx(w_meas, np.degrees(np.angle(h)), "k.", ms=3)
    axes[1].semilogx(w, np.degrees(np.unwrap(np.angle(T.freqresp(w)))), "C0")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel(r"$\omega$ [rad/s]")
    n = min(len(plant.t), int(round(4.0 / dt)))
    axes[2].plot(plant.t[:n], 1e3 * plant.y[:n, 2], "k", lw=1, label="simulated robot")
    axes[2].plot(plant.t[:n], 1e3 * T.simulate(plant.u[:, 2], dt)[:n], "C0--", lw=1,
                 label="model")
    axes[2].set_xlabel("t [s]")
    axes[2].set_ylabel("Y [mrad]" if st.is_rotational(plant.axis) else "Y [mm]")
    axes[2].legend(fontsize=8)
    axes[2].set_title("held-out random force")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
    _save(fig, path, dpi=110)
