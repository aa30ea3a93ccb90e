"""The robust law (``learner=robust``) beside the paper's: stability, 50 epochs, Fig. 5.

    python experiments/robust.py             # everything (~15 min here), into results/robust/
    python experiments/robust.py --from-csv  # README.md and long_run.png from the CSVs
    python experiments/robust.py --stability # only step 1, then README.md from the CSVs
    python experiments/robust.py --variants  # only step 5, then README.md from the CSVs
    python experiments/robust.py --held      # only step 6, then README.md from the CSVs

Steps, each a cmpx command at the defaults (seed 0, e_c = 23.59 as frozen in
``configs/learner/default.yaml``, no recalibration):

1. ``cmpx stability learner=robust`` into ``<out>/stability/``: the ratio of
   the configured (Q-filtered) law over omega (``stability.csv``, column
   ``ratio_configured``), its peak (``identification.json``,
   ``gamma_configured``) and the cutoff the design rule gives
   (``q_filter_design``), on the insertion axis z; the same for the
   orientation channel about each of x, y, z (``stability.axis=rx`` ... ``rz``)
   into ``<out>/stability_rx/`` ... ``stability_rz/``, and again without the
   joints' friction (``robot.frictionloss=0``) into ``stability_r*_nofriction/``.
2. ``cmpx learn learner.stop_at_e_c=false learner.max_epochs=50`` at all 13
   holes, once with ``learner=robust`` and once with the paper's law; their
   epochs (e_p and the contact columns) go to ``long_run_robust.csv`` and
   ``long_run_default.csv``, the per-hole checks to ``long_run_checks.csv``.
3. ``experiments/reproduce_fig5.py --out <out>/fig5 learner=robust``: the
   protocols (a), (b) GPR, (b) mean and (c) with the robust law;
   ``protocols.csv`` puts their epochs beside the paper's law's
   (``results/fig5/table.csv``).

4. Where the peg is when it enters the hole (``entry.csv``), in-process with
   cmpx's own learner: the robust law's 50 epochs at all 13 holes again, the
   per-step log at 1 kHz, once as configured and once without joint friction
   (``robot.frictionloss=0``). At the first step with the tip below the
   hole's top, each epoch records the tip's lateral error, its orientation
   error (the rotation vector of eq 11's orientation error: roll, pitch, yaw
   about the world's x, y, z) and the margin of the peg's bottom corners to the
   opening (the half-opening less the largest |x| or |y| of a corner from the
   hole's axis; below 0 the corner is over the chamfer), with e_p and the peak
   contact force of the epoch.

5. The robust law's 50 epochs again in the variants of ``VARIANTS``: other
   seeds (other sensor noise and joint friction draws) and seed 0 without the
   sensor noise, or with only its position or only its velocity part:
   ``long_run_robust_variants.csv`` and the checks
   ``variants_checks.csv`` (``--variants``: this step alone).

6. What the sensor noise alone does at the floor, in-process: at each seed of
   ``HELD_SEEDS`` the robust law learns its 50 epochs again, and then its TP
   after epoch 50 is held fixed (no learning, no filter) and executed 50 more
   times, epochs 51-100, each with that epoch's fresh draw of the sensor noise:
   ``held_fixed.csv`` (both phases' e_p per hole and epoch) and the same
   checks on each phase, ``held_fixed_checks.csv`` (``--held``: this step
   alone). A TP that does not change is stationary by construction, so what
   the checks find there is the noise's, not a law's.

The checks, fixed before the runs: after a hole's first e_p <= e_c, does any
later epoch exceed e_c (``relapsed``)? Is e_p at epoch 50 <= 1.1 times the
hole's minimum (``within_1_1``)? The floor of a law is the median e_p of its
last 10 epochs (41-50). Added after the runs, once step 6 had shown that one
noisy execution decides ``within_1_1``: ``floor_over_best_window``, the
floor over the smallest median of any 10 consecutive epochs.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EPOCHS = 50
TAIL = 10
LAWS = {"robust": ["learner=robust"], "default": []}
LONG_COLUMNS = ["hole", "epoch", "e_p", "e_c", "mean_error_mm", "max_error_mm",
                "max_contact_force_n", "final_depth_mm", "failed"]
CHECK_COLUMNS = ["law", "hole", "converged_at", "relapsed", "first_above", "min_e_p",
                 "epoch_of_min", "e_p_50", "e_p_50_over_min", "within_1_1", "floor_median",
                 "floor_over_best_window", "tail_scatter", "max_after_convergence"]


#: The variants of step 5 (the robust law's long run), beside seed 0 as configured.
OTHER_SEEDS = ("seed 1", "seed 2")
VARIANTS = {"seed 1": ["seed=1"], "seed 2": ["seed=2"],
            "seed 0, no sensor noise": ["noise.position_std=0", "noise.velocity_std=0"],
            "seed 0, position noise only": ["noise.velocity_std=0"],
            "seed 0, velocity noise only": ["noise.position_std=0"]}


#: The seeds of step 6 (the TP held fixed after the robust law's 50 epochs).
HELD_SEEDS = (0, 1, 2)
HELD_COLUMNS = ["seed", "phase", "hole", "epoch", "e_p", "e_c"]


def cmpx(*args: str) -> None:
    """Run a cmpx command (the installed entry point of this interpreter)."""
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True, cwd=ROOT)


def floor_over_best_window(e_p: np.ndarray, window: int = TAIL) -> float:
    """The median e_p of the last ``window`` epochs over the smallest median of any
    ``window`` consecutive epochs: 1 when the run ends at its best, above 1 by
    how much it has drifted up since. A median over epochs, so one noisy
    execution moves it little (unlike e_p(last) / min)."""
    window = min(window, len(e_p))  # a shorter run is one window
    medians = pd.Series(e_p).rolling(window).median().dropna().to_numpy()
    return float(medians[-1] / medians.min())


def checks(long: pd.DataFrame, law: str) -> pd.DataFrame:
    """The per-hole checks of the module docstring, one row per hole."""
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
    """The Fig. 5 table of both laws side by side."""
    r, p = pd.read_csv(robust), pd.read_csv(paper)
    keys = ["protocol", "generalizer", "label"]
    m = p[keys + ["mean_epochs", "se_epochs", "converged", "paper_approx"]].merge(
        r[keys + ["mean_epochs", "se_epochs", "converged"]], on=keys,
        suffixes=("_paper_law", "_robust"))
    return m[keys + ["mean_epochs_paper_law", "se_epochs_paper_law", "mean_epochs_robust",
                     "se_epochs_robust", "converged_paper_law", "converged_robust",
                     "paper_approx"]]


#: Frequencies [rad/s] at which the model's residual is tabulated: the movement's
#: fundamental (2 pi / 4 s), mid band, and the ratio's peak region.
FLOOR_OMEGA = (2 * np.pi / 4.0, 3.0, 5.0, 8.0, 10.0, 12.0)


def floor_model(identification: dict, timestep: float = 0.001) -> pd.DataFrame:
    """What the filter leaves of the first epoch's error, in the model of eq 18.

    The fixed point of ``E_i = F r E_{i-1} + (1 - F) R/(1 + PC + PKQ)``
    (:func:`cmpx.stability.lti.configured_ratio`) relative to the first
    epoch's error ``E_1 = R/(1 + PC)`` (TP zero) is
    ``(1 - F)(1 + PC) / ((1 - F)(1 + PC) + PKQ)``; 0 for the paper's law.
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


