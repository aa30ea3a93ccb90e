"""The paper's Figs 4 and 5 into ``results/fig5/``: protocols (a), (b), (c), then the figures.

Protocols (a) learn, (b) leave-one-out and (c) expand at the default settings,
then the figures from their CSVs.

    python experiments/reproduce_fig5.py --out results/fig5 [--seeds N] [overrides ...]

(``make reproduce-fig5`` runs exactly this.) Writes the run directories under
OUT/runs/ (learn, loo_gpr on learn's database, loo_mean: the same with the
plain mean of the database as a baseline estimate, expand), then
OUT/summary.csv, OUT/table.csv, OUT/fig5.png, OUT/fig4.png, and prints the
table and each command's wall time. Extra arguments are Hydra overrides
passed to every run.

Each run starts as soon as the run it needs has ended (loo needs learn's
database), at most ``--jobs`` at a time (one per core by default), forked
from this process once the libraries are imported
(:func:`cmpx.commands.side_by_side.run_all`). The figures are drawn in this
process. Each run's output is printed whole, in the order above. The numbers
do not depend on any of this (nor on ``nthread``).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from cmpx.commands.side_by_side import Run, Started, run_all


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/fig5"))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="runs side by side (default: one per core)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    runs = args.out / "runs"
    start = time.perf_counter()
    timings: dict[str, float] = {}
    dirs: list[Path] = []
    plan: list[Run] = []
    # one MuJoCo thread per run when runs share the cores (an override still wins)
    threads = ["nthread=1"] if args.jobs > 1 else []
    for seed in range(args.seeds):
        tag = "" if args.seeds == 1 else f"seed{seed}/"
        common = [*threads, f"seed={seed}", *args.overrides]
        learn = runs / f"{tag}learn"
        steps = [
            ("learn", learn, [], None),
            ("loo", runs / f"{tag}loo_gpr", [f"database.path={learn / 'database.npz'}"],
             "learn"),
            ("loo", runs / f"{tag}loo_mean", [f"database.path={learn / 'database.npz'}",
                                               "database.generalizer=mean"], "learn"),
            ("expand", runs / f"{tag}expand", [], None),
        ]
        for command, run_dir, extra, after in steps:
            plan.append(Run(f"{tag}{run_dir.name}",
                            [command, *common, *extra, f"hydra.run.dir={run_dir}"],
                            None if after is None else f"{tag}{after}"))
            dirs.append(run_dir)
    def import_figures() -> None:
        import fig4  # noqa: F401  this script's folder is first on sys.path
        import fig5  # noqa: F401

    try:
        run_all(plan, args.jobs, timings, on_idle=import_figures)
    except subprocess.CalledProcessError as exc:
        print(f"reproduce_fig5.py: {' '.join(exc.cmd)} exited {exc.returncode}", file=sys.stderr)
        return 1
    import fig4
    import fig5

    figure_args = [*map(str, dirs), "--out", str(args.out)]
    fork = "fork" in multiprocessing.get_all_start_methods() and args.jobs > 1
    # Fig. 4 beside Fig. 5 (each reads the CSVs only); its output after Fig. 5's.
    other = Started(Run("fig4", figure_args, None), True, fig4.main) if fork else None
    code = fig5.main(figure_args)
    if other is not None:
        other.proc.join()
        out, err = other.report()
        sys.stdout.write(out)
        sys.stderr.write(err)
        code = code or other.poll()
    else:
        code = code or fig4.main(figure_args)
    if code:
        return code
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print("wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
          + f"; {time.perf_counter() - start:.1f} s of wall time in all with {args.jobs} "
          f"side by side, {children.ru_utime + children.ru_stime:.1f} s of CPU in the runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
