"""The stability grid README's sections on the models ``cmpx stability`` identified.

The loop, P and Q, and gamma of eq 19 at the paper's gains and over a sweep of
gains.
"""

from __future__ import annotations

import numpy as np

from cmpx.analysis.grid_text import Q_NAMES, fmt_num, fmt_range, fmt_tf

#: The sweep of gains evaluated on the identified models alone (no learning).
SWEEP_ALPHAS = np.logspace(-1, 2, 13)
SWEEP_BETAS = np.r_[0.0, np.logspace(-1, np.log10(50.0), 10)]
#: Where the mechanism is compared with a mass, P ~ 1 / (m s^2) [rad/s].
MASS_BAND = (10.0, 150.0)


def method_section(ident, conf) -> str:
    """The loop in short: C (from the identified controller when there is one), K, Q, P.

    Parameters
    ----------
    ident : dict or None
        :func:`cmpx.analysis.grid_inputs.read_identification`.
    conf : CmpxConf
        The defaults (``stability.axis``).

    Returns
    -------
    str
    """
    axis = conf.stability.axis
    if ident is None:
        c = "K_p + K_d s"
    else:
        kd, kp = ident["C"].num
        c = f"K_p + K_d s = {fmt_num(kp)} + {fmt_num(kd)} s"
    return (f"The method is in the docstring of the package `cmpx/stability/`. In short: the\n"
            f"1-DOF loop is the tip's {axis} axis; **C** = {c} (the compliant gains, K_d the\n"
            f"{axis}{axis} entry of the critically damped task-space damping at the start pose);\n"
            "**K** = α_t + β_t s in N/m (the Jacobian of eq 15 drops out in task space: each\n"
            "joint's regression is the same linear operator, and J̄ᵀJᵀ = I); **Q** = ε → τ_f of\n"
            "the online regression over one movement; **P** = mechanism, force → tip position.\n")


def identification_section(ident, conf) -> str:
    """The identified P and Q, their fits, and gamma at the paper's gains.

    Parameters
    ----------
    ident : dict
        :func:`cmpx.analysis.grid_inputs.read_identification`.
    conf : CmpxConf
        The defaults (the ``stability`` section).

    Returns
    -------
    str
    """
    from cmpx.stability import band_grid

    lines = [*_plant_lines(ident, conf), "", *_q_lines(ident), "",
             gamma_at_paper_gains(ident, band_grid)]
    return "\n".join(lines) + "\n"


def _plant_lines(ident, conf) -> list[str]:
    """P: how it was excited, T's and P's models and fits, the Welch check."""
    st = conf.stability
    pl = ident["plant"]
    cl = pl["closed_loop"]
    P, T = ident["P"], ident["T"]
    poles = ", ".join(f"{complex(p).real:.3g}" if complex(p).imag == 0 else f"{complex(p):.3g}"
                      for p in pl["plant_poles"])
    w = np.logspace(*np.log10(MASS_BAND), 200)
    mass = 1.0 / (np.abs(P.freqresp(w)) * w ** 2)
    g = ident["gamma"]
    welch = {k: abs(g[k]["gamma"] - g[k]["gamma_measured_T"]) for k in ("paper_eq20", "ours_capped")
             if "gamma_measured_T" in g[k]}
    lines = [
        "## The identified models (`cmpx_stability/identification.json`)",
        "",
        "**P, from the simulated robot.** The compliant controller holds the start pose and",
        f"a feed-forward force along {st.axis} (τ_f = Jᵀ F, which is how the TP's torque acts) "
        "excites it:",
        f"a {st.chirp_f0:g}–{st.chirp_f1:g} Hz, {st.amplitude:g} N log chirp plus a random force "
        f"(up to {st.bandwidth:g} rad/s) for estimation, and",
        "another random force held out for validation (the `stability` section of the config).",
        "What this measures is T = Y/U′ = P/(1 + PC). A third-order model fitted by output-error",
        "least squares:",
        "",
        f"    T = {fmt_tf(T)}     fit {cl['fit_estimation']:.1f} % (estimation), "
        f"{cl['fit_validation']:.1f} % (held out)",
        f"    P = T/(1 − CT) = {fmt_tf(P)},  poles {poles}",
        "",
        f"(Λ_{st.axis}{st.axis} = {pl['task_inertia']:.3g} kg; between {MASS_BAND[0]:g} and "
        f"{MASS_BAND[1]:g} rad/s P ≈ 1/(m s²) with m = "
        f"{fmt_range(mass.min(), mass.max(), '.2f')} kg.)",
        "How much of the misfit is joint friction shows when the identification is repeated",
        "without it: `cmpx stability robot.frictionloss=0 hydra.run.dir=<dir>`. The ratio of "
        "eq 18 equals",
        "1/(1 + TKQ), so it depends on P and C only through T.",
    ]
    if welch:
        lines += [
            "A check that needs no model: γ computed with T's measured frequency response "
            "(Welch;",
            "`gamma_measured_T` in the JSON) differs from the model's by "
            + " and ".join(f"{d:.2g} for {Q_NAMES.get(k, k)}" for k, d in welch.items())
            + " (dots in",
            "`cmpx_stability/fig1.png`; the fit is in `cmpx_stability/plant.png`).",
        ]
    return lines


