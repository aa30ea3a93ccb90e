"""Long-run behaviour of the learner: keep learning 30 epochs past convergence.

At a few holes (default 0, 6, 12: the near tip, the centre, the far tip) each
hole is learned from an empty database (initial TP zero) and, once e_p <= e_c
is first met, learned on for ``--extra-epochs`` more epochs
(``learner.stop_at_e_c=false``). Does e_p stay below e_c, or does it drift up
or oscillate?

    python experiments/long_run.py                     # every setting of results/long_run
    python experiments/long_run.py --settings b5       # one of them
    python experiments/long_run.py --overrides learner.alpha_t=10 --suffix a10
    python experiments/long_run.py --from-csv          # redraw from the CSVs

The settings (``cmpx.analysis.long_run.SETTINGS``): the defaults, ``uncapped``
(eq 14 as printed), ``b5`` (beta_t = 5), ``uncapped_b5``. ``--overrides``
apply to every setting; with ``--suffix`` they are one setting of their own.
Writes ``<out>/long_run[_<suffix>].csv`` (hole, epoch, e_p, e_c, converged_at
(0: never converged), and per execution the max error, final depth, max
contact force, the 1-10 Hz oscillation of the tracking error, the largest
|tau_f|, saturated steps, failed) and ``<out>/long_run[_<suffix>].png`` (e_p vs
epoch per hole, e_c, the convergence epochs, missed insertions; the
oscillation below), prints one table per setting (the convergence epoch,
whether e_p stayed <= e_c after it and the first epoch it did not, the max
and final e_p after it, the trend over the last ``--tail`` epochs, missed
insertions, how the oscillation and the TP's size changed), and when every
setting ran, ``<out>/README.md`` with those tables. Deterministic.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.compose import OverrideError, compose_conf  # noqa: E402
from cmpx.analysis.long_run import (  # noqa: E402
    COLUMNS,
    SETTINGS,
    SUMMARY_COLUMNS,
    collect,
    format_table,
    summarize,
)
from cmpx.output.atomic import atomic_open, atomic_write  # noqa: E402

__all__ = ["COLUMNS", "SUMMARY_COLUMNS", "main", "run"]

README = """# Long-run behaviour: {extra} epochs past convergence

Written by `{command}` (this file included),
at holes {holes}, e_c = {e_c:g}: each hole learned from an empty database
and, after its first e_p <= e_c, {extra} epochs more (`learner.stop_at_e_c=false`).
Each CSV row: one epoch of one hole (e_p, max error, final depth, max contact
force, the RMS of the 1-10 Hz tracking error "osc", its frequency, max |tau_f|,
saturated steps); each PNG: e_p per hole (star: convergence, cross: peg not
inserted) above the oscillation. The tables the script printed:

```
{printed}
```
"""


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
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def draw(df: pd.DataFrame, conf, png: Path, label: str, extra_epochs: int) -> None:
    """:func:`plot` with the setting's title."""
    lc = conf.learner
    plot(df, png, f"long run ({label}), {extra_epochs} epochs past convergence\n"
         f"alpha_t={lc.alpha_t:g}, beta_t={lc.beta_t:g}, max_covariance={lc.max_covariance}, "
         f"kernel_width={lc.kernel_width}",
         1e3 * conf.task.insertion_depth)


def run(overrides: list[str], holes: list[int], extra_epochs: int, out: Path,
        suffix: str = "", tail: int = 15,
        label: str | None = None) -> tuple[pd.DataFrame, pd.DataFrame, Path, Path]:
    """One setting: learn, write the CSV and PNG.

    Parameters
    ----------
    overrides : list of str
        Hydra overrides of ``cmpx learn``.
    holes : list of int
    extra_epochs : int
        Epochs past the first e_p <= e_c.
    out : Path
        The output directory (made if missing).
    suffix : str
        ``long_run_<suffix>.csv``; none: ``long_run.csv``.
    tail : int
        Epochs of the trend fit.
    label : str, optional
        The setting's name in titles; default the overrides, or "defaults".

    Returns
    -------
    curves, summary : DataFrame
    csv, png : Path
    """
    df, conf = collect(overrides, holes, extra_epochs)
    out.mkdir(parents=True, exist_ok=True)
    csv, png = _paths(out, suffix)
    with atomic_open(csv, newline="") as f:
        df.to_csv(f, index=False)
    draw(df, conf, png, label or " ".join(overrides) or "defaults", extra_epochs)
    return df, summarize(df, tail, 1e3 * conf.task.insertion_depth), csv, png


