"""Calibrate e_c, the convergence threshold on e_p (eq 21), once.

The paper's Fig. 5(a): learning from an empty database needs about five
epochs on average over the 13 holes. The learning itself does not depend on
e_c (it only decides when to stop), so one run of protocol (a) that never
stops early gives every hole's e_p curve, and from the curves the e_c at
which the mean epoch count is 5 follows exactly:

    python experiments/calibrate_e_c.py                # runs cmpx learn, then calibrates
    python experiments/calibrate_e_c.py --epochs-csv results/.../epochs.csv

The first form runs ``cmpx learn learner.e_c=1e-9 learner.max_epochs=12``
(plus any extra overrides after ``--``) into results/calibration/. It prints
the calibrated e_c, the mean epochs it gives, and the interval of e_c values
that give the same counts. The value is then frozen by hand in
configs/learner/default.yaml (and cmpx/config.py) with the date and this
command; it is not recomputed by any run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

TARGET = 5.0


def epochs_at(curves: np.ndarray, e_c: float) -> np.ndarray:
    """Epochs per hole (first epoch with e_p <= e_c, 1-based); curves (H, E).
    A hole that never meets e_c counts E + 1 (beyond the run)."""
    below = curves <= e_c
    return np.where(below.any(axis=1), below.argmax(axis=1) + 1, curves.shape[1] + 1)


def calibrate(curves: np.ndarray, target: float = TARGET) -> tuple[float, float, float, float]:
    """(e_c, mean epochs, lo, hi): the e_c whose mean epoch count is closest to
    target, as the midpoint of the interval [lo, hi) of e_c giving that count."""
    candidates = np.unique(curves)
    means = np.array([epochs_at(curves, c).mean() for c in candidates])
    best = np.argmin(np.abs(means - target) + 1e-9 * candidates)  # ties: the smaller e_c
    lo = candidates[best]
    hi = candidates[best + 1] if best + 1 < len(candidates) else lo
    e_c = 0.5 * (lo + hi)
    return float(e_c), float(epochs_at(curves, e_c).mean()), float(lo), float(hi)


def curves_from(epochs_csv: Path) -> tuple[np.ndarray, list[int], float]:
    """(e_p curves (H, E), hole indices, steps per execution) of a learn run."""
    df = pd.read_csv(epochs_csv)
    df = df[df["protocol"] == "learn"]
    wide = df.pivot_table(index="hole", columns="epoch", values="e_p")
    if wide.isna().any().any():
        raise SystemExit(f"{epochs_csv}: some hole stopped early; run with e_c tiny")
    steps = float((df["e_p"] / (df["mean_error_mm"] / 1e3)).median())
    return wide.to_numpy(), list(wide.index), steps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs-csv", type=Path, help="an existing never-stopping learn run")
    parser.add_argument("--max-epochs", type=int, default=12)
    parser.add_argument("overrides", nargs="*", help="extra cmpx overrides (after --)")
    args = parser.parse_args(argv)
    csv = args.epochs_csv
    if csv is None:
        out = Path("results/calibration")
        cmd = [sys.executable, "-m", "cmpx.cli", "learn", "learner.e_c=1e-9",
               f"learner.max_epochs={args.max_epochs}", f"hydra.run.dir={out}",
               "log.mcap=false", *args.overrides]
        print("running:", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
        csv = out / "epochs.csv"
    curves, holes, steps = curves_from(csv)
    e_c, mean, lo, hi = calibrate(curves)
    counts = epochs_at(curves, e_c)
    print(f"e_c = {e_c:.4f} (any value in [{lo:.4f}, {hi:.4f}) gives the same counts)")
    print(f"mean epochs at e_c: {mean:.2f} over {len(holes)} holes; per hole:",
          dict(zip(holes, counts.tolist(), strict=True)))
    print(f"e_p is summed over {steps:.0f} steps: e_c is a mean tracking error of "
          f"{1e3 * e_c / steps:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
