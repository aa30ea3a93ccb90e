"""Long-run behaviour of the learner: keep learning 30 epochs past convergence.

At a few holes (default 0, 6, 12: the near tip, the centre, the far tip) each
hole is learned from an empty database (initial TP zero) at the config's
settings and, once e_p <= e_c is first met, learned on for ``--extra-epochs``
more epochs (``learn_holes(..., extra_epochs=30)``). The question (issue 4,
item 6): does e_p stay below e_c, or does it drift up / oscillate, as the
feasibility probe saw after ~10 epochs and with beta_t = 20?

    python experiments/long_run.py                     # defaults
    python experiments/long_run.py --overrides learner.max_covariance=null \\
        --suffix uncapped                              # eq 14 as printed

Writes ``<out>/long_run[_<suffix>].csv`` (hole, epoch, e_p, e_c, converged_at
(0: never converged), and per execution the max error, final depth, max
contact force, the 1-10 Hz oscillation of the tracking error, the largest
|tau_f|, saturated steps, failed) and ``<out>/long_run[_<suffix>].png`` (e_p vs
epoch per hole, e_c, the convergence epochs, missed insertions; the
oscillation below), and prints one line per hole: the convergence epoch,
whether e_p stayed <= e_c for every epoch after it (and the first epoch it did
not), the max and final e_p after it, the trend (least-squares slope of e_p
over the last ``--tail`` epochs), missed insertions, and how the oscillation
and the TP's size changed from convergence to the last epoch.
Deterministic: the simulation and the learner have no randomness.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.config import CmpxConf  # noqa: E402
from cmpx.learner import EpochReport, Setup, learn_holes  # noqa: E402

COLUMNS = ["hole", "epoch", "e_p", "e_c", "converged_at", "max_error_mm", "final_depth_mm",
           "max_contact_force_n", "osc_mm", "osc_hz", "tau_f_max_nm", "saturated_steps",
           "failed"]
SUMMARY_COLUMNS = ["hole", "converged_at", "epochs_after", "stayed_below", "epochs_above",
                   "first_above", "max_after", "final", "slope", "missed", "osc_at_conv",
                   "osc_final", "osc_hz_final", "tau_f_at_conv", "tau_f_final",
                   "saturated_epochs", "failed"]
#: The band of the oscillation measure [Hz]: above the movement's own content
#: (a 2 s approach, a 1.5 s descent), below the 100 Hz log's Nyquist.
OSC_BAND = (1.0, 10.0)


def compose_conf(overrides: list[str]) -> CmpxConf:
    """The validated config of ``cmpx learn`` with these Hydra overrides."""
    from hydra import compose, initialize_config_module

    from cmpx.config import register, to_conf

    register()
    with initialize_config_module("cmpx.configs", version_base="1.3"):
        return to_conf(compose("learn", overrides=list(overrides)))


def oscillation(t: np.ndarray, e: np.ndarray, band=OSC_BAND) -> tuple[float, float]:
    """(RMS amplitude [m], peak frequency [Hz]) of the tracking error ``e``
    (K, 3), sampled at ``t`` (K,), in ``band``, after removing a linear trend.
    The growing ~2 Hz oscillation the probe saw shows here before it shows in e_p."""
    if len(t) < 4:
        return float("nan"), float("nan")
    dt = float(t[1] - t[0])
    x = _detrend(t, e)
    spec = np.fft.rfft(x, axis=0)
    f = np.fft.rfftfreq(len(t), dt)
    keep = (f >= band[0]) & (f <= band[1])
    if not keep.any():
        return float("nan"), float("nan")
    # Parseval: the band's share of the mean square, summed over x, y, z
    power = (np.abs(spec) ** 2).sum(axis=1) * 2 / len(t) ** 2
    rms = float(np.sqrt(power[keep].sum()))
    return rms, float(f[keep][np.argmax(power[keep])])


def _detrend(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    A = np.stack([np.ones_like(t), t], axis=1)
    coef, *_ = np.linalg.lstsq(A, e, rcond=None)
    return e - A @ coef


def collect(conf: CmpxConf, holes: list[int], extra_epochs: int) -> pd.DataFrame:
    """Learn ``holes`` from zero TPs, ``extra_epochs`` past convergence; one row
    per (hole, epoch), columns COLUMNS.

    Besides e_p: the execution's max tracking error, final depth below the
    hole's top (about ``task.insertion_depth`` when the peg went in, ~0 when it
    sat on the surface) and max contact force; ``osc_mm``/``osc_hz``, the
    1-10 Hz part of the tracking error (:func:`oscillation`); ``tau_f_max_nm``,
    the largest |tau_f| of any joint during the execution (the TP's size).
    """
    setup = Setup.from_conf(conf)
    rows: list[dict] = []

    def on_epoch(report: EpochReport) -> None:
        ex = report.execution
        for b, hole in enumerate(report.holes):
            osc, hz = oscillation(ex.log["t"][b], ex.log["e"][b])
            rows.append({"hole": int(hole), "epoch": int(report.epochs[b]),
                         "e_p": float(ex.e_p[b]),
                         "max_error_mm": 1e3 * float(ex.max_error[b]),
                         "final_depth_mm": 1e3 * float(ex.final_depth[b]),
                         "max_contact_force_n": float(ex.max_contact_force[b]),
                         "osc_mm": 1e3 * osc, "osc_hz": hz,
                         "tau_f_max_nm": float(np.abs(ex.log["tau_f"][b]).max()),
                         "saturated_steps": int(ex.saturated_steps[b]),
                         "failed": bool(ex.failed[b])})

    initial = np.zeros((len(holes), conf.learner.n_kernels, setup.model.nu))
    results = learn_holes(setup, holes, initial, "zero", on_epoch=on_epoch,
                          extra_epochs=extra_epochs)
    converged_at = {r.hole: (r.epochs if r.converged else 0) for r in results}
    df = pd.DataFrame(rows)
    df["e_c"] = conf.learner.e_c
    df["converged_at"] = df["hole"].map(converged_at).astype(int)
    return df.sort_values(["hole", "epoch"], kind="stable").reset_index(drop=True)[COLUMNS]


def summarize(df: pd.DataFrame, tail: int = 15, insertion_depth_mm: float = 35.0) -> pd.DataFrame:
    """Per hole: what e_p did after its convergence epoch (columns SUMMARY_COLUMNS).

    first_above: the first epoch after convergence with e_p > e_c (0: none);
    slope: least-squares slope of e_p over the last ``tail`` epochs run
    (e_p units per epoch), NaN with fewer than 2 epochs after convergence;
    missed: epochs after convergence whose final depth is less than half
    ``insertion_depth_mm`` (the peg did not go in); osc_*, tau_f_*: the
    oscillation and TP size at the convergence epoch and at the last epoch.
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


def plot(df: pd.DataFrame, path: Path, title: str, insertion_depth_mm: float = 35.0) -> None:
    """Top: e_p per hole (log y), e_c, the convergence epochs (stars), the
    executions whose peg did not go in (crosses). Bottom: the 1-10 Hz
    oscillation of the tracking error."""
    e_c = float(df["e_c"].iloc[0])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                  gridspec_kw={"height_ratios": [2.2, 1]})
    for k, (hole, g) in enumerate(df.groupby("hole", sort=True)):
        color = f"C{k}"
        ax.plot(g["epoch"], g["e_p"], "-o", ms=3, color=color, label=f"hole {hole}")
        ax2.plot(g["epoch"], g["osc_mm"], "-", color=color)
        c = int(g["converged_at"].iloc[0])
        if c:
            y = float(g.loc[g["epoch"] == c, "e_p"].iloc[0])
            ax.plot([c], [y], marker="*", ms=14, color=color, mec="k", zorder=5)
            for a in (ax, ax2):
                a.axvline(c, color=color, lw=0.8, ls=":")
        miss = g[g["final_depth_mm"] < 0.5 * insertion_depth_mm]
        ax.plot(miss["epoch"], miss["e_p"], "x", ms=9, mew=2, color=color, zorder=6)
    ax.axhline(e_c, color="k", ls="--", lw=1, label=f"e_c = {e_c:g}")
    ax.set_yscale("log")
    ax.set_ylabel("e_p (eq 21) [m, summed over steps]")
    ax.set_title(title, fontsize=9)
    ax.plot([], [], "k*", ms=10, ls="none", label="first e_p <= e_c")
    ax.plot([], [], "kx", ms=8, mew=2, ls="none", label="peg not inserted")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax2.set_xlabel("epoch")
    ax2.set_yscale("log")
    ax2.set_ylabel("1-10 Hz error RMS [mm]")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(overrides: list[str], holes: list[int], extra_epochs: int, out: Path,
        suffix: str = "", tail: int = 15) -> tuple[pd.DataFrame, pd.DataFrame, Path, Path]:
    """The script's core: learn, write the CSV and PNG; (curves, summary, csv, png)."""
    conf = compose_conf(overrides)
    out.mkdir(parents=True, exist_ok=True)
    stem = "long_run" + (f"_{suffix}" if suffix else "")
    df = collect(conf, holes, extra_epochs)
    summary = summarize(df, tail, 1e3 * conf.task.insertion_depth)
    csv, png = out / f"{stem}.csv", out / f"{stem}.png"
    df.to_csv(csv, index=False)
    label = " ".join(overrides) if overrides else "defaults"
    lc = conf.learner
    plot(df, png, f"long run ({label}), {extra_epochs} epochs past convergence\n"
         f"alpha_t={lc.alpha_t:g}, beta_t={lc.beta_t:g}, max_covariance={lc.max_covariance}, "
         f"kernel_width={lc.kernel_width}",
         1e3 * conf.task.insertion_depth)
    return df, summary, csv, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--holes", type=int, nargs="+", default=[0, 6, 12],
                        help="indices into task.holes (default: 0 6 12)")
    parser.add_argument("--extra-epochs", type=int, default=30,
                        help="epochs to keep learning past convergence")
    parser.add_argument("--tail", type=int, default=15, help="epochs of the trend fit")
    parser.add_argument("--overrides", nargs="*", default=[], help="Hydra overrides")
    parser.add_argument("--suffix", default="", help="output file suffix, e.g. uncapped")
    parser.add_argument("--out", type=Path, default=Path("results/long_run"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    df, summary, csv, png = run(args.overrides, args.holes, args.extra_epochs, args.out,
                                args.suffix, args.tail)
    label = " ".join(args.overrides) if args.overrides else "defaults"
    print(format_table(summary, float(df["e_c"].iloc[0]), args.extra_epochs, args.tail, label))
    print(f"wall time {time.perf_counter() - start:.1f} s; wrote {csv} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
