"""The paper's Fig. 5 from the runs' ``summary.csv`` tables: mean and standard
error of the required epochs of TP learning per protocol. Reads CSVs only.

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
missing, unreadable or lacks a needed column.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from cmpx.analysis.summaries import (  # noqa: E402
    PAPER_APPROX,
    TABLE_COLUMNS,
    InputError,
    epochs_table,
    format_table,
    group_label,
    load_summaries,
    write_csv,
)
from cmpx.output.atomic import atomic_open  # noqa: E402

__all__ = ["TABLE_COLUMNS", "epochs_table", "main"]

#: Columns fig5 needs in every input.
REQUIRED = ("protocol", "seed", "hole", "epochs", "converged", "initial")
#: Bar colours per protocol (loo bars get successive shades).
COLORS = {
    "learn": ["#8c8c8c"],
    "loo": ["#2f6db5", "#7fa9dc", "#b9d0ee"],
    "expand": ["#3c9a5f", "#86c79c", "#c3e4cd"],
}
OTHER_COLOR = "#c9a227"
PAPER_COLOR = "#c0392b"


def _tick_label(row: pd.Series) -> str:
    label = group_label(row["protocol"], row["generalizer"])
    # two lines each: "(b) leave-one-out," / "GPR"
    for long, short in (("without a database", "without\na database"),
                        ("gradually building the database", "gradually building\nthe database"),
                        ("leave-one-out, ", "leave-one-out,\n")):
        label = label.replace(long, short)
    se = "" if math.isnan(row["se_epochs"]) else f" ± {row['se_epochs']:.2f}"
    status = ("all converged" if row["not_converged"] == 0
              else f"{row['not_converged']} not converged (at max epochs)")
    n = f"n = {row['n']}" + (f" ({row['seeds']} seeds)" if row["seeds"] > 1 else "")
    return f"{label}\n\n{row['mean_epochs']:.2f}{se} epochs\n{n}\n{status}"


def plot(table: pd.DataFrame, path: Path) -> None:
    n_bars = len(table)
    fig, ax = plt.subplots(figsize=(max(6.5, 2.1 * n_bars + 1.5), 5.6))
    xs = list(range(n_bars))
    shade = {p: 0 for p in COLORS}
    colors = []
    for protocol in table["protocol"]:
        if protocol in COLORS:
            palette = COLORS[protocol]
            colors.append(palette[min(shade[protocol], len(palette) - 1)])
            shade[protocol] += 1
        else:
            colors.append(OTHER_COLOR)
    se = table["se_epochs"].fillna(0.0)
    ax.bar(xs, table["mean_epochs"], width=0.6, color=colors, edgecolor="black", linewidth=0.8,
           label="this reproduction: mean ± SE", zorder=2)
    ax.errorbar(xs, table["mean_epochs"], yerr=se, fmt="none", ecolor="black", elinewidth=1.4,
                capsize=7, capthick=1.4, zorder=3)

    # the paper's values, as read from its text: a marker (with its range for (c))
    first = True
    for x, protocol in zip(xs, table["protocol"], strict=True):
        if protocol not in PAPER_APPROX:
            continue
        low, high = PAPER_APPROX[protocol]
        mid = 0.5 * (low + high)
        label = "paper (approx., from its text; (c): 2-3)" if first else None
        ax.errorbar([x + 0.2], [mid], yerr=[[mid - low], [high - mid]], fmt="D", ms=9,
                    mfc="white", mec=PAPER_COLOR, mew=2, ecolor=PAPER_COLOR, elinewidth=2,
                    capsize=5, capthick=2, label=label, zorder=4)
        first = False

    top = max(float((table["mean_epochs"] + se).max()), 5.0)
    ax.set_ylim(0, top * 1.22)
    ax.set_xlim(-0.6, n_bars - 0.4)
    ax.set_xticks(xs)
    ax.set_xticklabels([_tick_label(r) for _, r in table.iterrows()], fontsize=9.5)
    ax.set_ylabel("required epochs", fontsize=11)
    pooled = " × seeds" if (table["seeds"] > 1).any() else ""
    ax.set_title("Required epochs for TP learning (cf. the paper's Fig. 5)\n"
                 f"bars: mean, error bars: standard error over holes{pooled}", fontsize=11)
    ax.yaxis.grid(True, color="0.88", zorder=0)
    ax.set_axisbelow(True)
    ax.legend(loc="upper right", fontsize=9.5, framealpha=0.95)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=150)
    plt.close(fig)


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
    plot(table, out / "fig5.png")
    print(format_table(table))
    print("(mean and SE over all hole x seed rows; not-converged rows count at the epochs "
          "they ran, i.e. max_epochs)")
    for name in ("summary.csv", "table.csv", "fig5.png"):
        print(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
