"""The paper's Figs 4 and 5: protocols (a) learn, (b) leave-one-out and (c)
expand at the default settings, then the figures from their CSVs.

    python experiments/reproduce_fig5.py --out results/fig5 [--seeds N] [overrides ...]

(``make reproduce-fig5`` runs exactly this.) Writes the run directories under
OUT/runs/ (learn, loo_gpr on learn's database, loo_mean: the same with the
plain mean of the database as a baseline estimate, expand), then
OUT/summary.csv, OUT/table.csv, OUT/fig5.png, OUT/fig4.png, and prints the
table and each command's wall time. Extra arguments are Hydra overrides
passed to every run.

The runs that do not depend on each other run side by side (``--jobs``, one
per core by default): first every learn and expand, then the leave-one-out
runs on learn's database. Each run's output is printed whole when it ends, in
the order above. The numbers do not depend on this (nor on ``nthread``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent


def cmpx(args: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    """Run ``cmpx <args>`` with its output captured; (wall time [s], the process)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "cmpx.cli", *args], capture_output=True,
                          text=True)
    return time.perf_counter() - start, done


def run_wave(steps: list[tuple[str, list[str]]], jobs: int, timings: dict[str, float]) -> None:
    """Run independent ``(name, args)`` side by side; print each one's output in order.

    Raises
    ------
    subprocess.CalledProcessError
        The first run that failed, after every output has been printed.
    """
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [(name, args, pool.submit(cmpx, args)) for name, args in steps]
        failed = None
        for name, args, future in futures:
            wall, done = future.result()
            print("+ cmpx " + " ".join(args), flush=True)
            sys.stdout.write(done.stdout)
            sys.stderr.write(done.stderr)
            sys.stdout.flush()
            timings[name] = wall
            if done.returncode != 0 and failed is None:
                failed = subprocess.CalledProcessError(done.returncode, ["cmpx", *args])
    if failed is not None:
        raise failed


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
    waves: tuple[list, list] = ([], [])  # learn and expand first; loo needs learn's database
    # one MuJoCo thread per run when runs share the cores (an override still wins)
    threads = ["nthread=1"] if args.jobs > 1 else []
    for seed in range(args.seeds):
        tag = "" if args.seeds == 1 else f"seed{seed}/"
        common = [*threads, f"seed={seed}", *args.overrides]
        learn = runs / f"{tag}learn"
        steps = [
            (0, "learn", learn, []),
            (1, "loo", runs / f"{tag}loo_gpr", [f"database.path={learn / 'database.npz'}"]),
            (1, "loo", runs / f"{tag}loo_mean", [f"database.path={learn / 'database.npz'}",
                                                  "database.generalizer=mean"]),
            (0, "expand", runs / f"{tag}expand", []),
        ]
        for wave, command, run_dir, extra in steps:
            waves[wave].append((f"{tag}{run_dir.name}",
                                [command, *common, *extra, f"hydra.run.dir={run_dir}"]))
            dirs.append(run_dir)
    try:
        for steps in waves:
            run_wave(steps, args.jobs, timings)
    except subprocess.CalledProcessError as exc:
        print(f"reproduce_fig5.py: {' '.join(exc.cmd)} exited {exc.returncode}", file=sys.stderr)
        return 1
    for script in ("fig5.py", "fig4.py"):
        subprocess.run([sys.executable, str(HERE / script), *map(str, dirs),
                        "--out", str(args.out)], check=True)
    print("wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
          + f"; {sum(timings.values()):.1f} s in all, {time.perf_counter() - start:.1f} s "
          f"of wall time with {args.jobs} side by side")
    return 0


if __name__ == "__main__":
    sys.exit(main())
