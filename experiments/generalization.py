"""Generalization over the tool mass: leave-one-out and seeded expansion with the
GP, LWR and mean initial TPs, on the task instances holes x task.tool_masses.

    python experiments/generalization.py --out results/generalization [overrides ...]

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

Then writes OUT/payload_loo.csv (per protocol and initial TP: the instances,
their mean first-execution e_p and epochs, by tool mass and overall),
OUT/seeded_expand.csv (the same for the seeded expansions), OUT/summary.csv
(every run's summary.csv joined), OUT/orders.csv (each order run's learning
order and total epochs), and the tables between the markers of
docs/generalization.md. ``--tables-only`` rebuilds the tables from the runs
already in OUT/runs/.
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
    steps += sweep_steps(r)
    return [(name, [*args, *common, f"hydra.run.dir={r / name}"]) for name, args in steps]


def random_order(k: int) -> str:
    """The k-th random learning order of the 13 holes, as a task.order list."""
    order = np.random.default_rng([ORDER_SEED, k]).permutation(13)
    return "[" + ",".join(str(int(i)) for i in order) + "]"


def run_all(out: Path, overrides: list[str], start_at: str | None = None) -> None:
    names = [name for name, _ in runs(out)]
    first = names.index(start_at) if start_at else 0
    for name, args in runs(out)[first:]:
        start = time.perf_counter()
        print("+ cmpx " + " ".join([*args, *overrides]), flush=True)
        subprocess.run([sys.executable, "-m", "cmpx.cli", *args, *overrides], check=True)
        print(f"{name}: {time.perf_counter() - start:.0f} s", flush=True)


def table(summary: pd.DataFrame) -> pd.DataFrame:
    """Mean first-execution e_p and epochs per (run, initial TP), by tool mass and overall."""
    rows = []
    for (run, initial), group in summary.groupby(["run", "initial"], sort=False):
        for mass, part in [("all", group), *group.groupby("tool_mass")]:
            rows.append({"run": run, "initial": initial, "tool_mass": mass,
                         "instances": len(part), "converged": int(part["converged"].sum()),
                         "e_p_first_mean": part["e_p_first"].mean(),
                         "epochs_mean": part["epochs"].mean(),
                         "epochs_sem": part["epochs"].sem() if len(part) > 1 else 0.0})
    return pd.DataFrame(rows)


def markdown(t: pd.DataFrame) -> str:
    lines = ["| run | initial TP | tool mass [kg] | instances | converged | mean e_p first "
             "| mean epochs (± s.e.) |", "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for r in t.itertuples():
        mass = r.tool_mass if r.tool_mass == "all" else f"{r.tool_mass:g}"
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
    args, overrides = parser.parse_known_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.tables_only:
        run_all(args.out, overrides, args.start_at)
    print(write_tables(args.out))
    print(write_sweep(args.out))



# --- Epochs against e_c, the layout's tips, the GP's uncertainty -----------------------
# Runs that learn past e_c (learner.stop_at_e_c=false): the required epochs at any
# threshold follow from the recorded curves by cmpx.convergence.epochs_to_threshold.

SWEEP_BEGIN = "<!-- generalization.py sweep: begin -->"
SWEEP_END = "<!-- generalization.py sweep: end -->"
#: Epochs every instance runs; enough that each curve meets 0.5 x e_c (checked, reported).
SWEEP_EPOCHS = 20
#: The thresholds, as multiples of the frozen e_c.
EC_FACTORS = np.round(np.linspace(0.5, 2.0, 31), 3)
GENERALIZERS = ("gpr", "lwr", "mean")
#: (task label, run prefix, its task.tool_masses override or None).
SWEEP_TASKS = (("payload", "sweep", MASSES), ("one mass", "sweep1", None))
INITIAL_STYLE = {"zero": ("k", "o"), "mean": ("tab:orange", "s"), "lwr": ("tab:green", "^"),
                 "gpr": ("tab:blue", "D")}


def sweep_steps(r: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of the runs that learn past e_c, under ``r``."""
    past = ["learner.stop_at_e_c=false", f"learner.max_epochs={SWEEP_EPOCHS}"]
    steps = []
    for _, prefix, masses in SWEEP_TASKS:
        task = [] if masses is None else [f"task.tool_masses={masses}"]
        steps.append((f"{prefix}_learn", ["learn", *task, *past]))
        steps += [(f"{prefix}_loo_{g}", ["loo", *task, *past, f"database.generalizer={g}",
                                         f"database.path={r / f'{prefix}_learn' / 'database.npz'}"])
                  for g in GENERALIZERS]
    return steps


