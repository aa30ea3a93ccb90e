"""The Fig. 5 protocols for free-space reaching over a 3D grid of goals: ``results/reach/``.

    python experiments/reach.py --out results/reach [overrides ...]
    python experiments/reach.py --out results/reach --from-csv   # tables and figures only

Runs, one after another (``cmpx.analysis.reach.RUNS``), each at ``task=reach``
plus the overrides: (a) learn, (b) loo on (a)'s database with the GPR, the
mean and the LWR, and (c) expand with each ``task.order`` policy (spanning,
uncertainty, random), into OUT/runs/<name>/. Then writes OUT/table.csv and
OUT/fig5.png (the Fig. 5 table and bars of (a), (b) GPR, mean, LWR and (c)
spanning), OUT/goals.csv and OUT/goals.png (each goal's first-execution e_p
with the GPR against the mean, and their ratio, top views per height),
OUT/orders.csv ((c) per order policy) and OUT/README.md (the numbers).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pandas as pd

from cmpx.analysis.compose import compose_conf
from cmpx.analysis.figures_fig5 import plot_fig5
from cmpx.analysis.reach import (
    ORDERS,
    RUNS,
    goal_table,
    order_table,
    plot_goals,
    ratio_trend,
    readme,
    run_args,
)
from cmpx.analysis.summaries import epochs_table, format_table, load_summaries, write_csv


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/reach"))
    parser.add_argument("--from-csv", action="store_true",
                        help="the tables and figures from the runs already in OUT/runs")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    runs = args.out / "runs"
    if not args.from_csv:
        for name in RUNS:
            cmd = [sys.executable, "-m", "cmpx.cli", *run_args(name, runs, args.overrides)]
            print("running:", " ".join(cmd), flush=True)
            if subprocess.run(cmd).returncode:
                print(f"reach.py: {name} failed", file=sys.stderr)
                return 1
    fig5_runs = ["learn", "loo_gpr", "loo_mean", "loo_lwr", "expand_spanning"]
    _, parsed = load_summaries([runs / n for n in fig5_runs], ["protocol", "epochs"])
    table = epochs_table(parsed)
    write_csv(table, args.out / "table.csv")
    plot_fig5(table, args.out / "fig5.png")
    print(format_table(table))
    summary = {n: pd.read_csv(runs / n / "summary.csv") for n in RUNS}
    start = compose_conf(["task=reach", *args.overrides]).task.start
    goals = goal_table(summary["loo_gpr"], summary["loo_mean"], start)
    goals.to_csv(args.out / "goals.csv", index=False, float_format="%.6g")
    plot_goals(goals, args.out / "goals.png")
    orders = order_table({n: summary[n] for n in ORDERS})
    orders.to_csv(args.out / "orders.csv", index=False, float_format="%.6g")
    command = " ".join(["python experiments/reach.py", "--out", str(args.out),
                        *args.overrides])
    text = readme(table, goals, ratio_trend(goals), orders,
                  float(summary["learn"]["e_p_last"].mean()), command)
    (args.out / "README.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