#: The friction settings of ``entry.csv``: label -> Hydra overrides.
FRICTION = {"configured": [], "none": ["robot.frictionloss=0"]}
ENTRY_COLUMNS = ["friction", "hole", "epoch", "e_p", "max_contact_force_n", "entry_t",
                 "lateral_x_mm", "lateral_y_mm", "roll_mrad", "pitch_mrad", "yaw_mrad",
                 "corner_margin_mm"]


def entry_rows(report, task, label: str) -> list[dict]:
    """One row (ENTRY_COLUMNS) per simulation of one epoch: the peg at the first
    logged step with the tip below the hole's top."""
    from cmpx.control.impedance import OrientationError
    from cmpx.sim.scene import PEG_DOWN_MAT

    ex = report.execution
    log = ex.log
    half = task.peg_size / 2
    opening = half + task.clearance
    corners = np.array([[sx * half, sy * half, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    rows = []
    for b, hole in enumerate(report.holes):
        inside = np.flatnonzero(log["depth"][b] > 0)
        row = {"friction": label, "hole": int(hole), "epoch": int(report.epochs[b]),
               "e_p": float(ex.e_p[b]), "max_contact_force_n": float(ex.max_contact_force[b])}
        if inside.size == 0:  # the peg never entered
            rows.append(row)
            continue
        j = int(inside[0])
        p, centre = log["p"][b, j], np.asarray(task.holes[int(hole)], dtype=float)
        # The tip's orientation from the logged error: R = exp(-e_rot) R_d.
        e_rot = log["e_rot"][b, j]
        R = _rotation(-e_rot) @ PEG_DOWN_MAT
        assert np.allclose(OrientationError(PEG_DOWN_MAT)(R[None])[0], e_rot, atol=1e-5)
        reach = np.abs((p + corners @ R.T)[:, :2] - centre).max()
        row.update({"entry_t": float(log["t"][b, j]),
                    "lateral_x_mm": 1e3 * float(p[0] - centre[0]),
                    "lateral_y_mm": 1e3 * float(p[1] - centre[1]),
                    "roll_mrad": 1e3 * float(e_rot[0]), "pitch_mrad": 1e3 * float(e_rot[1]),
                    "yaw_mrad": 1e3 * float(e_rot[2]),
                    "corner_margin_mm": 1e3 * float(opening - reach)})
        rows.append(row)
    return rows


def _rotation(v: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (axis times angle) [rad]."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v).as_matrix()


def entry(out: Path) -> None:
    """Step 4 of the module docstring: ``entry.csv``."""
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup, learn_holes
    from cmpx.protocols import zeros

    rows: list[dict] = []
    for label, overrides in FRICTION.items():
        conf = compose_conf(["learner=robust", "learner.stop_at_e_c=false",
                             f"learner.max_epochs={EPOCHS}", "log.rate_hz=1000", *overrides])
        setup = Setup.from_conf(conf)
        holes = list(range(len(conf.task.holes)))
        learn_holes(setup, holes, zeros(setup, len(holes)), "zero",
                    on_epoch=lambda r, c=conf, lb=label: rows.extend(entry_rows(r, c.task, lb)))
    pd.DataFrame(rows, columns=ENTRY_COLUMNS).sort_values(
        ["friction", "hole", "epoch"], kind="stable").to_csv(
        out / "entry.csv", index=False, float_format="%.6g")


def figure(out: Path, longs: dict[str, pd.DataFrame]) -> None:
    """``long_run.png``: e_p per epoch and hole, both laws, log scale, e_c drawn."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (law, long) in zip(axes, longs.items(), strict=True):
        for hole, g in long.groupby("hole"):
            ax.semilogy(g["epoch"], g["e_p"], lw=1, color=plt.cm.viridis(hole / 12))
        ax.axhline(float(long["e_c"].iloc[0]), color="k", ls="--", lw=1, label="e_c")
        ax.set_title({"robust": "learner=robust (Q-filtered)",
                      "default": "the paper's law (defaults)"}[law])
        ax.set_xlabel("epoch")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("e_p (eq 21) [m, summed over 4001 steps]")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "long_run.png", dpi=110)
    plt.close(fig)


#: Epochs of entry.csv's summary: the last 20 (31-50).
ENTRY_TAIL = 20
#: A peak contact force above this [N] in entry.csv's summary: the peg struck the block.
STRIKE_N = 500.0


def entry_summary(entry: pd.DataFrame, e_c: float) -> pd.DataFrame:
    """Per friction setting and hole, over the last ENTRY_TAIL epochs: the median
    orientation error and lateral error at entry, the smallest corner margin, the
    epochs with the corners over the chamfer (margin < 0) and with a strike
    (peak contact force > STRIKE_N), and the long-run checks on these runs' e_p."""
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


def _fmt(v, nd=2) -> str:
    return f"{v:.{nd}f}"


def readme(out: Path) -> str:
    """The README of ``out`` from its CSVs and JSON (and the defaults' stability run)."""
    robust = json.loads((out / "stability" / "identification.json").read_text())
    default = json.loads((ROOT / "results/stability/cmpx_stability/identification.json")
                         .read_text())
    ratio = pd.read_csv(out / "stability" / "stability.csv")
    band = robust["band"]
    inb = ratio[(ratio.omega >= band[0]) & (ratio.omega <= band[1])]
    chk = pd.read_csv(out / "long_run_checks.csv")
    proto = pd.read_csv(out / "protocols.csv")
    g, d = robust["gamma_configured"], robust["q_filter_design"]
    gd = default["gamma_configured"]
    lines = [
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
    lines += variants_section(out)
    lines += held_section(out)
    rb, df = chk[chk.law == "robust"], chk[chk.law == "default"]
    lines += [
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
        *entry_section(out, float(pd.read_csv(out / "long_run_robust.csv").e_c.iloc[0])),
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
    return "\n".join(lines)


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
                     f"{_static_compliance(r):.2f} | "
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


def _static_compliance(record: dict) -> float:
    """T(0) times the axis' stiffness K_p (C(0)) of an identification.json."""
    T, C = record["plant"]["closed_loop"], record["plant"]["controller"]
    return (T["num"][-1] / T["den"][-1]) * (C["num"][-1] / C["den"][-1])


def entry_section(out: Path, e_c: float) -> list[str]:
    """The README's section on ``entry.csv`` (empty when there is none)."""
    if not (out / "entry.csv").exists():
        return []
    summary = entry_summary(pd.read_csv(out / "entry.csv"), e_c)
    summary.to_csv(out / "entry_summary.csv", index=False, float_format="%.6g")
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


def variant_runs(out: Path) -> None:
    """Step 5: the robust law's long run in each variant of :data:`VARIANTS`."""
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, overrides) in enumerate(VARIANTS.items()):
            run_dir = Path(tmp) / f"variant{k}"
            cmpx("learn", *LAWS["robust"], "learner.stop_at_e_c=false",
                 f"learner.max_epochs={EPOCHS}", "log.mcap=false", *overrides,
                 f"hydra.run.dir={run_dir}")
            frames.append(pd.read_csv(run_dir / "epochs.csv")[LONG_COLUMNS].assign(variant=name))
    pd.concat(frames).to_csv(out / "long_run_robust_variants.csv", index=False)


def variant_checks(out: Path) -> pd.DataFrame | None:
    """The checks of the robust long run as configured (seed 0, step 2) and in
    every variant, or None without step 5's CSV."""
    path = out / "long_run_robust_variants.csv"
    if not path.exists():
        return None
    runs = {"seed 0 (as configured)": pd.read_csv(out / "long_run_robust.csv")}
    variants = pd.read_csv(path)
    runs.update({name: variants[variants.variant == name] for name in VARIANTS})
    return pd.concat([checks(g, "robust").assign(variant=name) for name, g in runs.items()])


def variants_section(out: Path) -> list[str]:
    """The README's lines on step 5 (none without its CSV)."""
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


def held_runs(out: Path) -> None:
    """Step 6 of the module docstring: ``held_fixed.csv``."""
    from cmpx.analysis.compose import compose_conf
    from cmpx.execution import LearningGains
    from cmpx.learner import Setup, learn_holes
    from cmpx.protocols import zeros

    frames = []
    for seed in HELD_SEEDS:
        common = ["learner=robust", "learner.stop_at_e_c=false", f"learner.max_epochs={EPOCHS}",
                  f"seed={seed}"]
        setup = Setup.from_conf(compose_conf(common))
        holes = list(range(len(setup.holes)))
        learned = learn_holes(setup, holes, zeros(setup, len(holes)), "zero")
        held = Setup.from_conf(compose_conf([*common, "learner.q_filter_cutoff=null"]))
        # Epochs 51-100 of the seed's noise stream: draws the learning never saw.
        draw = held.sensor_noise
        held.sensor_noise = lambda h, epoch, draw=draw: draw(h, epoch + EPOCHS)
        fixed = learn_holes(held, holes, np.stack([r.last_weights for r in learned]),
                            "robust law, epoch 50", learning=LearningGains(0.0, 0.0, 0.0, 0.0))
        e_c = setup.e_c_of(holes)
        for phase, results, first in (("learning", learned, 1), ("held fixed", fixed, EPOCHS + 1)):
            for r in results:
                frames.append(pd.DataFrame({
                    "seed": seed, "phase": phase, "hole": r.hole,
                    "epoch": np.arange(first, first + len(r.e_p)), "e_p": r.e_p,
                    "e_c": e_c[r.hole]}))
    pd.concat(frames)[HELD_COLUMNS].to_csv(out / "held_fixed.csv", index=False,
                                           float_format="%.9g")


def held_checks(out: Path) -> pd.DataFrame | None:
    """The checks of each phase and seed of step 6, with the largest e_p over the
    smallest; None without step 6's CSV."""
    path = out / "held_fixed.csv"
    if not path.exists():
        return None
    rows = []
    for (seed, phase), g in pd.read_csv(path).groupby(["seed", "phase"], sort=False):
        c = checks(g, "robust" if phase == "learning" else "robust, TP held fixed").assign(
            seed=seed, phase=phase)
        e_p = g.groupby("hole")["e_p"]
        # Over a learning run the ratio is the learning's, not the noise's.
        c["max_over_min"] = ((e_p.max() / e_p.min()).to_numpy() if phase == "held fixed"
                             else np.nan)
        rows.append(c)
    return pd.concat(rows)


def held_section(out: Path) -> list[str]:
    """The README's lines on step 6 (none without its CSV)."""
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


def write_outputs(out: Path) -> None:
    """long_run_checks.csv, protocols.csv, long_run.png and README.md from the runs' CSVs."""
    longs = {law: pd.read_csv(out / f"long_run_{law}.csv") for law in LAWS}
    pd.concat([checks(long, law) for law, long in longs.items()]).to_csv(
        out / "long_run_checks.csv", index=False, float_format="%.6g")
    variants = variant_checks(out)
    if variants is not None:
        variants.to_csv(out / "variants_checks.csv", index=False, float_format="%.6g")
    held = held_checks(out)
    if held is not None:
        held.to_csv(out / "held_fixed_checks.csv", index=False, float_format="%.6g")
    protocols_table(out / "fig5" / "table.csv", ROOT / "results/fig5/table.csv").to_csv(
        out / "protocols.csv", index=False, float_format="%.6g")
    floor_model(json.loads((out / "stability" / "identification.json").read_text())).to_csv(
        out / "floor_model.csv", index=False, float_format="%.6g")
    figure(out, longs)
    (out / "README.md").write_text(readme(out))


#: The rotation axes of step 1 (the orientation channel's check).
ROT_AXES = ("rx", "ry", "rz")


def stability_runs(out: Path) -> None:
    """Step 1: ``cmpx stability learner=robust`` on z and on each rotation axis."""
    out.mkdir(parents=True, exist_ok=True)
    cmpx("stability", "learner=robust", f"hydra.run.dir={out / 'stability'}")
    for axis in ROT_AXES:
        cmpx("stability", "learner=robust", f"stability.axis={axis}",
             f"hydra.run.dir={out / f'stability_{axis}'}")
    # the same without the joints' friction, to see what it does to the rotation loop
    for axis in ROT_AXES:
        cmpx("stability", "learner=robust", f"stability.axis={axis}", "robot.frictionloss=0",
             f"hydra.run.dir={out / f'stability_{axis}_nofriction'}")


def run(out: Path, jobs: int) -> None:
    """Every step of the module docstring, then :func:`write_outputs`."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    stability_runs(out)
    with tempfile.TemporaryDirectory() as tmp:
        for law, overrides in LAWS.items():
            run_dir = Path(tmp) / law
            cmpx("learn", *overrides, "learner.stop_at_e_c=false",
                 f"learner.max_epochs={EPOCHS}", "log.mcap=false", f"hydra.run.dir={run_dir}")
            epochs = pd.read_csv(run_dir / "epochs.csv")
            epochs[LONG_COLUMNS].to_csv(out / f"long_run_{law}.csv", index=False)
    fig5 = out / "fig5"
    if fig5.exists():
        shutil.rmtree(fig5)
    subprocess.run([sys.executable, str(HERE / "reproduce_fig5.py"), "--out", str(fig5),
                    "--jobs", str(jobs), "learner=robust"], check=True, cwd=ROOT)
    entry(out)
    variant_runs(out)
    held_runs(out)
    write_outputs(out)
    print(f"robust.py: {time.perf_counter() - start:.0f} s; outputs in {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "robust")
    parser.add_argument("--jobs", type=int, default=1, help="reproduce_fig5.py's --jobs")
    parser.add_argument("--entry", action="store_true",
                        help="only step 4 (entry.csv), then rewrite the README")
    parser.add_argument("--from-csv", action="store_true",
                        help="only rewrite README.md, the checks and the figure")
    parser.add_argument("--stability", action="store_true",
                        help="only step 1 (cmpx stability), then rewrite the README")
    parser.add_argument("--variants", action="store_true",
                        help="only step 5 (other seeds, sensor noise off or in part), then rewrite "
                        "the README")
    parser.add_argument("--held", action="store_true",
                        help="only step 6 (a TP held fixed after 50 epochs), then rewrite "
                        "the README")
    args = parser.parse_args(argv)
    if args.held:
        held_runs(args.out)
        write_outputs(args.out)
    elif args.variants:
        variant_runs(args.out)
        write_outputs(args.out)
    elif args.entry:
        entry(args.out)
        write_outputs(args.out)
    elif args.stability:
        stability_runs(args.out)
        write_outputs(args.out)
    elif args.from_csv:
        write_outputs(args.out)
    else:
        run(args.out, args.jobs)
    print((args.out / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
