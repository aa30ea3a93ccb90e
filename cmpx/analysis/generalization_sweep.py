"""The generalization sweep's tables and its section of ``docs/generalization.md``.

The required epochs against e_c, the layout's tips against its interior and
the GP's uncertainty against its error, from the runs of
``experiments/generalization.py`` that learn past e_c (the metrics:
:mod:`cmpx.analysis.generalization`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cmpx.analysis.generalization_runs import GENERALIZERS, SWEEP_TASKS, sweep_runs
from cmpx.analysis.generalization_tables import Section

SWEEP_BEGIN = "<!-- generalization.py sweep: begin -->"
SWEEP_END = "<!-- generalization.py sweep: end -->"
#: The thresholds, as multiples of the frozen e_c.
EC_FACTORS = np.round(np.linspace(0.5, 2.0, 31), 3)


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


def sweep_section(out: Path) -> Section | None:
    """The sweep's tables and its section of ``docs/generalization.md``, from OUT/runs/.

    Parameters
    ----------
    out : Path
        The output directory (``OUT/runs/sweep*_<run>/``).

    Returns
    -------
    Section or None
        Tables ``epochs_vs_e_c.csv``, ``uncertainty.csv``, ``tips.csv`` and
        ``uncertainty_spearman.csv`` (:func:`sweep_tables`); None when the
        sweep has not run.
    """
    if not (out / "runs" / "sweep_learn" / "summary.csv").exists():
        return None
    t = sweep_tables(out)
    return Section(sweep_markdown(t, out), {
        "epochs_vs_e_c.csv": t["sweep"], "uncertainty.csv": t["instances"],
        "tips.csv": t["tips"], "uncertainty_spearman.csv": t["spearman"]})
