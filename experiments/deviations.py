"""The measured effect of each deviation from the paper's printed parameters.

Protocol (a) (every selected hole learned from an empty database, all in one
batch) under a few variants of the learner:

    defaults        this project's defaults: widths tied to the centre spacing,
                    P capped at 1 (max_covariance=1), alpha_t = beta_t = 20
    width_d1        kernel_width=1.0: the paper's printed d = 1 of eq 5
    uncapped_b20    max_covariance=null (eq 14 as printed), beta_t = 20 (the paper's gains)
    uncapped_b5     max_covariance=null, beta_t = 5 (the feasibility probe's gains)
    capped_b5       max_covariance=1, beta_t = 5

Each variant runs all ``--epochs`` epochs without stopping (``learner.e_c``
tiny for the run: learning does not depend on e_c, which only decides when to
stop), and the epoch counts are computed afterwards from the e_p curves
against the calibrated e_c frozen in the config: a hole's count is the first
epoch with e_p <= e_c, or ``--epochs`` if none (the learner's convention, so
the mean is then a lower bound and the converged count says so).

    python experiments/deviations.py                    # all variants, 20 epochs
    python experiments/deviations.py --variants defaults width_d1

Writes ``<out>/deviations.csv`` (one row per variant), ``<out>/curves.csv``
(variant, hole, epoch, e_p, final_depth_mm, saturated_steps, failed) and
``<out>/deviations.png`` (mean e_p vs epoch per variant, log y, e_c), and
prints a table. The variants run one after another. Deterministic.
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

#: name -> (what it is, Hydra overrides).
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "defaults": ("h_i from spacing, P cap 1, beta_t 20", []),
    "width_d1": ("kernel_width = 1 (paper's d)", ["learner.kernel_width=1.0"]),
    "uncapped_b20": ("eq 14 as printed, beta_t 20 (paper)",
                     ["learner.max_covariance=null", "learner.beta_t=20"]),
    "uncapped_b5": ("eq 14 as printed, beta_t 5 (probe)",
                    ["learner.max_covariance=null", "learner.beta_t=5"]),
    "capped_b5": ("P cap 1, beta_t 5", ["learner.max_covariance=1.0", "learner.beta_t=5"]),
}
REPORT_EPOCHS = (1, 5, 10, 20)
CURVE_COLUMNS = ["variant", "hole", "epoch", "e_p", "final_depth_mm", "saturated_steps",
                 "failed"]


def summary_columns(report_epochs=REPORT_EPOCHS) -> list[str]:
    return (["variant", "description", "overrides", "e_c", "holes", "epochs_run",
             "epochs_mean", "epochs_sem", "converged"]
            + [f"e_p_mean_{e}" for e in report_epochs]
            + ["e_p_mean_min", "epoch_of_min", "drift", "holes_relapsed", "holes_missed_end",
               "holes_rose",
               "holes_saturated", "holes_failed", "diverged", "wall_s"])


def compose_conf(overrides: list[str]) -> CmpxConf:
    """The validated config of ``cmpx learn`` with these Hydra overrides."""
    from hydra import compose, initialize_config_module

    from cmpx.config import register, to_conf

    register()
    with initialize_config_module("cmpx.configs", version_base="1.3"):
        return to_conf(compose("learn", overrides=list(overrides)))


def curves_of(conf: CmpxConf, variant: str) -> pd.DataFrame:
    """Protocol (a) at ``conf`` for all learner.max_epochs epochs (``conf``'s e_c
    must be tiny so that no hole stops); rows CURVE_COLUMNS."""
    setup = Setup.from_conf(conf)
    only = conf.task.only
    holes = list(range(len(setup.holes))) if only is None else list(only)
    rows: list[dict] = []

    def on_epoch(report: EpochReport) -> None:
        ex = report.execution
        for b, hole in enumerate(report.holes):
            rows.append({"variant": variant, "hole": int(hole), "epoch": int(report.epochs[b]),
                         "e_p": float(ex.e_p[b]),
                         "final_depth_mm": 1e3 * float(ex.final_depth[b]),
                         "saturated_steps": int(ex.saturated_steps[b]),
                         "failed": bool(ex.failed[b])})

    initial = np.zeros((len(holes), conf.learner.n_kernels, setup.model.nu))
    learn_holes(setup, holes, initial, "zero", on_epoch=on_epoch)
    df = pd.DataFrame(rows, columns=CURVE_COLUMNS)
    return df.sort_values(["hole", "epoch"], kind="stable").reset_index(drop=True)


def epochs_at(wide: np.ndarray, e_c: float) -> tuple[np.ndarray, np.ndarray]:
    """(epochs, converged) per hole from curves (H, E) (NaN after a failure):
    the first epoch with e_p <= e_c, else E."""
    below = np.nan_to_num(wide, nan=np.inf) <= e_c
    converged = below.any(axis=1)
    return np.where(converged, below.argmax(axis=1) + 1, wide.shape[1]), converged


def summarize(variant: str, curves: pd.DataFrame, e_c: float, epochs_run: int,
              report_epochs=REPORT_EPOCHS, insertion_depth_mm: float = 35.0) -> dict:
    """One row of deviations.csv from a variant's curves.

    drift: mean e_p at the last epoch over its minimum over the epochs (1: no
    upward drift); holes_relapsed: holes that met e_c and exceeded it again at
    a later epoch; holes_missed_end: holes whose peg did not go in (final depth
    under half ``insertion_depth_mm``) at the last epoch; holes_rose: holes
    whose e_p at some epoch after the first exceeds their epoch-1 value
    (learning made the tracking worse than no TP);
    holes_saturated: holes with a torque-limited step in any epoch;
    diverged: any hole rose, saturated or failed.
    """
    wide = curves.pivot_table(index="hole", columns="epoch", values="e_p")
    wide = wide.reindex(columns=range(1, epochs_run + 1)).to_numpy()
    epochs, converged = epochs_at(wide, e_c)
    n = len(epochs)
    mean_curve = np.nanmean(wide, axis=0)
    rose = (np.nan_to_num(wide[:, 1:], nan=-np.inf) > wide[:, :1]).any(axis=1)
    later = np.arange(epochs_run)[None, :] >= epochs[:, None]  # epochs after the first <= e_c
    relapsed = converged & (later & (np.nan_to_num(wide, nan=-np.inf) > e_c)).any(axis=1)
    sat = curves.groupby("hole")["saturated_steps"].max() > 0
    failed = curves.groupby("hole")["failed"].any()
    last_rows = curves.sort_values("epoch").groupby("hole").tail(1)
    missed = int((last_rows["final_depth_mm"] < 0.5 * insertion_depth_mm).sum())
    row = {"variant": variant, "description": VARIANTS.get(variant, ("", []))[0],
           "overrides": " ".join(VARIANTS.get(variant, ("", []))[1]), "e_c": e_c,
           "holes": n, "epochs_run": epochs_run,
           "epochs_mean": float(epochs.mean()),
           "epochs_sem": float(epochs.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
           "converged": int(converged.sum())}
    for e in report_epochs:
        row[f"e_p_mean_{e}"] = float(mean_curve[e - 1]) if e <= epochs_run else float("nan")
    k = int(np.nanargmin(mean_curve))
    last = mean_curve[~np.isnan(mean_curve)][-1]
    row.update({"e_p_mean_min": float(mean_curve[k]), "epoch_of_min": k + 1,
                "drift": float(last / mean_curve[k]), "holes_relapsed": int(relapsed.sum()),
                "holes_missed_end": missed,
                "holes_rose": int(rose.sum()), "holes_saturated": int(sat.sum()),
                "holes_failed": int(failed.sum()),
                "diverged": bool(rose.any() or sat.any() or failed.any())})
    return row


def format_table(summary: pd.DataFrame, report_epochs=REPORT_EPOCHS) -> str:
    e_c = summary["e_c"].iloc[0]
    head = "  ".join(f"{'e_p@' + str(e):>7}" for e in report_epochs)
    lines = [f"protocol (a), {summary['holes'].iloc[0]} holes, "
             f"{summary['epochs_run'].iloc[0]} epochs run, counted against e_c = {e_c:g} "
             "(not converged: counted as the epochs run)",
             f"  {'variant':<13} {'epochs':>13}  {'conv':>5}  {head}  {'min (ep)':>12}  "
             "drift  relapsed  missed@end  rose  sat  fail  diverged"]
    for r in summary.to_dict("records"):
        eps = "  ".join(f"{r[f'e_p_mean_{e}']:7.2f}" for e in report_epochs)
        lines.append(
            f"  {r['variant']:<13} {r['epochs_mean']:6.2f} +- {r['epochs_sem']:4.2f}  "
            f"{str(r['converged']) + '/' + str(r['holes']):>5}  {eps}  "
            f"{r['e_p_mean_min']:7.2f} ({r['epoch_of_min']:2d})  {r['drift']:5.2f}  "
            f"{r['holes_relapsed']:8d}  {r['holes_missed_end']:10d}  {r['holes_rose']:4d}  "
            f"{r['holes_saturated']:3d}  {r['holes_failed']:4d}  "
            f"{'YES' if r['diverged'] else 'no':>8}")
    return "\n".join(lines)


def plot(curves: pd.DataFrame, summary: pd.DataFrame, path: Path) -> None:
    e_c = float(summary["e_c"].iloc[0])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for k, r in enumerate(summary.to_dict("records")):
        g = curves[curves["variant"] == r["variant"]]
        stats = g.groupby("epoch")["e_p"].agg(["mean", "min", "max"])
        ax.plot(stats.index, stats["mean"], "-o", ms=3, color=f"C{k}",
                label=f"{r['variant']}: {r['description']}")
        ax.fill_between(stats.index, stats["min"], stats["max"], color=f"C{k}", alpha=0.12)
    ax.axhline(e_c, color="k", ls="--", lw=1, label=f"e_c = {e_c:g}")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("mean e_p over the holes (band: min-max)")
    ax.set_title(f"Protocol (a), {summary['holes'].iloc[0]} holes from an empty database: "
                 "deviations from the paper's parameters", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(variants: list[str], out: Path, epochs: int = 20, overrides: list[str] | None = None,
        report_epochs=REPORT_EPOCHS, log=print) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The script's core: every variant in turn; writes the CSVs and the PNG;
    returns (summary, curves)."""
    overrides = list(overrides or [])
    out.mkdir(parents=True, exist_ok=True)
    rows, all_curves = [], []
    for name in variants:
        extra = VARIANTS[name][1]
        e_c = compose_conf([*overrides, *extra]).learner.e_c  # the calibrated, frozen one
        conf = compose_conf([*overrides, *extra, "learner.e_c=1e-9",
                             f"learner.max_epochs={epochs}"])
        start = time.perf_counter()
        curves = curves_of(conf, name)
        row = summarize(name, curves, e_c, epochs, report_epochs,
                        1e3 * conf.task.insertion_depth)
        row["wall_s"] = round(time.perf_counter() - start, 1)
        log(f"{name}: {row['epochs_mean']:.2f} +- {row['epochs_sem']:.2f} epochs, "
            f"{row['converged']}/{row['holes']} converged ({row['wall_s']:.0f} s)")
        rows.append(row)
        all_curves.append(curves)
    summary = pd.DataFrame(rows, columns=summary_columns(report_epochs))
    curves = pd.concat(all_curves, ignore_index=True)
    summary.to_csv(out / "deviations.csv", index=False)
    curves.to_csv(out / "curves.csv", index=False)
    plot(curves, summary, out / "deviations.png")
    return summary, curves


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--epochs", type=int, default=20, help="epochs run per variant")
    parser.add_argument("--overrides", nargs="*", default=[],
                        help="Hydra overrides applied to every variant (e.g. nthread=1)")
    parser.add_argument("--out", type=Path, default=Path("results/deviations"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    summary, _ = run(args.variants, args.out, args.epochs, args.overrides)
    print(format_table(summary))
    print(f"wall time {time.perf_counter() - start:.1f} s; wrote {args.out}/deviations.csv, "
          f"curves.csv, deviations.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
