"""The paper's Fig. 4 (``fig4.png``) from the runs' ``summary.csv`` tables.

The hole positions
(x, y in the robot base frame, m), each a circle marked with its required epochs,
for (a) learning without a database [learn], (b) leave-one-out [loo, one
generalizer, GPR by default] and (c) gradually building the database [expand],
whose panel also gives the learning order (the ``order`` column: a small number
beside each hole and a dashed line through the holes in that order). Reads CSVs
only.

Usage::

    python experiments/fig4.py RUN_OR_CSV [RUN_OR_CSV ...] --out DIR
        [--loo-generalizer gpr] [--expand-generalizer gpr]

Each input is a ``summary.csv`` or a run directory holding one; writes
``DIR/fig4.png``. The generalizer of a row is that of ``fig5.py`` (see
``cmpx.analysis.summaries``). When the requested generalizer is absent the panel uses the
first present (GPR, LWR, mean baseline, ...) and says which.

With several seeds each circle holds the hole's mean epochs over the seeds (one
decimal); the titles give the mean over all hole x seed rows (as ``fig5.py``'s
table), and the order drawn in (c) is that of the lowest seed (noted if the seeds'
orders differ). A hole with a row that did not converge (counted at the epochs it
ran, i.e. ``max_epochs``) is drawn with a red dashed outline.

Exit status 2 with a one-line message, and nothing written, when an input is
missing, unreadable or lacks a needed column. The drawing is
:func:`cmpx.analysis.figures_fig4.plot_fig4`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cmpx.analysis.figures_fig4 import REQUIRED, plot_fig4
from cmpx.analysis.summaries import InputError, load_summaries


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fig4.py",
        description="Fig. 4 (required epochs at each hole position for learn, loo and "
                    "expand) from runs' summary.csv tables; reads CSVs only.")
    parser.add_argument("inputs", nargs="+", metavar="RUN_OR_CSV",
                        help="a summary.csv, or a run directory holding one")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="where fig4.png is written")
    parser.add_argument("--loo-generalizer", default="gpr",
                        help="the loo generalizer drawn in panel (b) (default: gpr)")
    parser.add_argument("--expand-generalizer", default="gpr",
                        help="the expand run's generalizer drawn in panel (c) (default: gpr)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _, df = load_summaries(args.inputs, REQUIRED)
    except InputError as exc:
        print(f"fig4.py: error: {exc}", file=sys.stderr)
        return 2
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    plot_fig4(df, out / "fig4.png", args.loo_generalizer, args.expand_generalizer)
    print(out / "fig4.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
