"""One table and one figure from a Hydra sweep's run directories.

    python experiments/aggregate_sweep.py results/loo/multirun/<time> --out results/sweep

Finds every ``summary.csv`` below the sweep directory (one per job, e.g. one per
seed of ``cmpx loo -m seed=0,1,2``, run locally, with joblib or on SLURM) and
hands them to ``fig5.py``: ``OUT/summary.csv`` (all rows), ``OUT/table.csv``
(mean and standard error of the epochs per protocol and generalizer, over all
hole x seed rows) and ``OUT/fig5.png``. Reads CSVs only.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from cmpx.analysis.summaries import SUMMARY_FILE

FIG5 = Path(__file__).resolve().with_name("fig5.py")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory (hydra.sweep.dir)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    files = sorted(args.sweep.rglob(SUMMARY_FILE))
    files = [f for f in files if args.out.resolve() not in f.resolve().parents]
    if not files:
        print(f"aggregate_sweep.py: error: no {SUMMARY_FILE} below {args.sweep}",
              file=sys.stderr)
        return 2
    print(f"{len(files)} run(s): " + ", ".join(str(f.parent.relative_to(args.sweep))
                                               for f in files), flush=True)
    return subprocess.run([sys.executable, str(FIG5), *map(str, files),
                           "--out", str(args.out)]).returncode


if __name__ == "__main__":
    sys.exit(main())
