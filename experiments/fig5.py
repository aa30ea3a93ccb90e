"""The paper's Fig. 5 (``fig5.png``, ``table.csv``) from the runs' ``summary.csv`` tables.

Mean and standard error of the required epochs of TP learning per protocol.
Reads CSVs only.

Usage::

    python experiments/fig5.py RUN_OR_CSV [RUN_OR_CSV ...] --out DIR

Each input is a ``summary.csv`` or a run directory holding one (any protocols,
any seeds). Writes into ``DIR``:

``summary.csv``
    the inputs concatenated in the order given, every row and cell as written;
``table.csv``
    one row per bar (also printed): ``protocol``, ``generalizer`` (``none`` for
    learn; the ``initial`` column for loo, one bar per generalizer; for expand
    the run's non-zero ``initial``, its first hole(s) learned from an empty
    database included), ``label``, ``n`` (rows = holes x seeds), ``seeds``,
    ``mean_epochs``, ``se_epochs``, ``converged``, ``not_converged``,
    ``failed``, ``paper_approx``;
``fig5.png``
    the bars (a) without a database [learn], (b) leave-one-out [loo], one per
    generalizer, (c) gradually building the database [expand], with error bars,
    and the paper's values as read from its text (a ~ 5, b ~ 2, c ~ 2-3 epochs)
    drawn as separate markers.

Statistics: ``mean_epochs`` is the mean of ``epochs`` over all the group's rows,
i.e. over holes and, when several seeds are present, over all hole x seed rows
pooled; ``se_epochs`` is their sample standard deviation (ddof = 1) over sqrt(n),
so with several seeds it is the SE over all hole x seed rows (not of the
per-seed means); NaN (no error bar) when n = 1. A hole that did not converge
counts at the epochs it ran, which the learner records as ``max_epochs``; the
group's mean is then a lower bound, and ``not_converged`` counts such rows.
A hole whose simulation failed stopped early and counts at the epochs it ran
(``failed`` counts them; they are among ``not_converged`` too).

Exit status 2 with a one-line message, and nothing written, when an input is
missing, unreadable or lacks a needed column. The table is
:func:`cmpx.analysis.summaries.epochs_table`, the drawing
:func:`cmpx.analysis.figures_fig5.plot_fig5`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cmpx.analysis.figures_fig5 import REQUIRED, plot_fig5
from cmpx.analysis.summaries import (
    InputError,
    epochs_table,
    format_table,
    load_summaries,
    write_csv,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fig5.py",
        description="Fig. 5 (required epochs per protocol, mean and standard error) "
                    "from runs' summary.csv tables; reads CSVs only.")
    parser.add_argument("inputs", nargs="+", metavar="RUN_OR_CSV",
                        help="a summary.csv, or a run directory holding one")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="where summary.csv, table.csv and fig5.png are written")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        raw, df = load_summaries(args.inputs, REQUIRED)
    except InputError as exc:
        print(f"fig5.py: error: {exc}", file=sys.stderr)
        return 2
    table = epochs_table(df)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    write_csv(raw, out / "summary.csv")
    write_csv(table, out / "table.csv")
    plot_fig5(table, out / "fig5.png")
    print(format_table(table))
    print("(mean and SE over all hole x seed rows; not-converged rows count at the epochs "
          "they ran, i.e. max_epochs)")
    for name in ("summary.csv", "table.csv", "fig5.png"):
        print(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
