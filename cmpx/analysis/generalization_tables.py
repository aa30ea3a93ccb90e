"""The payload and duration tables of the generalization runs, and their docs sections.

Mean first-execution e_p and epochs per run and initial TP, by tool mass or
duration, and the order policies' total epochs, from the runs of
``experiments/generalization.py``; the sections go between the markers of
``docs/generalization.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from cmpx.analysis.generalization_runs import (
    DURATIONS,
    MASSES,
    NEW_DURATION,
    NEW_MASS,
    SEED_DURATIONS,
    SEED_MASSES,
    duration_runs,
    runs,
)

BEGIN, END = "<!-- generalization.py: begin -->", "<!-- generalization.py: end -->"
DUR_BEGIN = "<!-- generalization.py duration: begin -->"
DUR_END = "<!-- generalization.py duration: end -->"
#: The GP's mean first-execution e_p is to be at most this share of the mean baseline's.
TARGET = 0.5


@dataclass
class Section:
    """A section of ``docs/generalization.md`` and the tables it is made from.

    Attributes
    ----------
    text : str
        The section, written between its markers.
    tables : dict of str to DataFrame
        File name under OUT -> the table, written with ``index=False``.
    """

    text: str
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)


def with_section(body: str, begin: str, end: str, text: str, append: bool = False) -> str:
    """``body`` with ``text`` between the markers ``begin`` and ``end``.

    Parameters
    ----------
    body : str
        The document.
    begin, end : str
        The markers, kept.
    text : str
        The new section.
    append : bool
        Add the markers at the end when ``body`` has none (else a missing
        marker is a ValueError).

    Returns
    -------
    str
    """
    if append and begin not in body:
        body = body.rstrip("\n") + f"\n\n{begin}\n{end}\n"
    head, rest = body.split(begin)
    _, tail = rest.split(end)
    return f"{head}{begin}\n{text}\n{end}{tail}"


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


def collect(out: Path, named: list[tuple[str, list[str]]]) -> pd.DataFrame | None:
    """The ``summary.csv`` rows of the runs ``named`` that exist under OUT/runs/,
    each with its run's name in ``run``; None if there are none."""
    frames = [pd.read_csv(path).assign(run=name) for name, _ in named
              if (path := out / "runs" / name / "summary.csv").exists()]
    return pd.concat(frames, ignore_index=True) if frames else None



class _Names:
    """What :func:`cmpx.protocols.query_scale` reads of a setup: its query's names."""

    def __init__(self, names):
        self.query_names = tuple(names)


def payload_section(out: Path) -> Section | None:
    """The payload's leave-one-out, seeded expansion and order policies, from OUT/runs/.

    Parameters
    ----------
    out : Path
        The output directory (``OUT/runs/<run>/summary.csv``).

    Returns
    -------
    Section or None
        Tables ``summary.csv`` (every run's summary joined), ``payload_loo.csv``,
        ``seeded_expand.csv`` and ``orders.csv``; None when no payload run is there.
    """
    summary = collect(out, runs(out))
    if summary is None:
        return None
    # a loo run given a database holds only its loo rows; learn's are in run "learn"
    payload = table(summary[summary["run"].isin(["learn", "loo_gpr", "loo_lwr", "loo_mean"])])
    seeded = table(summary[summary["run"].isin(["expand_gpr", "expand_mean"])])
    orders = order_table(summary)
    text = "\n\n".join([
        "Leave-one-out over 13 holes x masses " + MASSES.replace(",", ", ")
        + " kg (`results/generalization/payload_loo.csv`):", markdown(payload),
        _payload_verdict(payload, out),
        f"Seeded expansion: a database learned at {SEED_MASSES.replace(',', ', ')} kg, "
        f"expanded at {NEW_MASS} kg (`results/generalization/seeded_expand.csv`):",
        markdown(seeded),
        "Order policies of `cmpx expand` (13 holes at 1.5 kg from an empty database, "
        "GP; `results/generalization/orders.csv`):", order_markdown(orders)])
    return Section(text, {"summary.csv": summary, "payload_loo.csv": payload,
                          "seeded_expand.csv": seeded, "orders.csv": orders})


def _payload_verdict(payload: pd.DataFrame, out: Path) -> str:
    """The GP against the mean baseline and the target, and the mass's scale in the query."""
    from cmpx.database import Database
    from cmpx.protocols import query_scale

    overall = payload[payload["tool_mass"] == "all"].set_index("run")["e_p_first_mean"]
    ratio = overall["loo_gpr"] / overall["loo_mean"]
    verdict = (f"The GP's mean first-execution e_p is {overall['loo_gpr']:.2f}, "
               f"{ratio:.2f} x the mean baseline's {overall['loo_mean']:.2f}: the target "
               f"(<= {TARGET:g} x) {'holds' if ratio <= TARGET else 'does NOT hold'}. "
               f"LWR: {overall['loo_lwr']:.2f}; zero TP (learn): {overall['learn']:.2f}.")
    db = Database.load(out / "runs" / "learn" / "database.npz")
    scale = query_scale(_Names(db.query_names), db)
    return verdict + (f" The tool mass was scaled by {scale[2]:.1f} kg per metre (the full "
                      f"database's; each instance's leave-one-out database gives its own), so "
                      f"the LWR bandwidth of 0.05 m is {0.05 * scale[2]:.2f} kg along the mass.")


def duration_section(out: Path) -> Section | None:
    """The duration's leave-one-out and seeded expansion, from OUT/runs/.

    Parameters
    ----------
    out : Path
        The output directory (``OUT/runs/dur_<run>/summary.csv``).

    Returns
    -------
    Section or None
        Tables ``duration_summary.csv``, ``duration_loo.csv`` and
        ``duration_expand.csv``; None when no duration run is there.
    """
    summary = collect(out, duration_runs(out))
    if summary is None:
        return None
    loo = table(summary[summary["run"].isin(["dur_learn", "dur_loo_gpr", "dur_loo_lwr",
                                             "dur_loo_mean"])], by="duration")
    seeded = table(summary[summary["run"].isin(["dur_expand_gpr", "dur_expand_mean"])],
                   by="duration")
    text = "\n\n".join([
        "Leave-one-out over 13 holes x durations " + DURATIONS.replace(",", ", ")
        + " s at 1.5 kg (`results/generalization/duration_loo.csv`; e_p as measured, each "
        "instance's e_c scaled by its steps):", markdown(loo, by="duration"),
        " ".join(_duration_verdict(loo, out)),
        f"Seeded expansion: a database learned at {SEED_DURATIONS.replace(',', ', ')} s, "
        f"expanded at {NEW_DURATION} s (`results/generalization/duration_expand.csv`):",
        markdown(seeded, by="duration")])
    return Section(text, {"duration_summary.csv": summary, "duration_loo.csv": loo,
                          "duration_expand.csv": seeded})


def _duration_verdict(loo: pd.DataFrame, out: Path) -> list[str]:
    """The GP against the mean baseline and the target, and the duration's scale."""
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
    return parts