def _paths(out: Path, suffix: str) -> tuple[Path, Path]:
    stem = "long_run" + (f"_{suffix}" if suffix else "")
    return out / f"{stem}.csv", out / f"{stem}.png"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--holes", type=int, nargs="+", default=[0, 6, 12],
                        help="indices into task.holes (default: 0 6 12)")
    parser.add_argument("--extra-epochs", type=int, default=30,
                        help="epochs to keep learning past convergence")
    parser.add_argument("--tail", type=int, default=15, help="epochs of the trend fit")
    parser.add_argument("--settings", nargs="+", choices=[s or "defaults" for s in SETTINGS],
                        help="which of the settings (default: all)")
    parser.add_argument("--overrides", nargs="*", default=[],
                        help="Hydra overrides for every setting (e.g. nthread=1)")
    parser.add_argument("--suffix", help="one setting of its own: --overrides, long_run_SUFFIX.*")
    parser.add_argument("--out", type=Path, default=Path("results/long_run"))
    parser.add_argument("--from-csv", action="store_true",
                        help="no simulation: redraw the figures, the tables and README.md "
                             "from the CSVs in --out")
    args = parser.parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    if args.extra_epochs < 0:
        parser.error("--extra-epochs must be >= 0")
    if args.suffix is not None and args.settings:
        parser.error("--suffix and --settings exclude each other")
    if args.suffix is not None:
        runs = [(args.suffix, list(args.overrides), None)]
    else:
        chosen = ([("" if s == "defaults" else s) for s in args.settings] if args.settings
                  else list(SETTINGS))
        runs = [(s, [*args.overrides, *SETTINGS[s]], " ".join(SETTINGS[s]) or "defaults")
                for s in chosen]
    try:
        for _, overrides, _ in runs:
            conf = compose_conf(overrides)
            if any(not 0 <= h < len(conf.task.holes) for h in args.holes):
                raise OverrideError(f"--holes: an index is out of range for "
                                    f"{len(conf.task.holes)} holes")
    except OverrideError as exc:
        print(f"long_run.py: error: {exc}", file=sys.stderr)
        return 2
    tables = []
    for suffix, overrides, label in runs:
        start = time.perf_counter()
        label = label or " ".join(overrides) or "defaults"
        if args.from_csv:
            csv, png = _paths(args.out, suffix)
            try:
                df = pd.read_csv(csv)
            except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
                print(f"long_run.py: error: {csv}: {type(exc).__name__}", file=sys.stderr)
                return 2
            conf = compose_conf(overrides)
            draw(df, conf, png, label, args.extra_epochs)
            summary = summarize(df, args.tail, 1e3 * conf.task.insertion_depth)
        else:
            df, summary, csv, png = run(overrides, args.holes, args.extra_epochs, args.out,
                                        suffix, args.tail, label)
        table = format_table(summary, float(df["e_c"].iloc[0]), args.extra_epochs, args.tail,
                             label)
        tables.append(table)
        print(table)
        print(f"wall time {time.perf_counter() - start:.1f} s; wrote {csv} and {png}", flush=True)
    if args.suffix is None and not args.settings:
        readme = args.out / "README.md"
        command = ["python experiments/long_run.py", *(a for a in given if a != "--from-csv")]
        holes = sorted(df["hole"].unique().tolist()) if args.from_csv else args.holes
        atomic_write(readme, README.format(
            extra=args.extra_epochs, holes=", ".join(map(str, holes)),
            e_c=float(df["e_c"].iloc[0]), printed="\n".join(tables),
            command=" ".join(command)))
        print(f"wrote {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
