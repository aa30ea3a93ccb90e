"""Generalization over the tool mass and the movement's duration: leave-one-out
and seeded expansion with the GP, LWR and mean initial TPs, on the task
instances holes x task.tool_masses and holes x task.durations.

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
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "generalization.md"
BEGIN, END = "<!-- generalization.py: begin -->", "<!-- generalization.py: end -->"

MASSES = "[0.5,1.5,2.5]"
SEED_MASSES, NEW_MASS = "[0.5,2.5]", "[1.5]"
N_RANDOM, ORDER_SEED = 5, 2026
#: The GP's mean first-execution e_p is to be at most this share of the mean baseline's.
TARGET = 0.5


def runs(out: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of every run, in order."""
    r = out / "runs"
    common = ["nthread=1", "log.mcap=false"]
    steps = [("learn", ["learn", f"task.tool_masses={MASSES}"])]
    steps += [(f"loo_{g}", ["loo", f"task.tool_masses={MASSES}", f"database.generalizer={g}",
                            f"database.path={r / 'learn' / 'database.npz'}"])
              for g in ("gpr", "lwr", "mean")]
    steps.append(("seed", ["learn", f"task.tool_masses={SEED_MASSES}"]))
    steps += [(f"expand_{g}", ["expand", f"task.tool_masses={NEW_MASS}",
                               f"database.generalizer={g}",
                               f"database.path={r / 'seed' / 'database.npz'}"])
              for g in ("gpr", "mean")]
    # protocol (c) from an empty database at the default mass, under each order policy;
    # the random orders are explicit lists, so that the seed (friction, noise) stays
    steps += [(f"order_{policy}", ["expand", f"task.order={policy}"])
              for policy in ("spanning", "uncertainty")]
    steps += [(f"order_random{k}", ["expand", f"task.order={random_order(k)}"])
              for k in range(N_RANDOM)]
    return [(name, [*args, *common, f"hydra.run.dir={r / name}"]) for name, args in steps]


def random_order(k: int) -> str:
    """The k-th random learning order of the 13 holes, as a task.order list."""
    order = np.random.default_rng([ORDER_SEED, k]).permutation(13)
    return "[" + ",".join(str(int(i)) for i in order) + "]"


def run_all(out: Path, overrides: list[str], start_at: str | None = None,
            part: str = "all") -> None:
    chosen = {"all": runs(out) + duration_runs(out), "payload": runs(out),
              "duration": duration_runs(out)}[part]
    names = [name for name, _ in chosen]
    first = names.index(start_at) if start_at else 0
    for name, args in chosen[first:]:
        start = time.perf_counter()
        print("+ cmpx " + " ".join([*args, *overrides]), flush=True)
        subprocess.run([sys.executable, "-m", "cmpx.cli", *args, *overrides], check=True)
        print(f"{name}: {time.perf_counter() - start:.0f} s", flush=True)


def table(summary: pd.DataFrame, by: str = "tool_mass") -> pd.DataFrame:
    """Mean first-execution e_p and epochs per (run, initial TP), by ``by`` (the tool
    mass or the duration) and overall."""
    rows = []
    for (run, initial), group in summary.groupby(["run", "initial"], sort=False):
        for mass, part in [("all", group), *group.groupby(by)]:
            rows.append({"run": run, "initial": initial, by: mass,
                         "instances": len(part), "converged": int(part["converged"].sum()),
                         "e_p_first_mean": part["e_p_first"].mean(),
                         "epochs_mean": part["epochs"].mean(),
                         "epochs_sem": part["epochs"].sem() if len(part) > 1 else 0.0})
    return pd.DataFrame(rows)


