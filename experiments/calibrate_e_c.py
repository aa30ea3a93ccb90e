"""The value of ``learner.e_c``, the convergence threshold on e_p (eq 21), calibrated once.

The paper's Fig. 5(a): learning from an empty database needs about five
epochs on average over the 13 holes. Learning does not depend on e_c (it only
decides when to stop), so one run of protocol (a) that never stops early
gives every hole's e_p curve, and from the curves the e_c at which the mean
required epochs is 5 follows exactly (``cmpx.analysis.calibration``):

    python experiments/calibrate_e_c.py                # runs cmpx learn, then calibrates
    python experiments/calibrate_e_c.py --epochs-csv results/.../epochs.csv

The first form runs ``cmpx learn learner.stop_at_e_c=false learner.max_epochs=12``
(plus any extra overrides after ``--``) into results/calibration/. It prints
the calibrated e_c, the mean epochs it gives, the interval of e_c values that
give the same counts, and whether the config's e_c lies in it. The value is
frozen by hand in configs/learner/default.yaml with the date and this
command; no run recomputes it.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from cmpx.analysis.calibration import CurvesError, curves_from, format_calibration
from cmpx.analysis.compose import OverrideError, compose_conf


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs-csv", type=Path, help="an existing never-stopping learn run")
    parser.add_argument("--max-epochs", type=int, default=12)
    parser.add_argument("--out", type=Path, default=Path("results/calibration"),
                        help="the learn run's directory (without --epochs-csv)")
    parser.add_argument("overrides", nargs="*", help="extra cmpx overrides (after --)")
    args = parser.parse_args(argv)
    try:
        frozen = compose_conf(args.overrides).learner.e_c
    except OverrideError as exc:
        print(f"calibrate_e_c.py: error: {exc}", file=sys.stderr)
        return 2
    csv = args.epochs_csv
    if csv is None:
        cmd = [sys.executable, "-m", "cmpx.cli", "learn", "learner.stop_at_e_c=false",
               f"learner.max_epochs={args.max_epochs}", f"hydra.run.dir={args.out}",
               "log.mcap=false", *args.overrides]
        print("running:", " ".join(cmd), flush=True)
        done = subprocess.run(cmd)
        if done.returncode:
            return done.returncode
        csv = args.out / "epochs.csv"
    try:
        curves, holes, steps = curves_from(csv)
    except CurvesError as exc:
        print(f"calibrate_e_c.py: error: {exc}", file=sys.stderr)
        return 2
    print(format_calibration(curves, holes, steps, frozen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
