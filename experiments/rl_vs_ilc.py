"""Iterative learning against reinforcement learning on the same TP: ``results/rl/``.

    python experiments/rl_vs_ilc.py --out results/rl [--holes 0,6,12] [--seeds 0,1,2]
                                    [--budget 800] [--population 16] [--from-csv]

Section V of the paper claims that explorative methods need "one or two
orders of magnitude" more executions than its iterative learning, and that
what they learn "might not resemble the other motions in the database".
This script measures both on the selected holes, for every seed:

1. ILC (a): ``cmpx learn`` on all 13 holes (its database is the ILC database);
   ILC (b): ``cmpx loo`` on the selected holes from that database.
2. ``cmpx rl`` with CMA-ES and PI^BB, from zero and from that database
   (``rl.init=database``: the GPR estimate of the other holes' TPs, as loo).
3. The second claim: ``cmpx loo`` on the selected holes from a database of
   their RL-learned TPs (from zero), against one of their ILC TPs (the same
   holes' entries of step 1's database).

Run directories go to OUT/runs/ (a run whose summary.csv exists is not run
again); then OUT/table.csv (executions to e_c per method, the ratio to ILC),
OUT/loo.csv and OUT/loo.png (the second claim), OUT/curves.csv and
OUT/curves.png (e_p against the number of executions), OUT/speed.csv and
OUT/README.md. ``--from-csv`` only redraws from the run directories;
``--speed`` times the rollouts alone (OUT/rollout_speed.csv) and
``--bench-csv`` copies a ``cmpx bench`` table next to them (OUT/bench.csv).
An interrupted run (a summary.csv short of its holes, or with an unfinished
rl hole) is resumed (``resume=true``), not taken as final. The tables are
:mod:`cmpx.analysis.rl_vs_ilc`, the README :mod:`cmpx.analysis.rl_vs_ilc_readme`.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cmpx.analysis.figures_rl import plot_rl
from cmpx.analysis.rl_vs_ilc import (
    curves,
    executions_to_e_c,
    ilc_subset,
    loo_table,
    plan,
    run_state,
    speed,
    table,
    time_rollouts,
)
from cmpx.analysis.rl_vs_ilc_readme import readme


def cmpx(args: list[str]) -> float:
    """Run ``cmpx <args>``, its output passed through; its wall time [s]."""
    start = time.perf_counter()
    print("+ cmpx " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True)
    return time.perf_counter() - start


def run_all(args, conf) -> None:
    """Every run of :func:`plan` that has not finished, resuming an interrupted one."""
    holes_xy = np.asarray(conf.task.holes)[args.holes]
    for name, run_dir, cmd in plan(args.out / "runs", args.holes, args.seeds, args.budget,
                                   args.population, args.overrides):
        if name == "loo_ilc":
            ilc_subset(run_dir.parent / "ilc_a" / "database.npz", holes_xy).save(
                run_dir.parent / "ilc_subset.npz")
        n = len(conf.task.holes) if name == "ilc_a" else len(args.holes)
        state = run_state(run_dir, n)
        if state == "finished":
            continue
        cmpx([*cmd, f"hydra.run.dir={run_dir}", *(["resume=true"] if state == "partial"
                                                   else [])])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/rl"))
    parser.add_argument("--holes", type=lambda s: [int(x) for x in s.split(",")],
                        default=[0, 6, 12])
    parser.add_argument("--seeds", type=lambda s: [int(x) for x in s.split(",")],
                        default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=800)
    parser.add_argument("--population", type=int, default=16)
    parser.add_argument("--from-csv", action="store_true",
                        help="only the tables and figures, from the run directories")
    parser.add_argument("--speed", action="store_true",
                        help="time run_rollouts alone (batches of 13 and 48), rollout_speed.csv")
    parser.add_argument("--bench-csv", type=Path,
                        help="a bench.csv of `cmpx bench`, copied to OUT/bench.csv and cited")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args(argv)
    from cmpx.config import default_conf

    conf = default_conf(args.overrides)
    e_c = conf.learner.e_c
    runs = args.out / "runs"
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.from_csv:
        run_all(args, conf)
    per = executions_to_e_c(runs, args.seeds, args.holes, args.budget)
    tab = table(per, args.budget, conf.learner.max_epochs)
    per.to_csv(args.out / "instances.csv", index=False)
    tab.to_csv(args.out / "table.csv", index=False)
    curve = curves(runs, args.seeds, args.holes, args.budget)
    curve.to_csv(args.out / "curves.csv", index=False)
    loo = loo_table(runs, args.seeds, args.holes)
    loo.to_csv(args.out / "loo.csv", index=False)
    spd = speed(runs, args.seeds)
    spd.to_csv(args.out / "speed.csv", index=False)
    if args.speed:
        time_rollouts([13, 48], 3, args.holes, args.overrides).to_csv(
            args.out / "rollout_speed.csv", index=False)
    if args.bench_csv is not None:
        pd.read_csv(args.bench_csv).to_csv(args.out / "bench.csv", index=False)
    rate = (pd.read_csv(args.out / "rollout_speed.csv")
            if (args.out / "rollout_speed.csv").exists() else None)
    bench = pd.read_csv(args.out / "bench.csv") if (args.out / "bench.csv").exists() else None
    plot_rl(curve, loo, e_c, args.out)
    steps = round((conf.task.t_approach + conf.task.t_insert + conf.task.t_hold)
                  / conf.robot.timestep) + 1
    text = readme(tab, loo, spd, args, e_c, rate, bench, steps)
    (args.out / "README.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