def markdown(t: pd.DataFrame, by: str = "tool_mass") -> str:
    head = {"tool_mass": "tool mass [kg]", "duration": "duration [s]"}[by]
    lines = [f"| run | initial TP | {head} | instances | converged | mean e_p first "
             "| mean epochs (± s.e.) |", "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for r in t.itertuples():
        value = getattr(r, by)
        mass = value if value == "all" else f"{value:g}"
        lines.append(f"| {r.run} | {r.initial} | {mass} | {r.instances} | {r.converged} | "
                     f"{r.e_p_first_mean:.2f} | {r.epochs_mean:.2f} ± {r.epochs_sem:.2f} |")
    return "\n".join(lines)


def order_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Total and mean epochs to learn every hole, per order-policy run."""
    rows = []
    for run, group in summary[summary["run"].str.startswith("order_")].groupby("run",
                                                                             sort=False):
        group = group.sort_values("order")
        rows.append({"run": run, "policy": run.removeprefix("order_").rstrip("0123456789"),
                     "order": " ".join(str(h) for h in group["hole"]),
                     "holes": len(group), "converged": int(group["converged"].sum()),
                     "epochs_total": int(group["epochs"].sum()),
                     "epochs_mean": group["epochs"].mean()})
    return pd.DataFrame(rows)


def order_markdown(t: pd.DataFrame) -> str:
    if t.empty:
        return "(not run)"
    lines = ["| run | policy | learning order (holes) | converged | total epochs |",
             "| --- | --- | --- | ---: | ---: |"]
    for r in t.itertuples():
        lines.append(f"| {r.run} | {r.policy} | {r.order} | {r.converged}/{r.holes} | "
                     f"{r.epochs_total} |")
    random = t[t["policy"] == "random"]["epochs_total"]
    if len(random):
        lines.append(f"\nRandom orders: {random.mean():.1f} total epochs on average "
                     f"(min {random.min()}, max {random.max()}, {len(random)} orders).")
    return "\n".join(lines)


def write_tables(out: Path, doc: Path = DOC) -> str:
    """Write OUT's tables from its runs and the section between ``doc``'s markers.

    Returns
    -------
    str
        The section's text.
    """
    frames = []
    for name, _ in runs(out):
        path = out / "runs" / name / "summary.csv"
        if path.exists():
            frames.append(pd.read_csv(path).assign(run=name))
    if not frames:
        return "(the payload runs are not in OUT/runs/)"
    summary = pd.concat(frames, ignore_index=True)
    # a loo run given a database holds only its loo rows; learn's are in run "learn"
    summary.to_csv(out / "summary.csv", index=False)
    payload = table(summary[summary["run"].isin(["learn", "loo_gpr", "loo_lwr", "loo_mean"])])
    seeded = table(summary[summary["run"].isin(["expand_gpr", "expand_mean"])])
    payload.to_csv(out / "payload_loo.csv", index=False)
    seeded.to_csv(out / "seeded_expand.csv", index=False)

    overall = payload[payload["tool_mass"] == "all"].set_index("run")["e_p_first_mean"]
    ratio = overall["loo_gpr"] / overall["loo_mean"]
    verdict = (f"The GP's mean first-execution e_p is {overall['loo_gpr']:.2f}, "
               f"{ratio:.2f} x the mean baseline's {overall['loo_mean']:.2f}: the target "
               f"(<= {TARGET:g} x) {'holds' if ratio <= TARGET else 'does NOT hold'}. "
               f"LWR: {overall['loo_lwr']:.2f}; zero TP (learn): {overall['learn']:.2f}.")
    from cmpx.database import Database
    from cmpx.protocols import query_scale

    db = Database.load(out / "runs" / "learn" / "database.npz")
    scale = query_scale(_Names(db.query_names), db)
    verdict += (f" The tool mass was scaled by {scale[2]:.1f} kg per metre (the full "
                f"database's; each instance's leave-one-out database gives its own), so "
                f"the LWR bandwidth of 0.05 m is {0.05 * scale[2]:.2f} kg along the mass.")
    orders = order_table(summary)
    orders.to_csv(out / "orders.csv", index=False)
    text = "\n\n".join([
        "Leave-one-out over 13 holes x masses " + MASSES.replace(",", ", ")
        + " kg (`results/generalization/payload_loo.csv`):", markdown(payload), verdict,
        f"Seeded expansion: a database learned at {SEED_MASSES.replace(',', ', ')} kg, "
        f"expanded at {NEW_MASS} kg (`results/generalization/seeded_expand.csv`):",
        markdown(seeded),
        "Order policies of `cmpx expand` (13 holes at 1.5 kg from an empty database, "
        "GP; `results/generalization/orders.csv`):", order_markdown(orders)])
    head, rest = doc.read_text().split(BEGIN)
    _, tail = rest.split(END)
    doc.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
    return text


# --- the movement's duration: leave-one-out and seeded expansion ---------------

DURATIONS = "[3.0,4.0,5.0]"
SEED_DURATIONS, NEW_DURATION = "[3.0,5.0]", "[4.0]"
DUR_BEGIN = "<!-- generalization.py duration: begin -->"
DUR_END = "<!-- generalization.py duration: end -->"


def duration_runs(out: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of every duration run, in order: learn, loo with
    each generalizer, the seed database and its expansion at the middle duration."""
    r = out / "runs"
    common = ["nthread=1", "log.mcap=false"]
    steps = [("dur_learn", ["learn", f"task.durations={DURATIONS}"])]
    steps += [(f"dur_loo_{g}", ["loo", f"task.durations={DURATIONS}",
                                f"database.generalizer={g}",
                                f"database.path={r / 'dur_learn' / 'database.npz'}"])
              for g in ("gpr", "lwr", "mean")]
    steps.append(("dur_seed", ["learn", f"task.durations={SEED_DURATIONS}"]))
    steps += [(f"dur_expand_{g}", ["expand", f"task.durations={NEW_DURATION}",
                                   f"database.generalizer={g}",
                                   f"database.path={r / 'dur_seed' / 'database.npz'}"])
              for g in ("gpr", "mean")]
    return [(name, [*args, *common, f"hydra.run.dir={r / name}"]) for name, args in steps]


def write_duration_tables(out: Path, doc: Path = DOC) -> str:
    """Write OUT's duration tables from its runs and the section between ``doc``'s
    duration markers.

    Returns
    -------
    str
        The section's text.
    """
    frames = []
    for name, _ in duration_runs(out):
        path = out / "runs" / name / "summary.csv"
        if path.exists():
            frames.append(pd.read_csv(path).assign(run=name))
    if not frames:
        return "(the duration runs are not in OUT/runs/)"
    summary = pd.concat(frames, ignore_index=True)
    summary.to_csv(out / "duration_summary.csv", index=False)
    loo = table(summary[summary["run"].isin(["dur_learn", "dur_loo_gpr", "dur_loo_lwr",
                                             "dur_loo_mean"])], by="duration")
    seeded = table(summary[summary["run"].isin(["dur_expand_gpr", "dur_expand_mean"])],
                   by="duration")
    loo.to_csv(out / "duration_loo.csv", index=False)
    seeded.to_csv(out / "duration_expand.csv", index=False)
    overall = loo[loo["duration"] == "all"].set_index("run")["e_p_first_mean"]
    parts = []
    if {"dur_loo_gpr", "dur_loo_mean"} <= set(overall.index):
        ratio = overall["dur_loo_gpr"] / overall["dur_loo_mean"]
        parts.append(
            f"The GP's mean first-execution e_p is {overall['dur_loo_gpr']:.2f}, "
            f"{ratio:.2f} x the mean baseline's {overall['dur_loo_mean']:.2f}: the target "
            f"(<= {TARGET:g} x) {'holds' if ratio <= TARGET else 'does NOT hold'}.")
        if "dur_loo_lwr" in overall.index:
            parts.append(f"LWR: {overall['dur_loo_lwr']:.2f}.")
    if "dur_learn" in overall.index:
        parts.append(f"Zero TP (learn): {overall['dur_learn']:.2f}.")
    db_path = out / "runs" / "dur_learn" / "database.npz"
    if db_path.exists():
        from cmpx.database import Database
        from cmpx.protocols import query_scale

        db = Database.load(db_path)
        scale = query_scale(_Names(db.query_names), db)
        parts.append(f"The duration was scaled by {scale[-1]:.1f} s per metre (the full "
                     f"database's), so the LWR bandwidth of 0.05 m is "
                     f"{0.05 * scale[-1]:.2f} s along the duration.")
    text = "\n\n".join([
        "Leave-one-out over 13 holes x durations " + DURATIONS.replace(",", ", ")
        + " s at 1.5 kg (`results/generalization/duration_loo.csv`; e_p as measured, each "
        "instance's e_c scaled by its steps):", markdown(loo, by="duration"), " ".join(parts),
        f"Seeded expansion: a database learned at {SEED_DURATIONS.replace(',', ', ')} s, "
        f"expanded at {NEW_DURATION} s (`results/generalization/duration_expand.csv`):",
        markdown(seeded, by="duration")])
    head, rest = doc.read_text().split(DUR_BEGIN)
    _, tail = rest.split(DUR_END)
    doc.write_text(f"{head}{DUR_BEGIN}\n{text}\n{DUR_END}{tail}")
    return text


class _Names:
    """What :func:`cmpx.protocols.query_scale` reads of a setup: its query's names."""

    def __init__(self, names):
        self.query_names = tuple(names)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "generalization")
    parser.add_argument("--tables-only", action="store_true",
                        help="rebuild the tables from OUT/runs/ without running")
    parser.add_argument("--from", dest="start_at", metavar="RUN",
                        help="start at this run (e.g. loo_gpr), keeping the earlier ones")
    parser.add_argument("--part", choices=("all", "payload", "duration"), default="all",
                        help="run these runs only (the tables of every part are rebuilt)")
    args, overrides = parser.parse_known_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.tables_only:
        run_all(args.out, overrides, args.start_at, args.part)
    print(write_tables(args.out))
    print(write_duration_tables(args.out))


if __name__ == "__main__":
    main()