def sweep_runs(out: Path, prefix: str) -> list[tuple[str, str, str]]:
    """(run name, protocol, initial TP) of one task's runs past e_c."""
    return [(f"{prefix}_learn", "learn", "zero"),
            *[(f"{prefix}_loo_{g}", "loo", g) for g in GENERALIZERS]]


def sweep_tables(out: Path) -> dict[str, pd.DataFrame]:
    """The e_c sweep, the instances, the tips and the Spearman tables from OUT's runs.

    Returns
    -------
    dict of DataFrame
        ``sweep`` (epochs_vs_e_c.csv), ``instances`` (uncertainty.csv: one row
        per instance and initial TP), ``tips`` (tips.csv), ``spearman``
        (uncertainty_spearman.csv), ``never`` (instances whose curve never
        met 0.5 x e_c).
    """
    from cmpx.analysis import generalization as ga

    sweep, instances, tips, stats = [], [], [], []
    for label, prefix, _ in SWEEP_TASKS:
        per_task = []
        for name, protocol, initial in sweep_runs(out, prefix):
            run = out / "runs" / name
            if not (run / "summary.csv").exists():
                continue
            epochs = pd.read_csv(run / "epochs.csv")
            summary = pd.read_csv(run / "summary.csv")
            summary = summary[summary["protocol"] == protocol]
            e_c = float(epochs["e_c"].iloc[0])
            e_p = ga.curves(epochs, protocol)
            sweep.append(ga.epochs_against_e_c(e_p, e_c, EC_FACTORS, initial)
                         .assign(task=label))
            rows = ga.instance_table(summary, e_p, e_c).assign(task=label, initial=initial)
            rows["epochs_run"] = e_p.notna().sum(axis=1).loc[
                list(zip(rows["hole"], rows["tool_mass"], strict=True))].to_numpy()
            per_task.append(rows)
        if not per_task:
            continue
        task_rows = pd.concat(per_task, ignore_index=True)
        instances.append(task_rows)
        tips.append(ga.tips_table(task_rows).assign(task=label))
        gp = task_rows[task_rows["initial"] == "gpr"]
        if "gp_std" in gp and len(gp) > 2:
            subsets = [("all", gp)]
            if gp["tool_mass"].nunique() > 1:
                subsets += [(f"{m:g}", part) for m, part in gp.groupby("tool_mass")]
            for subset, part in subsets:
                for target in ("e_p_first", "epochs_half_e_c"):
                    rho, p = ga.spearman(part["gp_std"], part[target])
                    stats.append({"task": label, "tool_mass": subset, "against": target,
                                  "n": len(part), "rho": rho, "p": p})
    front = ["task"]
    sweep = pd.concat(sweep, ignore_index=True)
    sweep = sweep[front + [c for c in sweep.columns if c not in front]]
    instances = pd.concat(instances, ignore_index=True)
    keep = ["task", "initial", "hole", "tool_mass", "x", "y", "tip", "extreme_mass",
            "gp_std", "e_p_first", "epochs", "converged", "epochs_half_e_c",
            "converged_half_e_c", "epochs_run"]
    instances = instances[[c for c in keep if c in instances.columns]]
    tips = pd.concat(tips, ignore_index=True)
    tips = tips[front + [c for c in tips.columns if c not in front]]
    never = instances[~instances["converged_half_e_c"]]
    return {"sweep": sweep, "instances": instances, "tips": tips,
            "spearman": pd.DataFrame(stats, columns=["task", "tool_mass", "against", "n",
                                                     "rho", "p"]),
            "never": never}


