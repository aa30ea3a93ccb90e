"""Generalization over the tool mass and the movement's duration: ``results/generalization/``.

Leave-one-out and seeded expansion with the GP, LWR and mean initial TPs, on
the task instances holes x task.tool_masses and holes x task.durations, and
the tables between the markers of docs/generalization.md.

    python experiments/generalization.py --out results/generalization [overrides ...]
    python experiments/generalization.py --part duration   # the duration runs only

Runs, one after the other (each a ``cmpx`` command; extra arguments are Hydra
overrides passed to every run), under OUT/runs/:

* ``learn``: protocol (a) at ``task.tool_masses=[0.5,1.5,2.5]`` (the 13 holes
  at three masses, 39 instances) from zero TPs;
* ``loo_gpr``, ``loo_lwr``, ``loo_mean``: protocol (b) on learn's database,
  each instance from the estimate of the other 38 (the same hole at the other
  masses stays in);
* ``seed``: protocol (a) at masses [0.5, 2.5] only; ``expand_gpr``,
  ``expand_mean``: ``cmpx expand task.tool_masses=[1.5] database.path=`` that
  database, the 13 holes at the unseen middle mass one after the other.

* ``order_spanning``, ``order_uncertainty``, ``order_random0`` .. ``4``:
  protocol (c) from an empty database over the 13 holes at the default mass,
  in the spanning order, by the GP's uncertainty, and in five random orders
  (explicit ``task.order`` lists drawn here, so the seed, and with it the
  robot's friction and noise, is the same for all).
* ``sweep_learn``, ``sweep_loo_gpr``, ``sweep_loo_lwr``, ``sweep_loo_mean``:
  ``learn`` and ``loo`` (on sweep_learn's database) at the three masses with
  ``learner.stop_at_e_c=false`` and SWEEP_EPOCHS epochs, every e_p curve
  recorded; ``sweep1_*`` the same at the one default mass (the paper's 13
  holes). From them: the epochs against e_c (OUT/epochs_vs_e_c.csv, .png), the
  tips against the interior (OUT/tips.csv) and the GP's predictive standard
  deviation against the first-execution e_p (OUT/uncertainty.csv,
  OUT/uncertainty_spearman.csv, OUT/uncertainty.png), and the last section of
  docs/generalization.md (its own markers).

* ``dur_learn``: protocol (a) at ``task.durations=[3.0,4.0,5.0]`` (39
  instances at the default mass); ``dur_loo_gpr``, ``dur_loo_lwr``,
  ``dur_loo_mean``: protocol (b) on its database; ``dur_seed``: protocol (a)
  at durations [3.0, 5.0]; ``dur_expand_gpr``, ``dur_expand_mean``: ``cmpx
  expand task.durations=[4.0] database.path=`` that database.

Then writes OUT/payload_loo.csv (per protocol and initial TP: the instances,
their mean first-execution e_p and epochs, by tool mass and overall),
OUT/seeded_expand.csv (the same for the seeded expansions), OUT/summary.csv
(every run's summary.csv joined), OUT/orders.csv (each order run's learning
order and total epochs), and the tables between the markers of
docs/generalization.md; and for the duration runs OUT/duration_loo.csv,
OUT/duration_expand.csv, OUT/duration_summary.csv and their section of the
docs. ``--tables-only`` rebuilds the tables from the runs already in OUT/runs/.
The runs are listed in :mod:`cmpx.analysis.generalization_runs`, the tables
made in :mod:`cmpx.analysis.generalization_tables` and
:mod:`cmpx.analysis.generalization_sweep`.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from cmpx.analysis.figures_generalization import plot_epochs_vs_e_c, plot_uncertainty
from cmpx.analysis.generalization_runs import duration_runs, runs
from cmpx.analysis.generalization_sweep import SWEEP_BEGIN, SWEEP_END, sweep_section
from cmpx.analysis.generalization_tables import (
    BEGIN,
    DUR_BEGIN,
    DUR_END,
    END,
    Section,
    duration_section,
    payload_section,
    with_section,
)

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "generalization.md"


def run_all(out: Path, overrides: list[str], start_at: str | None = None,
            part: str = "all") -> None:
    """The runs of ``part``, from ``start_at`` on, each a ``cmpx`` command."""
    chosen = {"all": runs(out) + duration_runs(out), "payload": runs(out),
              "duration": duration_runs(out)}[part]
    names = [name for name, _ in chosen]
    first = names.index(start_at) if start_at else 0
    for name, args in chosen[first:]:
        start = time.perf_counter()
        print("+ cmpx " + " ".join([*args, *overrides]), flush=True)
        subprocess.run([sys.executable, "-m", "cmpx.cli", *args, *overrides], check=True)
        print(f"{name}: {time.perf_counter() - start:.0f} s", flush=True)


def write(out: Path, section: Section | None, markers: tuple[str, str], missing: str,
          doc: Path = DOC, append: bool = False) -> str:
    """A section's tables into OUT and its text between ``doc``'s markers; the text
    (``missing`` when its runs are not in OUT/runs/)."""
    if section is None:
        return missing
    for name, frame in section.tables.items():
        frame.to_csv(out / name, index=False)
    doc.write_text(with_section(doc.read_text(), *markers, section.text, append=append))
    return section.text


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "generalization")
    parser.add_argument("--tables-only", action="store_true",
                        help="rebuild the tables from OUT/runs/ without running")
    parser.add_argument("--from", dest="start_at", metavar="RUN",
                        help="start at this run (e.g. loo_gpr), keeping the earlier ones")
    parser.add_argument("--part", choices=("all", "payload", "duration"), default="all",
                        help="run these runs only: duration, the task.durations runs; "
                        "payload, all the others (every part's tables are rebuilt)")
    args, overrides = parser.parse_known_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if not args.tables_only:
        run_all(out, overrides, args.start_at, args.part)
    print(write(out, payload_section(out), (BEGIN, END),
                "(the payload runs are not in OUT/runs/)"))
    sweep = sweep_section(out)
    if sweep is not None:
        plot_epochs_vs_e_c(sweep.tables["epochs_vs_e_c.csv"]).savefig(
            out / "epochs_vs_e_c.png", dpi=110)
        plot_uncertainty(sweep.tables["uncertainty.csv"]).savefig(out / "uncertainty.png",
                                                                  dpi=110)
    print(write(out, sweep, (SWEEP_BEGIN, SWEEP_END), "", append=True))
    print(write(out, duration_section(out), (DUR_BEGIN, DUR_END),
                "(the duration runs are not in OUT/runs/)"))


if __name__ == "__main__":
    main()