def _q_lines(ident) -> list[str]:
    """Q: our regression's variants against eq 20, their fits and gains."""
    lines = [
        "**Q, from our regression, identified as the paper did**: the update (eqs 13–14, from",
        "w = 0, P = 1) is driven over one movement by known random errors, and a third-order",
        "transfer function ε → τ_f is fitted (half the realisations fitted, half held out):",
        "",
        "| Q | fit est. / held out | DC gain | transfer function |",
        "| --- | --- | --- | --- |",
    ]
    for k, q in ident["q"].items():
        fit = (f"{q['fit_estimation']:.1f} / {q['fit_validation']:.1f} %"
               if "fit_validation" in q else f"{q['fit_estimation']:.1f} % (paper)")
        lines.append(f"| {q['label']} | {fit} | {ident['Q'][k].dc_gain:.3g} | "
                     f"{fmt_tf(ident['Q'][k])} |")
    Qp, Qc = ident["Q"]["paper_eq20"], ident["Q"]["ours_capped"]
    lines += [
        "",
        f"With the cap, our regression's high-frequency gain (the leading numerator coefficient) "
        f"is {Qc.num[0]:.3g}/s",
        f"against {Qp.num[0]:.4g}/s for eq 20, and its DC gain {Qc.dc_gain:.2g} against "
        f"{Qp.dc_gain:.2g} (`cmpx_stability/q_bode.png`).",
    ]
    qs = ident["q"]
    if "ours_uncapped" in qs:
        lines.append("Without the cap, covariance windup makes the regression strongly "
                     "time-varying, and the LTI model")
        lines.append(f"fits {qs['ours_uncapped']['fit_validation']:.0f} % of the held-out "
                     "response.")
    if "ours_paper_settings" in qs:
        lines.append(f"With the paper's printed d = 1 on our phase-spaced centres, the held-out "
                     f"fit is {qs['ours_paper_settings']['fit_validation']:.0f} %.")
    ours = [q["fit_estimation"] for k, q in qs.items() if k != "paper_eq20"]
    if ours and max(ours) < qs["paper_eq20"]["fit_estimation"]:
        lines.append(f"None of our variants reaches the paper's "
                     f"{qs['paper_eq20']['fit_estimation']:.1f} %, so that fit was not "
                     "obtained with kernels defined as ours are.")
    return lines


