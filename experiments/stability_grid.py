"""Does gamma < 1 (eq 19) predict which learning gains keep converging? ``results/stability/``.

On a grid of (alpha_t, beta_t) the learner runs ``--epochs`` epochs at a few
holes without stopping (``learner.stop_at_e_c=false``), every grid point and
hole in ONE batch (eq 15's gains are
per-simulation arrays), from an empty database; for each variant of the
regression (``capped``: the defaults, P capped at 1; ``uncapped``: eq 14 as
printed) gamma of eq 19 is computed with P identified on the simulated robot
and Q identified from that variant of our regression (``cmpx.stability``; the
metrics are in ``cmpx.analysis.grid``, the README's text in
``cmpx.analysis.grid_readme``, the figure in ``cmpx.analysis.figures_grid``).

Outcome of a hole, from its e_p curve (fixed before looking at the results):
``diverged`` -- a simulation failed or e_p at the last epoch >= e_p at the
first; ``growing`` -- e_p at the last epoch > 1.25 x its minimum (it fell, then
rose again: oscillation or creep); ``converging`` -- otherwise. A grid point's
outcome is the worst over its holes. Also recorded: the late growth factor
per epoch (exp of the least-squares slope of log e_p over the last 5 epochs;
a mode that grows by gamma per epoch and dominates the error gives ~gamma)
and the dominant frequency of the tracking error in the last epoch (to
compare with the frequency where the ratio of eq 18 peaks).

    python experiments/stability_grid.py                   # ~3 min on 2 cores
    python experiments/stability_grid.py --variants capped --holes 6 --epochs 10
    python experiments/stability_grid.py --from-csv        # no simulation: from the CSVs

Also compared: the early decay of e_p (the geometric-mean factor per epoch
over epochs 1-5) with |E_i/E_{i-1}| of eq 18 at the movement's fundamental
2 pi / T, where most of the first epochs' error lies.

Writes ``<out>/grid.csv`` (one row per variant and grid point),
``<out>/grid_holes.csv`` (one row per grid point and hole),
``<out>/grid_epochs.csv`` (variant, alpha_t, beta_t, hole, epoch, e_p,
saturated_steps, failed), ``<out>/grid.png``, prints a table, and writes
``<out>/README.md``: every number in it computed from those CSVs and from
``<out>/cmpx_stability/identification.json`` (the models ``cmpx stability
hydra.run.dir=<out>/cmpx_stability`` identified; without it the README names
that command). ``--from-csv`` (alias ``--plot-only``) reads the CSVs instead of
simulating and rewrites ``grid.png`` and ``README.md``. Deterministic.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from cmpx.analysis.compose import OverrideError, compose_conf
from cmpx.analysis.figures_grid import plot_grid
from cmpx.analysis.grid import VARIANTS, learn_grid
from cmpx.analysis.grid_inputs import IDENTIFICATION, InputError, read_csvs, read_identification
from cmpx.analysis.grid_readme import format_summary, readme
from cmpx.output.atomic import atomic_open, atomic_write


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[5, 10, 20, 40, 80])
    ap.add_argument("--betas", type=float, nargs="+", default=[0, 2, 5, 10, 20, 40])
    ap.add_argument("--holes", type=int, nargs="+", default=[0, 6, 12])
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--overrides", nargs="*", default=[])
    ap.add_argument("--out", type=Path, default=Path("results/stability"))
    ap.add_argument("--from-csv", "--plot-only", dest="from_csv", action="store_true",
                    help="no simulation: redraw grid.png and rewrite README.md from the CSVs "
                         "in --out")
    args = ap.parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    command = " ".join(["python experiments/stability_grid.py",
                        *(a for a in given if a not in ("--from-csv", "--plot-only"))])
    overrides = {v: ["nthread=1", *VARIANTS[v], *args.overrides] for v in args.variants}
    try:
        defaults = compose_conf(["nthread=1", *args.overrides])
        ident = read_identification(args.out / IDENTIFICATION)
        if args.from_csv:
            summary, holes, curves = read_csvs(args.out)
        else:
            confs = {v: compose_conf(o) for v, o in overrides.items()}
    except (OverrideError, InputError) as exc:
        print(f"stability_grid.py: error: {exc}", file=sys.stderr)
        return 2
    if not args.from_csv:
        start = time.perf_counter()
        grid = [(float(a), float(b)) for a in args.alphas for b in args.betas]
        summary, holes, curves = learn_grid(overrides, confs, grid, args.holes, args.epochs)
        args.out.mkdir(parents=True, exist_ok=True)
        for frame, name in ((curves, "grid_epochs.csv"), (holes, "grid_holes.csv"),
                            (summary, "grid.csv")):
            with atomic_open(args.out / name, newline="") as f:
                frame.to_csv(f, index=False, float_format="%.6g")
        print(f"wall time {time.perf_counter() - start:.0f} s")
        # The README is made from the CSVs as written (%.6g), as --from-csv makes it.
        summary, holes, curves = read_csvs(args.out)
    plot_grid(summary, args.out / "grid.png")
    print(format_summary(summary))
    atomic_write(args.out / "README.md",
                 readme(summary, holes, curves, ident, defaults, args.out, command))
    print(f"wrote {args.out / 'README.md'}, {args.out / 'grid.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
