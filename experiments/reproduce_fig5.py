"""The paper's Figs 4 and 5: protocols (a) learn, (b) leave-one-out and (c)
expand at the default settings, then the figures from their CSVs.

    python experiments/reproduce_fig5.py --out results/fig5 [--seeds N] [overrides ...]

(``make reproduce-fig5`` runs exactly this.) Writes the run directories under
OUT/runs/ (learn, loo_gpr on learn's database, loo_mean: the same with the
plain mean of the database as a baseline estimate, expand), then
OUT/summary.csv, OUT/table.csv, OUT/fig5.png, OUT/fig4.png, and prints the
table and each command's wall time. Extra arguments are Hydra overrides
passed to every run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def cmpx(args: list[str]) -> float:
    start = time.perf_counter()
    print("+ cmpx " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/fig5"))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    runs = args.out / "runs"
    timings: dict[str, float] = {}
    dirs = []
    for seed in range(args.seeds):
        tag = "" if args.seeds == 1 else f"seed{seed}/"
        common = [f"seed={seed}", *args.overrides]
        learn = runs / f"{tag}learn"
        steps = [
            ("learn", learn, []),
            ("loo", runs / f"{tag}loo_gpr", [f"database.path={learn / 'database.npz'}"]),
            ("loo", runs / f"{tag}loo_mean", [f"database.path={learn / 'database.npz'}",
                                               "database.generalizer=mean"]),
            ("expand", runs / f"{tag}expand", []),
        ]
        for command, run_dir, extra in steps:
            key = f"{tag}{run_dir.name}"
            timings[key] = cmpx([command, *common, *extra, f"hydra.run.dir={run_dir}"])
            dirs.append(run_dir)
    for script in ("fig5.py", "fig4.py"):
        subprocess.run([sys.executable, str(HERE / script), *map(str, dirs),
                        "--out", str(args.out)], check=True)
    print("wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
          + f"; total {sum(timings.values()):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
