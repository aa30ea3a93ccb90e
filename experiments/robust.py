"""The robust law (``learner=robust``) beside the paper's law: ``results/robust/``.

Stability, 50 epochs, Fig. 5, the peg's entry, seeds and noise, a TP held fixed.

    python experiments/robust.py             # everything (~15 min here), into results/robust/
    python experiments/robust.py --from-csv  # README.md and long_run.png from the CSVs
    python experiments/robust.py --stability # only step 1, then README.md from the CSVs
    python experiments/robust.py --entry     # only step 4, then README.md from the CSVs
    python experiments/robust.py --variants  # only step 5, then README.md from the CSVs
    python experiments/robust.py --held      # only step 6, then README.md from the CSVs

Steps, at the defaults (seed 0, e_c = 23.59 as frozen in
``configs/learner/default.yaml``, no recalibration):

1. ``cmpx stability learner=robust`` into ``<out>/stability/``, and with
   ``stability.axis=rx`` ... ``rz`` into ``stability_rx/`` ... ``stability_rz/``,
   again without the joints' friction into ``stability_r*_nofriction/``.
2. ``cmpx learn learner.stop_at_e_c=false learner.max_epochs=50`` at all 13
   holes with ``learner=robust`` and with the paper's law: ``long_run_robust.csv``,
   ``long_run_default.csv``; their checks ``long_run_checks.csv``.
3. ``experiments/reproduce_fig5.py --out <out>/fig5 learner=robust``; both laws'
   epochs side by side in ``protocols.csv``.
4. Where the peg enters the hole, in-process, with and without joint friction:
   ``entry.csv`` and ``entry_summary.csv``
   (:func:`cmpx.analysis.robust_runs.entry_table`).
5. The robust law's long run at other seeds and without (part of) the sensor
   noise (``cmpx.analysis.robust.VARIANTS``): ``long_run_robust_variants.csv``,
   ``variants_checks.csv``.
6. Its TP after epoch 50 held fixed for 50 more noisy executions, in-process:
   ``held_fixed.csv``, ``held_fixed_checks.csv``
   (:func:`cmpx.analysis.robust_runs.held_fixed_table`).

Then ``floor_model.csv`` (the filter's floor in the model of eq 18),
``long_run.png`` and ``README.md``. The checks are defined in
:mod:`cmpx.analysis.robust`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from cmpx.analysis.figures_robust import plot_long_runs
from cmpx.analysis.robust import (
    EPOCHS,
    LAWS,
    LONG_COLUMNS,
    ROT_AXES,
    VARIANTS,
    checks,
    entry_summary,
    floor_model,
    held_checks,
    protocols_table,
    variant_checks,
)
from cmpx.analysis.robust_readme import readme

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: What the robust law is compared with: the defaults' stability check and Fig. 5.
PAPER_STABILITY = ROOT / "results/stability/cmpx_stability/identification.json"
PAPER_FIG5 = ROOT / "results/fig5/table.csv"


def cmpx(*args: str) -> None:
    """Run a cmpx command (the installed entry point of this interpreter)."""
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True, cwd=ROOT)


def stability_runs(out: Path) -> None:
    """Step 1: ``cmpx stability learner=robust`` on z and on each rotation axis."""
    out.mkdir(parents=True, exist_ok=True)
    cmpx("stability", "learner=robust", f"hydra.run.dir={out / 'stability'}")
    for axis in ROT_AXES:
        cmpx("stability", "learner=robust", f"stability.axis={axis}",
             f"hydra.run.dir={out / f'stability_{axis}'}")
    # the same without the joints' friction, to see what it does to the rotation loop
    for axis in ROT_AXES:
        cmpx("stability", "learner=robust", f"stability.axis={axis}", "robot.frictionloss=0",
             f"hydra.run.dir={out / f'stability_{axis}_nofriction'}")


def long_runs(out: Path, runs: dict[str, tuple[list[str], list[str]]], name: str) -> None:
    """``cmpx learn <law> ... <extra>`` for EPOCHS epochs past e_c per entry of ``runs``
    (label -> (law, extra) overrides); their epochs into ``<out>/<name>``: one file
    per label when ``name`` holds ``{}``, else one with a ``variant`` column."""
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, (law, extra)) in enumerate(runs.items()):
            run_dir = Path(tmp) / f"run{k}"
            cmpx("learn", *law, "learner.stop_at_e_c=false", f"learner.max_epochs={EPOCHS}",
                 "log.mcap=false", *extra, f"hydra.run.dir={run_dir}")
            epochs = pd.read_csv(run_dir / "epochs.csv")[LONG_COLUMNS]
            if "{}" in name:
                epochs.to_csv(out / name.format(label), index=False)
            else:
                frames.append(epochs.assign(variant=label))
    if frames:
        pd.concat(frames).to_csv(out / name, index=False)


def variant_runs(out: Path) -> None:
    """Step 5: the robust law's long run in each variant of ``VARIANTS``."""
    long_runs(out, {name: (LAWS["robust"], extra) for name, extra in VARIANTS.items()},
              "long_run_robust_variants.csv")


