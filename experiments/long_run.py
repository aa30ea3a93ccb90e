"""Long-run behaviour of the learner, 30 epochs past convergence: ``results/long_run/``.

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

import pandas as pd

from cmpx.analysis.compose import OverrideError, compose_conf
from cmpx.analysis.figures_long_run import plot_setting
from cmpx.analysis.long_run import (
    SETTINGS,
    check_holes,
    collect,
    format_table,
    readme,
    summarize,
)
from cmpx.output.atomic import atomic_open, atomic_write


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
    plot_setting(df, conf, png, label or " ".join(overrides) or "defaults", extra_epochs)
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
            check_holes(compose_conf(overrides), args.holes)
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
            plot_setting(df, conf, png, label, args.extra_epochs)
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
        path = args.out / "README.md"
        command = ["python experiments/long_run.py", *(a for a in given if a != "--from-csv")]
        holes = sorted(df["hole"].unique().tolist()) if args.from_csv else args.holes
        atomic_write(path, readme(" ".join(command), holes, float(df["e_c"].iloc[0]),
                                  args.extra_epochs, tables))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
