"""The measured effect of each deviation from the paper's parameters: ``results/deviations/``.

Protocol (a) (every selected hole learned from an empty database, all in one
batch) under a few variants of the learner (``cmpx.analysis.deviations.VARIANTS``):

    defaults        this project's defaults: widths tied to the centre spacing,
                    P capped at 1 (max_covariance=1), alpha_t = beta_t = 20
    width_d1        kernel_width=1.0: the paper's printed d = 1 of eq 5
    uncapped_b20    max_covariance=null (eq 14 as printed), beta_t = 20 (the paper's gains)
    uncapped_b5     max_covariance=null, beta_t = 5
    capped_b5       max_covariance=1, beta_t = 5

Each variant runs all ``--epochs`` epochs (``learner.stop_at_e_c=false``), and
the required epochs are counted from the e_p curves against the calibrated
e_c of the config (the first epoch with e_p <= e_c, or the epochs run if none).

    python experiments/deviations.py                    # all variants, 20 epochs
    python experiments/deviations.py --variants defaults width_d1
    python experiments/deviations.py --from-csv         # redraw from the CSVs

Writes ``<out>/deviations.csv`` (one row per variant), ``<out>/curves.csv``
(variant, hole, epoch, e_p, final_depth_mm, saturated_steps, failed),
``<out>/deviations.png`` (mean e_p vs epoch per variant, log y, e_c) and,
when every variant ran, ``<out>/README.md`` with the printed table.
Deterministic.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

from cmpx.analysis.compose import OverrideError, compose_conf
from cmpx.analysis.deviations import (
    VARIANTS,
    format_table,
    readme,
    run_variants,
    summary_columns,
)
from cmpx.analysis.figures_deviations import plot_deviations
from cmpx.output.atomic import atomic_open, atomic_write


def write_readme(out: Path, summary: pd.DataFrame, command: str) -> None:
    """``out/README.md``: what the files are, and the printed table of ``summary``."""
    atomic_write(out / "README.md", readme(summary, command))


def from_csv(out: Path) -> int:
    """Redraw ``deviations.png``, print the table and rewrite README.md from the CSVs."""
    try:
        summary = pd.read_csv(out / "deviations.csv", keep_default_na=False, na_values=[""])
        curves = pd.read_csv(out / "curves.csv")
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        print(f"deviations.py: error: {out}: {type(exc).__name__}: {exc}".splitlines()[0],
              file=sys.stderr)
        return 2
    missing = [c for c in summary_columns() if c not in summary.columns]
    if missing:
        print(f"deviations.py: error: {out / 'deviations.csv'}: missing column(s) "
              f"{', '.join(missing)}", file=sys.stderr)
        return 2
    plot_deviations(curves, summary, out / "deviations.png")
    print(format_table(summary))
    if summary["variant"].tolist() == list(VARIANTS):
        write_readme(out, summary, "python experiments/deviations.py")
        print(f"wrote {out / 'README.md'}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--epochs", type=int, default=20, help="epochs run per variant")
    parser.add_argument("--overrides", nargs="*", default=[],
                        help="Hydra overrides applied to every variant (e.g. nthread=1)")
    parser.add_argument("--out", type=Path, default=Path("results/deviations"))
    parser.add_argument("--from-csv", action="store_true",
                        help="no simulation: redraw the figure, the table and README.md "
                             "from <out>/deviations.csv and curves.csv")
    args = parser.parse_args(argv)
    argv_given = list(sys.argv[1:] if argv is None else argv)
    if args.from_csv:
        return from_csv(args.out)
    if args.epochs < 1:
        parser.error("--epochs must be >= 1")
    try:
        for name in args.variants:
            compose_conf([*args.overrides, *VARIANTS[name][1]])
    except OverrideError as exc:
        print(f"deviations.py: error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    summary, curves = run_variants(args.variants, args.epochs, args.overrides,
                                   log=lambda line: print(line, flush=True))
    table = format_table(summary)
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_open(args.out / "deviations.csv", newline="") as f:
        summary.to_csv(f, index=False)
    with atomic_open(args.out / "curves.csv", newline="") as f:
        curves.to_csv(f, index=False)
    plot_deviations(curves, summary, args.out / "deviations.png")
    written = ["deviations.csv", "curves.csv", "deviations.png"]
    if args.variants == list(VARIANTS):
        write_readme(args.out, summary, " ".join(["python experiments/deviations.py",
                                                  *argv_given]))
        written.append("README.md")
    print(f"wall time {time.perf_counter() - start:.1f} s; wrote {args.out}/: "
          + ", ".join(written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