def entry(out: Path) -> None:
    """Step 4: ``entry.csv``."""
    from cmpx.analysis.robust_runs import entry_table

    entry_table().to_csv(out / "entry.csv", index=False, float_format="%.6g")


def held_runs(out: Path) -> None:
    """Step 6: ``held_fixed.csv``."""
    from cmpx.analysis.robust_runs import held_fixed_table

    held_fixed_table().to_csv(out / "held_fixed.csv", index=False, float_format="%.9g")


def write_outputs(out: Path) -> None:
    """The checks, protocols.csv, floor_model.csv, long_run.png and README.md from the CSVs."""
    longs = {law: pd.read_csv(out / f"long_run_{law}.csv") for law in LAWS}
    pd.concat([checks(long, law) for law, long in longs.items()]).to_csv(
        out / "long_run_checks.csv", index=False, float_format="%.6g")
    for table, name in ((variant_checks(out), "variants_checks.csv"),
                        (held_checks(out), "held_fixed_checks.csv")):
        if table is not None:
            table.to_csv(out / name, index=False, float_format="%.6g")
    protocols_table(out / "fig5" / "table.csv", PAPER_FIG5).to_csv(
        out / "protocols.csv", index=False, float_format="%.6g")
    floor_model(json.loads((out / "stability" / "identification.json").read_text())).to_csv(
        out / "floor_model.csv", index=False, float_format="%.6g")
    plot_long_runs(longs, out / "long_run.png")
    if (out / "entry.csv").exists():
        entry_summary(pd.read_csv(out / "entry.csv"), float(longs["robust"].e_c.iloc[0])).to_csv(
            out / "entry_summary.csv", index=False, float_format="%.6g")
    (out / "README.md").write_text(readme(out, PAPER_STABILITY))


def run(out: Path, jobs: int) -> None:
    """Every step of the module docstring, then :func:`write_outputs`."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    stability_runs(out)
    long_runs(out, {law: (overrides, []) for law, overrides in LAWS.items()}, "long_run_{}.csv")
    fig5 = out / "fig5"
    if fig5.exists():
        shutil.rmtree(fig5)
    subprocess.run([sys.executable, str(HERE / "reproduce_fig5.py"), "--out", str(fig5),
                    "--jobs", str(jobs), "learner=robust"], check=True, cwd=ROOT)
    entry(out)
    variant_runs(out)
    held_runs(out)
    write_outputs(out)
    print(f"robust.py: {time.perf_counter() - start:.0f} s; outputs in {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "robust")
    parser.add_argument("--jobs", type=int, default=1, help="reproduce_fig5.py's --jobs")
    # one step alone, the first chosen in this order
    steps = {"held": (held_runs, "only step 6 (a TP held fixed after 50 epochs)"),
             "variants": (variant_runs, "only step 5 (other seeds, sensor noise off or in part)"),
             "entry": (entry, "only step 4 (entry.csv)"),
             "stability": (stability_runs, "only step 1 (cmpx stability)")}
    for name, (_, text) in steps.items():
        parser.add_argument(f"--{name}", action="store_true",
                            help=f"{text}, then rewrite the README")
    parser.add_argument("--from-csv", action="store_true",
                        help="only rewrite README.md, the checks and the figure")
    args = parser.parse_args(argv)
    chosen = [step for name, (step, _) in steps.items() if getattr(args, name)]
    if chosen:
        chosen[0](args.out)
    if chosen or args.from_csv:
        write_outputs(args.out)
    else:
        run(args.out, args.jobs)
    print((args.out / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
