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
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig5  # noqa: E402  (a sibling script)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory (hydra.sweep.dir)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    files = sorted(args.sweep.rglob("summary.csv"))
    files = [f for f in files if args.out.resolve() not in f.resolve().parents]
    if not files:
        print(f"aggregate_sweep.py: error: no summary.csv below {args.sweep}", file=sys.stderr)
        return 2
    print(f"{len(files)} run(s): " + ", ".join(str(f.parent.relative_to(args.sweep))
                                               for f in files))
    return fig5.main([*map(str, files), "--out", str(args.out)])


if __name__ == "__main__":
    sys.exit(main())