def plot_epochs_vs_e_c(sweep: pd.DataFrame):
    """Mean required epochs against the threshold, one panel per task, one line per
    initial TP (all masses); a threshold that some instance never met is marked
    with an open red circle (its mean counts those at the epochs they ran).

    Returns
    -------
    matplotlib.figure.Figure
        Each panel's lines carry the initial TP's name as label; the marks are
        one line labelled ``not converged`` per panel.
    """
    from matplotlib.figure import Figure

    tasks = list(dict.fromkeys(sweep["task"]))
    fig = Figure(figsize=(5.2 * len(tasks), 4.0), layout="constrained")
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    for ax, task in zip(axes, tasks, strict=True):
        part = sweep[(sweep["task"] == task) & (sweep["tool_mass"] == "all")]
        for initial, rows in part.groupby("initial", sort=False):
            color, marker = INITIAL_STYLE.get(initial, ("grey", "."))
            ax.plot(rows["e_c_factor"], rows["epochs_mean"], color=color, marker=marker,
                    markersize=3.5, label=initial)
        short = part[part["converged"] < part["instances"]]
        ax.plot(short["e_c_factor"], short["epochs_mean"], linestyle="none", marker="o",
                markersize=9, markerfacecolor="none", markeredgecolor="red",
                label="not converged")
        n = int(part["instances"].max())
        ax.set_title(f"{task}: {n} instances")
        ax.set_xlabel("e_c / frozen e_c")
        ax.set_ylabel("mean epochs to e_p <= e_c")
        ax.axvline(1.0, color="grey", linewidth=0.8, linestyle=":")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def plot_uncertainty(instances: pd.DataFrame):
    """The GP's predictive standard deviation of each held-out instance's initial TP
    against its first-execution e_p, one panel per task; colour: tool mass,
    filled: interior hole, open: tip hole.

    Returns
    -------
    matplotlib.figure.Figure
        One point per GP leave-one-out instance (the ``gp_std`` rows).
    """
    from matplotlib.figure import Figure

    gp = instances[(instances["initial"] == "gpr") & instances["gp_std"].notna()]
    tasks = list(dict.fromkeys(gp["task"]))
    fig = Figure(figsize=(5.2 * len(tasks), 4.0), layout="constrained")
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    colors = ["tab:blue", "tab:orange", "tab:red", "tab:green", "tab:purple"]
    for ax, task in zip(axes, tasks, strict=True):
        part = gp[gp["task"] == task]
        for i, (mass, rows) in enumerate(part.groupby("tool_mass")):
            for tip, sel in rows.groupby("tip"):
                ax.plot(sel["gp_std"], sel["e_p_first"], linestyle="none", marker="o",
                        color=colors[i % len(colors)],
                        markerfacecolor="none" if tip else colors[i % len(colors)],
                        label=f"{mass:g} kg, {'tip' if tip else 'interior'}")
        ax.set_title(f"{task}: GP leave-one-out, {len(part)} instances")
        ax.set_xlabel("GP predictive std of the initial TP (mean over weights) [Nm]")
        ax.set_ylabel("first-execution e_p [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def sweep_markdown(t: dict[str, pd.DataFrame], out: Path) -> str:
    """The docs section of the sweep: its tables and what they say, from ``t``."""
    sweep, tips, stats = t["sweep"], t["tips"], t["spearman"]
    allm = sweep[sweep["tool_mass"] == "all"]
    e_c = float(allm.loc[allm["e_c_factor"] == 1.0, "e_c"].iloc[0])
    show = [0.5, 0.75, 1.0, 1.5, 2.0]
    parts = []
    lines = ["| task | initial TP | " + " | ".join(f"{f:g} e_c" for f in show) + " |",
             "| --- | --- |" + " ---: |" * len(show)]
    for (task, initial), rows in allm.groupby(["task", "initial"], sort=False):
        cells = []
        for f in show:
            r = rows[np.isclose(rows["e_c_factor"], f)].iloc[0]
            mark = "" if r.converged == r.instances else f" ({r.converged}/{r.instances})"
            cells.append(f"{r.epochs_mean:.2f}{mark}")
        lines.append(f"| {task} | {initial} | " + " | ".join(cells) + " |")
    parts.append(f"Mean epochs to the first e_p <= e_c, at thresholds from 0.5 to 2 x the "
                 f"frozen e_c = {e_c:g} (`results/generalization/epochs_vs_e_c.csv`, every "
                 f"{EC_FACTORS[1] - EC_FACTORS[0]:.2f} x e_c, and by tool mass; "
                 f"(k/n): only k of the n instances met it):")
    parts.append("\n".join(lines))
    never = t["never"]
    runs_e = int(t["instances"]["epochs_run"].max())
    if never.empty:
        parts.append(f"Every instance of every run met 0.5 x e_c within its {runs_e} epochs, "
                     "so every count in the table is an exact first crossing.")
    else:
        listed = "; ".join(f"{r.task} {r.initial} hole {r.hole} at {r.tool_mass:g} kg"
                           for r in never.itertuples())
        parts.append(f"Not every instance met 0.5 x e_c within {runs_e} epochs: {listed}. "
                     "They are counted at the epochs they ran (the mean is then a lower "
                     "bound) and marked in the figure.")
    parts.append(_sweep_verdict(allm))
    parts.append(_same_as_stopping(out))
    parts.append("![epochs against e_c](../results/generalization/epochs_vs_e_c.png)")

    lines = ["| task | initial TP | group | instances | mean e_p first | mean epochs "
             "| mean epochs to 0.5 e_c |", "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for r in tips.itertuples():
        lines.append(f"| {r.task} | {r.initial} | {r.group} | {r.instances} | "
                     f"{r.e_p_first_mean:.2f} | {r.epochs_mean:.2f} | "
                     f"{r.epochs_half_e_c_mean:.2f} |")
    parts.append("The layout's tips (holes " + ", ".join(str(h) for h in _tips())
                 + ") against its interior, and, for the payload, the extreme masses "
                 "(the ends of the mass range) against the middle one "
                 "(`results/generalization/tips.csv`; epochs at the frozen e_c and at "
                 "0.5 x e_c):")
    parts.append("\n".join(lines))
    parts.append(_tips_verdict(tips))

    lines = ["| task | tool mass [kg] | against | n | Spearman rho | p |",
             "| --- | --- | --- | ---: | ---: | ---: |"]
    for r in stats.itertuples():
        lines.append(f"| {r.task} | {r.tool_mass} | {r.against} | {r.n} | {r.rho:.3f} | "
                     f"{r.p:.3g} |")
    parts.append("The GP's predictive standard deviation of each held-out instance's "
                 "initial TP (`gp_std`) against that instance's first-execution e_p and "
                 "its epochs to 0.5 x e_c (`results/generalization/uncertainty.csv`, "
                 "`uncertainty_spearman.csv`):")
    parts.append("\n".join(lines))
    parts.append(_uncertainty_verdict(stats, t["instances"]))
    parts.append("![GP std against first-execution e_p](../results/generalization/"
                 "uncertainty.png)")
    return "\n\n".join(parts)


def _tips() -> tuple[int, ...]:
    from cmpx.analysis.generalization import TIP_HOLES

    return TIP_HOLES


def _tips_verdict(tips: pd.DataFrame) -> str:
    said = []
    for (task, initial), rows in tips.groupby(["task", "initial"], sort=False):
        g = rows.set_index("group")["e_p_first_mean"]
        text = (f"{task}, {initial}: e_p first {g['tip holes']:.2f} at the tips, "
                f"{g['interior holes']:.2f} inside ({g['tip holes'] / g['interior holes']:.2f} x)")
        if "extreme masses" in g:
            text += (f"; {g['extreme masses']:.2f} at the extreme masses, "
                     f"{g['middle masses']:.2f} at the middle one "
                     f"({g['extreme masses'] / g['middle masses']:.2f} x)")
        said.append(text)
    return "Ratios of the mean first-execution e_p: " + "; ".join(said) + "."


def _uncertainty_verdict(stats: pd.DataFrame, instances: pd.DataFrame) -> str:
    said = []
    for r in stats[stats["against"] == "e_p_first"].itertuples():
        where = f"{r.tool_mass} kg, " if r.tool_mass != "all" else ""
        verdict = ("a significant positive rank correlation" if r.p < 0.05 and r.rho > 0
                   else "a significant negative rank correlation" if r.p < 0.05
                   else "no significant rank correlation")
        said.append(f"{r.task} ({where}n = {r.n}): rho = {r.rho:.2f}, p = {r.p:.2g}, "
                    f"{verdict}")
    text = ("The GP's std against the first-execution e_p (at the 5 % level, each test "
            f"on its own; {len(stats)} tests in the table): " + "; ".join(said) + ".")
    gp = instances[(instances["initial"] == "gpr") & instances["gp_std"].notna()]
    for task, part in gp.groupby("task", sort=False):
        std = part.groupby("tip")["gp_std"].mean()
        e_p = part.groupby("tip")["e_p_first"].mean()
        text += (f" {task}: the mean gp_std is {std[True]:.3f} Nm at the tips and "
                 f"{std[False]:.3f} Nm inside ({std[True] / std[False]:.2f} x), the mean "
                 f"first-execution e_p {e_p[True]:.2f} and {e_p[False]:.2f} "
                 f"({e_p[True] / e_p[False]:.2f} x).")
    return text


def _sweep_verdict(allm: pd.DataFrame) -> str:
    said = []
    for task, rows in allm.groupby("task", sort=False):
        at = rows[np.isclose(rows["e_c_factor"], EC_FACTORS[0])].set_index("initial")
        above = rows[rows["epochs_mean"] > 1.0].groupby("initial")["e_c_factor"].max()

        def floor(name: str, above=above) -> str:
            last = above.get(name)
            if last is None:
                return f"{name} everywhere"
            if last >= EC_FACTORS[-1]:
                return f"{name} nowhere up to {EC_FACTORS[-1]:g} x e_c"
            return f"{name} from {EC_FACTORS[EC_FACTORS > last][0]:g} x e_c"

        said.append(f"{task}: at {EC_FACTORS[0]:g} x e_c " + ", ".join(
            f"{name} {at.loc[name, 'epochs_mean']:.2f}" for name in at.index)
            + " epochs; the mean count is on the floor of 1 (every instance at its first "
            "execution) " + ", ".join(floor(name) for name in at.index))
    return "Mean epochs: " + "; ".join(said) + "."


def _same_as_stopping(out: Path) -> str:
    """Whether the payload runs past e_c give the stopping runs' counts and first e_p."""
    pairs = [("sweep_learn", "learn"), *[(f"sweep_loo_{g}", f"loo_{g}") for g in GENERALIZERS]]
    diffs, n = [], 0
    for past, stop in pairs:
        a, b = (out / "runs" / past / "summary.csv"), (out / "runs" / stop / "summary.csv")
        if not (a.exists() and b.exists()):
            return ""
        key = ["protocol", "hole", "tool_mass"]
        a = pd.read_csv(a).set_index(key).sort_index()
        b = pd.read_csv(b).set_index(key).sort_index().loc[a.index]
        n += len(a)
        diffs.append(((a["epochs"] != b["epochs"]).sum(),
                      float((a["e_p_first"] - b["e_p_first"]).abs().max())))
    bad = sum(d for d, _ in diffs)
    worst = max(e for _, e in diffs)
    return (f"The payload runs past e_c and the runs that stop (the section above) agree "
            f"on all {n} instances: {bad} epoch counts differ at the frozen e_c, and the "
            f"first-execution e_p " + ("is identical." if worst == 0 else
                                       f"differs by at most {worst:.3g}."))


def write_sweep(out: Path, doc: Path = DOC) -> str:
    """Write OUT's sweep tables and figures from its runs and the section between
    ``doc``'s sweep markers (appended at the end when the markers are missing).

    Returns
    -------
    str
        The section's text ("" when the runs are missing).
    """
    if not (out / "runs" / "sweep_learn" / "summary.csv").exists():
        return ""
    t = sweep_tables(out)
    t["sweep"].to_csv(out / "epochs_vs_e_c.csv", index=False)
    t["instances"].to_csv(out / "uncertainty.csv", index=False)
    t["tips"].to_csv(out / "tips.csv", index=False)
    t["spearman"].to_csv(out / "uncertainty_spearman.csv", index=False)
    plot_epochs_vs_e_c(t["sweep"]).savefig(out / "epochs_vs_e_c.png", dpi=110)
    plot_uncertainty(t["instances"]).savefig(out / "uncertainty.png", dpi=110)
    text = sweep_markdown(t, out)
    body = doc.read_text()
    if SWEEP_BEGIN not in body:
        body = body.rstrip("\n") + f"\n\n{SWEEP_BEGIN}\n{SWEEP_END}\n"
    head, rest = body.split(SWEEP_BEGIN)
    _, tail = rest.split(SWEEP_END)
    doc.write_text(f"{head}{SWEEP_BEGIN}\n{text}\n{SWEEP_END}{tail}")
    return text


if __name__ == "__main__":
    main()
