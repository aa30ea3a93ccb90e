"""The README of ``results/robust/``, every number read from the directory's CSVs and JSON.

Sections: the criterion of the configured law on z and about the rotation
axes (``stability*/identification.json``), the two laws' long runs
(``long_run_checks.csv``), the robust law's variants and its TP held fixed
(when their CSVs exist), the floor the filter leaves (``floor_model.csv``),
where the peg enters the hole (``entry.csv``) and Fig. 5's protocols
(``protocols.csv``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from cmpx.analysis.robust import (
    ENTRY_TAIL,
    EPOCHS,
    OTHER_SEEDS,
    ROT_AXES,
    STRIKE_N,
    TAIL,
    entry_summary,
    held_checks,
    static_compliance,
    variant_checks,
)


def _fmt(v, nd=2) -> str:
    return f"{v:.{nd}f}"


def readme(out: Path, paper_stability: Path) -> str:
    """The README of ``out``, from its CSVs and JSON.

    Parameters
    ----------
    out : Path
        ``results/robust/`` or a copy: the outputs of ``experiments/robust.py``
        (``long_run_checks.csv``, ``protocols.csv`` and ``floor_model.csv``
        written first).
    paper_stability : Path
        The ``identification.json`` of ``cmpx stability`` at the defaults
        (the paper's law), for comparison.

    Returns
    -------
    str
    """
    chk = pd.read_csv(out / "long_run_checks.csv")
    lines = [*_criterion(out, json.loads(paper_stability.read_text())),
             *_long_runs(chk), *variants_section(out), *held_section(out), *_floor(out, chk),
             *entry_section(out, float(pd.read_csv(out / "long_run_robust.csv").e_c.iloc[0])),
             *_protocols(pd.read_csv(out / "protocols.csv"))]
    return "\n".join(lines)


def _criterion(out: Path, default: dict) -> list[str]:
    """The title, and gamma of the configured law on z and about the rotation axes."""
    robust = json.loads((out / "stability" / "identification.json").read_text())
    ratio = pd.read_csv(out / "stability" / "stability.csv")
    band = robust["band"]
    inb = ratio[(ratio.omega >= band[0]) & (ratio.omega <= band[1])]
    g, d = robust["gamma_configured"], robust["q_filter_design"]
    gd = default["gamma_configured"]
    return [
        "# The robust law (`learner=robust`) beside the paper's law",
        "",
        "Written by `python experiments/robust.py` (this file included; `--from-csv` rewrites it",
        "and `long_run.png` from the CSVs). Seed 0, e_c = 23.59 as frozen in",
        "`configs/learner/default.yaml` (not recalibrated). The law and its design:",
        "[docs/learner.md](../../docs/learner.md), [docs/stability.md](../../docs/stability.md).",
        "",
        "## The criterion of the configured law (`stability/`, `cmpx stability learner=robust`)",
        "",
        "| law | max of `ratio_configured` over "
        f"{band[0]:g}–{band[1]:g} rad/s | at ω | same with T measured (Welch) |",
        "| --- | --- | --- | --- |",
        f"| paper's law (defaults; `results/stability/cmpx_stability/`) | {gd['gamma']:.3f} | "
        f"{gd['omega_peak']:.1f} rad/s | {gd['gamma_measured_T']:.3f} |",
        f"| robust: {g['law']} | **{g['gamma']:.3f}** | {g['omega_peak']:.1f} rad/s | "
        f"{g['gamma_measured_T']:.3f} |",
        "",
        *rotation_section(out, robust),
        f"On the CSV's grid the band's maximum of `ratio_configured` is "
        f"{inb.ratio_configured.max():.3f} at {inb.omega[inb.ratio_configured.idxmax()]:.1f} "
        "rad/s (`stability/stability.csv`).",
        f"The design rule (`cmpx/stability/design.py`, order {d['order']}, target "
        f"{d['target']:g}) gives a cutoff of {d['cutoff']:.3f} rad/s, binding at "
        f"{d['omega_binding']:.2f} rad/s where eq 18's ratio is {d['ratio_at_binding']:.3f}; "
        f"`configs/learner/robust.yaml` uses it rounded down, {g['q_filter_cutoff']:g} rad/s.",
        "",
    ]


def _long_runs(chk: pd.DataFrame) -> list[str]:
    """Both laws' 50 epochs at every hole: the checks of ``long_run_checks.csv``."""
    lines = [
        f"## {EPOCHS} epochs at all 13 holes, learning on past e_c",
        "",
        f"`cmpx learn [learner=robust] learner.stop_at_e_c=false learner.max_epochs={EPOCHS}`",
        "(`long_run_robust.csv`, `long_run_default.csv`; checks in `long_run_checks.csv`;",
        "`long_run.png`). *relapsed*: a later epoch above e_c after the first e_p <= e_c;",
        f"*≤ 1.1 min*: e_p at epoch {EPOCHS} ≤ 1.1 × the hole's minimum; *floor*: the median",
        f"e_p of epochs {EPOCHS - TAIL + 1}–{EPOCHS}.",
        "",
    ]
    for law, title in (("robust", "learner=robust"), ("default", "the paper's law")):
        c = chk[chk.law == law]
        lines += [f"{title}: relapsed at {int(c.relapsed.sum())} of {len(c)} holes; "
                  f"e_p({EPOCHS}) ≤ 1.1 × min at {int(c.within_1_1.sum())} of {len(c)}; "
                  f"the median of epochs {EPOCHS - TAIL + 1}–{EPOCHS} over the smallest median "
                  f"of any {TAIL} consecutive epochs (`floor_over_best_window`) "
                  f"{c.floor_over_best_window.min():.3f}–{c.floor_over_best_window.max():.3f}.",
                  "",
                  "| hole | conv. at | relapsed (first above) | min e_p (epoch) | "
                  f"e_p({EPOCHS}) | ratio | ≤ 1.1 min | max after conv. | floor |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in c.itertuples():
            rel = f"yes ({r.first_above})" if r.relapsed else "no"
            lines.append(f"| {r.hole} | {r.converged_at} | {rel} | {_fmt(r.min_e_p)} "
                         f"({r.epoch_of_min}) | {_fmt(r.e_p_50)} | {_fmt(r.e_p_50_over_min)} | "
                         f"{'yes' if r.within_1_1 else 'no'} | "
                         f"{_fmt(r.max_after_convergence)} | {_fmt(r.floor_median)} |")
        lines.append("")
    return lines


def _floor(out: Path, chk: pd.DataFrame) -> list[str]:
    """The residual error the filter leaves, measured and in the model (``floor_model.csv``)."""
    rb, df = chk[chk.law == "robust"], chk[chk.law == "default"]
    return [
        "The residual error the filter leaves (the price of F < 1): the robust law's floor is "
        f"{rb.floor_median.min():.2f}–{rb.floor_median.max():.2f} (median over holes "
        f"{rb.floor_median.median():.2f}); the paper's law's best epoch reaches "
        f"{df.min_e_p.min():.2f}–{df.min_e_p.max():.2f} (median {df.min_e_p.median():.2f}) "
        f"before it grows again, and its last {TAIL} epochs' median is "
        f"{df.floor_median.min():.2f}–{df.floor_median.max():.2f}.",
        "",
        "In the model the fixed point of the filtered iteration leaves this fraction of the "
        "first epoch's error (`floor_model.csv`, "
        "(1 − F)(1 + PC)/((1 − F)(1 + PC) + PKQ); 0 for the paper's law):",
        "",
        "| ω [rad/s] | F | eq 18's ratio | configured ratio | residual / first epoch's error |",
        "| --- | --- | --- | --- | --- |",
        *[f"| {r.omega:.3g} | {r.filter_gain:.4f} | {r.ratio_eq18:.3f} | "
          f"{r.ratio_configured:.3f} | {r.floor_over_first_epoch:.2g} |"
          for r in pd.read_csv(out / "floor_model.csv").itertuples()],
        "",
    ]


def _protocols(proto: pd.DataFrame) -> list[str]:
    """Fig. 5's protocols with both laws (``protocols.csv``)."""
    lines = [
        "## Fig. 5's protocols with the robust law (`fig5/`, `protocols.csv`)",
        "",
        "| protocol | paper's law: epochs, mean ± SE | robust | converged (paper's law / robust) "
        "| paper |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in proto.itertuples():
        lines.append(f"| {r.label} | {r.mean_epochs_paper_law:.2f} ± {r.se_epochs_paper_law:.2f} "
                     f"| {r.mean_epochs_robust:.2f} ± {r.se_epochs_robust:.2f} | "
                     f"{r.converged_paper_law} / {r.converged_robust} | ≈ {r.paper_approx} |")
    lines.append("")
    return lines



def rotation_section(out: Path, z: dict) -> list[str]:
    """The README's lines on the orientation channel's criterion (``stability_r*/``)."""
    runs = {axis: json.loads((out / f"stability_{axis}" / "identification.json").read_text())
            for axis in ROT_AXES if (out / f"stability_{axis}" / "identification.json").exists()}
    if not runs:
        return []
    lc = next(iter(runs.values()))
    lines = [
        "The orientation channel of the robust law's feedback error "
        f"(alpha_r = {lc['alpha_r']:g} Nm/rad, beta_r = {lc['beta_r']:g} Nm s/rad), the same "
        "check about each rotation axis (`cmpx stability learner=robust stability.axis=r…`, "
        "`stability_rx/` … `stability_rz/`; P identified with a torque about the axis, "
        "C = kp_rot + K_d s, K = alpha_r + beta_r s, the same Q and filter):",
        "",
        "| axis | max of `ratio_configured` | at ω | same with T measured (Welch) | at ω | "
        "eq 18's ratio without the filter (ours, capped) | T(0) × K_p of the axis | "
        "T's fit, held out [%] | the design rule's cutoff [rad/s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows = {"z": z, **runs}
    bare = {f"{axis} without joint friction": json.loads(
        (out / f"stability_{axis}_nofriction" / "identification.json").read_text())
        for axis in ROT_AXES
        if (out / f"stability_{axis}_nofriction" / "identification.json").exists()}
    for axis, r in {**rows, **bare}.items():
        g = r["gamma_configured"]
        lines.append(f"| {axis} | {g['gamma']:.3f} | {g['omega_peak']:.1f} rad/s | "
                     f"{g['gamma_measured_T']:.3f} | {g['omega_peak_measured_T']:.1f} rad/s | "
                     f"{r['gamma']['ours_capped']['gamma']:.3f} | "
                     f"{static_compliance(r):.2f} | "
                     f"{r['plant']['closed_loop']['fit_validation']:.1f} | "
                     f"{r['q_filter_design']['cutoff']:.2f} |")
    worst = max(rows, key=lambda a: rows[a]["gamma_configured"]["gamma"])
    worst_t = max(rows, key=lambda a: rows[a]["gamma_configured"]["gamma_measured_T"])
    lines += ["", "T(0) × K_p: the identified closed loop's static compliance over the "
              "controller's stiffness, about 1 for the arm held by the PD alone; the joints' "
              "Coulomb friction holds back part of the excitation, the more so about the "
              "rotation axes (1.2 Nm of chirp against 0.5 Nm of friction per joint): the rows "
              "without joint friction (`robot.frictionloss=0`, `stability_r*_nofriction/`) "
              "are the same check on the frictionless arm, for comparison only (the robot "
              "has the friction).",
              "", f"The maximum over the four checked axes is "
              f"{rows[worst]['gamma_configured']['gamma']:.3f} ({worst}, at "
              f"{rows[worst]['gamma_configured']['omega_peak']:.1f} rad/s); with T measured "
              f"{rows[worst_t]['gamma_configured']['gamma_measured_T']:.3f} ({worst_t}). "
              "The translational channel is checked on z only (x and y are not identified).",
              ""]
    return lines



def entry_section(out: Path, e_c: float) -> list[str]:
    """The README's section on ``entry.csv`` (empty when there is none; its table is
    ``entry_summary.csv``, :func:`cmpx.analysis.robust.entry_summary`)."""
    if not (out / "entry.csv").exists():
        return []
    summary = entry_summary(pd.read_csv(out / "entry.csv"), e_c)
    lines = [
        "## Where the peg enters the hole (`entry.csv`, `entry_summary.csv`)",
        "",
        f"`learner=robust`, {EPOCHS} epochs at all 13 holes, the per-step log at 1 kHz, "
        "with the joints' friction as configured and without it (`robot.frictionloss=0`). "
        "At the first step with the tip below the hole's top: the orientation error "
        "(rotation vector, world axes: roll x, pitch y, yaw z) and the lateral error, "
        "medians over epochs "
        f"{EPOCHS - ENTRY_TAIL + 1}–{EPOCHS}; the smallest margin of the peg's bottom "
        "corners to the opening (below 0: a corner over the chamfer); the epochs of those "
        f"{ENTRY_TAIL} with a corner over the chamfer and with a strike (peak contact "
        f"force > {STRIKE_N:g} N); e_p({EPOCHS}) over the hole's minimum.",
        ""]
    for label, title in (("configured", "joint friction as configured"),
                         ("none", "no joint friction")):
        c = summary[summary.friction == label]
        lines += [f"{title}: relapsed at {int(c.relapsed.sum())} of {len(c)} holes; "
                  f"e_p({EPOCHS}) ≤ 1.1 × min at {int(c.within_1_1.sum())} of {len(c)}; "
                  f"strikes in the last {ENTRY_TAIL} epochs at "
                  f"{int((c.strike_epochs > 0).sum())} holes.", "",
                  "| hole | roll | pitch | yaw [mrad] | lateral [mm] | min corner margin [mm] "
                  "| over chamfer | strikes | e_p(50)/min | floor |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in c.itertuples():
            lines.append(f"| {r.hole} | {r.roll_mrad:+.1f} | {r.pitch_mrad:+.1f} | "
                         f"{r.yaw_mrad:+.1f} | {r.lateral_mm:.2f} | "
                         f"{r.corner_margin_min_mm:+.2f} | {r.over_chamfer_epochs} | "
                         f"{r.strike_epochs} | {r.e_p_50_over_min:.2f} | "
                         f"{r.floor_median:.2f} |")
        lines.append("")
    return lines



def variants_section(out: Path) -> list[str]:
    """The README's lines on the robust law's variants (none without their CSV)."""
    chk = variant_checks(out)
    if chk is None:
        return []
    lines = ["### The robust law with other seeds and without sensor noise "
             "(`long_run_robust_variants.csv`, `variants_checks.csv`)", "",
             "The same 50 epochs with other draws of the sensor noise and the joints' friction "
             "(`seed=`), and at seed 0 without the sensor noise "
             "(`noise.position_std=0 noise.velocity_std=0`) or with one of its two parts only. "
             f"*scatter*: the standard deviation of the last {TAIL} epochs' e_p over their mean, "
             "median over the holes:", "",
             f"| run | relapsed | e_p({EPOCHS}) ≤ 1.1 × min | largest ratio (hole) | floor | "
             "scatter |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, c in chk.groupby("variant", sort=False):
        worst = c.loc[c.e_p_50_over_min.idxmax()]
        lines.append(f"| {name} | {int(c.relapsed.sum())} of {len(c)} | "
                     f"{int(c.within_1_1.sum())} of {len(c)} | "
                     f"{worst.e_p_50_over_min:.3f} ({int(worst.hole)}) | "
                     f"{c.floor_median.min():.2f}–{c.floor_median.max():.2f} | "
                     f"{100 * c.tail_scatter.median():.1f} % |")
    noisy = chk[chk.variant.isin(["seed 0 (as configured)", *OTHER_SEEDS])]
    lines += ["", f"With the sensor noise, over the {len(noisy)} hole-seed pairs: "
              f"{int(noisy.relapsed.sum())} relapsed, {int(noisy.within_1_1.sum())} met "
              f"e_p({EPOCHS}) ≤ 1.1 × min; the ratio's median is "
              f"{noisy.e_p_50_over_min.median():.3f}.", ""]
    return lines



def held_section(out: Path) -> list[str]:
    """The README's lines on the TP held fixed (none without its CSV)."""
    chk = held_checks(out)
    if chk is None:
        return []
    lines = ["### The same checks on a TP that does not change (`held_fixed.csv`, "
             "`held_fixed_checks.csv`)", "",
             f"At each seed the robust law's TP after epoch {EPOCHS} is held fixed (no learning, "
             f"no filter) and executed {EPOCHS} more times, each with a fresh draw of the sensor "
             "noise (epochs 51–100 of the seed's stream). Such a TP is stationary by "
             "construction: it cannot relapse or drift, so whatever the checks find there is the "
             f"noise's. *scatter*: the standard deviation of the last {TAIL} epochs' e_p over "
             f"their mean; *max / min*: the largest e_p of the {EPOCHS} executions of the "
             "fixed TP over the smallest.", "",
             "| seed | phase | e_p(last) ≤ 1.1 × min | largest ratio (hole) | scatter, median "
             "over holes (range) | max / min, largest | `floor_over_best_window`, largest |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for (seed, phase), c in chk.groupby(["seed", "phase"], sort=False):
        worst = c.loc[c.e_p_50_over_min.idxmax()]
        spread = c.max_over_min.max()
        lines.append(f"| {seed} | {phase} | {int(c.within_1_1.sum())} of {len(c)} | "
                     f"{worst.e_p_50_over_min:.3f} ({int(worst.hole)}) | "
                     f"{100 * c.tail_scatter.median():.1f} % ({100 * c.tail_scatter.min():.1f}–"
                     f"{100 * c.tail_scatter.max():.1f} %) | "
                     f"{'—' if np.isnan(spread) else _fmt(spread, 3)} | "
                     f"{c.floor_over_best_window.max():.3f} |")
    by = {p: c for p, c in chk.groupby("phase")}
    lines += ["", f"Over the {len(by['held fixed'])} hole-seed pairs the TP held fixed meets "
              f"e_p(last) ≤ 1.1 × min at {int(by['held fixed'].within_1_1.sum())}, the learning "
              f"robust law at {int(by['learning'].within_1_1.sum())}. The learning's scatter at "
              f"the floor is {100 * by['learning'].tail_scatter.median():.1f} % against "
              f"{100 * by['held fixed'].tail_scatter.median():.1f} % for the fixed TP (medians "
              "over the hole-seed pairs): most of the epoch-to-epoch scatter at the floor is there "
              "without any learning, from what the noise does to the controller and to the "
              "measured error; the learning adds the rest.", ""]
    paper = pd.read_csv(out / "long_run_checks.csv").query("law == 'default'")
    lines += [f"A median over epochs is not moved by one noisy execution: "
              f"`floor_over_best_window` (the median of the last {TAIL} epochs over the smallest "
              f"median of any {TAIL} consecutive ones) is at most "
              f"{by['held fixed'].floor_over_best_window.max():.3f} for the fixed TP and "
              f"{by['learning'].floor_over_best_window.max():.3f} for the learning robust law "
              f"over the {len(by['learning'])} pairs, and "
              f"{paper.floor_over_best_window.min():.2f}–{paper.floor_over_best_window.max():.2f}"
              " for the paper's law at seed 0, which relapses.", ""]
    same = pd.read_csv(out / "held_fixed.csv").query("seed == 0 and phase == 'learning'")
    cli = pd.read_csv(out / "long_run_robust.csv")
    diff = same.merge(cli, on=["hole", "epoch"], suffixes=("", "_cli"))
    lines += [f"The in-process learning at seed 0 repeats `long_run_robust.csv` (the `cmpx learn` "
              f"run of step 2): {len(diff)} epochs, largest |Δe_p| "
              f"{(diff.e_p - diff.e_p_cli).abs().max():.2g}, the rounding of the CSV's six "
              "digits.", ""]
    return lines