def gamma_at_paper_gains(ident, band_grid) -> str:
    """gamma of eq 19 at the paper's gains with each Q, and over a sweep of gains on the
    identified models (no learning): whether any gains meet it, and why not.

    Parameters
    ----------
    ident : dict
        :func:`cmpx.analysis.grid_inputs.read_identification`.
    band_grid : callable
        :func:`cmpx.stability.band_grid`.

    Returns
    -------
    str
    """
    from cmpx.stability import gamma, learning_gain

    band, a, b = ident["band"], ident["alpha_t"], ident["beta_t"]
    g = ident["gamma"]
    lines = [f"## γ at the paper's gains (α_t = {a:g}, β_t = {b:g}, band Ω = "
             f"{band[0]:g}–{band[1]:g} rad/s)", "",
             "| Q | γ | at ω |", "| --- | --- | --- |"]
    for k, m in g.items():
        lines.append(f"| {ident['q'][k]['label']} | {m['gamma']:.4g} | "
                     f"{m['omega_peak']:.3g} rad/s |")
    lines.append("")
    fails = [k for k in ("paper_eq20", "ours_capped") if g[k]["gamma"] >= 1]
    if len(fails) == 2:
        lines.append("**In our model, the paper's parameters do not meet the criterion (19)**, "
                     "whether Q is the paper's eq 20 or our own (capped) regression.")
    else:
        lines.append("The criterion (19) at the paper's parameters: γ "
                     + "; ".join(f"{'≥' if g[k]['gamma'] >= 1 else '<'} 1 with "
                                 f"{Q_NAMES[k]}" for k in ("paper_eq20", "ours_capped")) + ".")
    # gamma over a wider sweep of gains, on the identified models alone.
    P, C, T = ident["P"], ident["C"], ident["T"]
    sweep, lag = {}, {}
    w = band_grid(band)
    for k in ("ours_capped", "paper_eq20"):
        Q = ident["Q"][k]
        ms = [(gamma(P, C, learning_gain(x, y), Q, band), x, y)
              for x in SWEEP_ALPHAS for y in SWEEP_BETAS]
        sweep[k] = ms
        phase = np.degrees(np.unwrap(np.angle(T.freqresp(w) * Q.freqresp(w))))
        lag[k] = w[phase < -90]
    n = len(SWEEP_ALPHAS) * len(SWEEP_BETAS)
    below = {k: sum(m.gamma < 1 for m, _, _ in ms) for k, ms in sweep.items()}
    low = {k: min(ms, key=lambda r: r[0].gamma) for k, ms in sweep.items()}
    smallest = all(r[1] == SWEEP_ALPHAS[0] and r[2] == SWEEP_BETAS[0] for r in low.values())
    sweep_text = (f"on a log grid of α_t ∈ [{SWEEP_ALPHAS[0]:g}, {SWEEP_ALPHAS[-1]:g}] and "
                  f"β_t ∈ {{0}} ∪ [{SWEEP_BETAS[1]:g}, {SWEEP_BETAS[-1]:g}] ({n} gains, "
                  "evaluated on the identified models)")
    if not any(below.values()):
        lines.append(f"No gains meet it either: {sweep_text}, γ > 1 everywhere, its smallest "
                     + " and ".join(f"{low[k][0].gamma:.4f} ({Q_NAMES.get(k, k)})"
                                    for k in low)
                     + (" at the smallest gains: γ only tends to 1 as α_t, β_t → 0."
                        if smallest else "."))
    else:
        lines.append(f"{sweep_text[0].upper()}{sweep_text[1:]}: γ < 1 at "
                     + " and ".join(f"{below[k]} of {n} ({Q_NAMES.get(k, k)})"
                                    for k in below) + ".")
    if all(len(v) for v in lag.values()):
        lines.append("The reason is that T·Q lags by more than 90° over "
                     + " and ".join(f"{fmt_range(v.min(), v.max(), '.2g')} rad/s with "
                                    f"{Q_NAMES.get(k, k)}" for k, v in lag.items())
                     + " (the mid band included), and K = α_t + β_t s, whose lead is under 90°, "
                     "cannot supply enough.")
    peaks = [m.omega_peak for ms in sweep.values() for m, _, _ in ms]
    lines.append(f"Over the sweep the peak lies at {fmt_range(min(peaks), max(peaks), '.2g')} "
                 "rad/s, "
                 + ("inside the band, so it does not depend on the band's upper edge. "
                    if max(peaks) < band[1] else "reaching the band's edge. ")
                 + "Because Q is strictly proper, the ratio tends to 0 dB at high frequency.")
    return "\n".join(lines)
