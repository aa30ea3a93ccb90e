"""ILC against reinforcement learning: the runs of ``experiments/rl_vs_ilc.py``, their tables.

Section V of the paper claims that explorative methods need "one or two
orders of magnitude" more executions than its iterative learning, and that
what they learn "might not resemble the other motions in the database". The
runs (:func:`plan`): ILC (a) ``cmpx learn`` on all 13 holes and ILC (b)
``cmpx loo`` on the selected holes from its database; ``cmpx rl`` with CMA-ES
and PI^BB from zero and from that database; ``cmpx loo`` from a database of
the RL-learned TPs against one of the same holes' ILC TPs. One execution is
one ILC epoch or one RL rollout.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

METHODS = {"cmaes": "CMA-ES", "pibb": "PI^BB"}
INITS = {"zero": "from zero", "database": "from the database"}


def plan(runs: Path, holes: list[int], seeds: list[int], budget: int, population: int,
         extra: list[str]) -> list[tuple[str, Path, list[str]]]:
    """Every run, cheap ones first: (name, run directory, cmpx arguments)."""
    only = "task.only=[" + ",".join(map(str, holes)) + "]"
    steps = []
    for s in seeds:
        base = ["nthread=1", f"seed={s}", "log.mcap=false", *extra]
        learn = runs / f"seed{s}" / "ilc_a"
        db = learn / "database.npz"
        steps.append(("ilc_a", learn, ["learn", *base]))
        steps.append(("ilc_b", runs / f"seed{s}" / "ilc_b",
                      ["loo", *base, only, f"database.path={db}"]))
        for m in METHODS:
            steps.append((f"{m}_database", runs / f"seed{s}" / f"{m}_database",
                          ["rl", *base, only, f"rl.method={m}", "rl.init=database",
                           f"database.path={db}", f"rl.budget={budget}",
                           f"rl.population={population}"]))
    for s in seeds:  # a seed's expensive runs, then the leave-one-out runs they allow
        base = ["nthread=1", f"seed={s}", "log.mcap=false", *extra]
        for m in METHODS:
            steps.append((f"{m}_zero", runs / f"seed{s}" / f"{m}_zero",
                          ["rl", *base, only, f"rl.method={m}", "rl.init=zero",
                           f"rl.budget={budget}", f"rl.population={population}"]))
        sub = runs / f"seed{s}" / "ilc_subset.npz"
        steps.append(("loo_ilc", runs / f"seed{s}" / "loo_ilc",
                      ["loo", *base, only, f"database.path={sub}"]))
        for m in METHODS:
            steps.append((f"loo_{m}", runs / f"seed{s}" / f"loo_{m}",
                          ["loo", *base, only,
                           f"database.path={runs / f'seed{s}' / f'{m}_zero' / 'database.npz'}"]))
    return steps


def run_state(run_dir: Path, n: int) -> str:
    """``"finished"``, ``"partial"`` (an interrupted run, to resume) or ``"none"``.

    Both kinds of run write ``summary.csv`` as they go: a protocol run a row per
    finished hole, ``cmpx rl`` a row per hole from its first generation on,
    with ``finished`` False until that hole's search ends.
    """
    summary = run_dir / "summary.csv"
    if not summary.exists():
        return "none"
    rows = pd.read_csv(summary)
    done = len(rows) == n and ("finished" not in rows or bool(rows["finished"].all()))
    return "finished" if done else "partial"



def ilc_subset(learn_db: Path, holes_xy: np.ndarray):
    """The entries of the ILC database at the selected holes.

    Parameters
    ----------
    learn_db : Path
        ILC (a)'s ``database.npz``.
    holes_xy : ndarray, shape (H, 2)
        The selected holes [m].

    Returns
    -------
    Database
    """
    from cmpx.database import Database

    db = Database.load(learn_db)
    keep = [j for j in range(len(db))
            if any(np.allclose(db.queries[j], xy) for xy in holes_xy)]
    return db.subset(keep)


def executions_to_e_c(runs: Path, seeds: list[int], holes: list[int], budget: int
                      ) -> pd.DataFrame:
    """One row per (condition, seed, hole): executions to e_c (NaN if never met)."""
    rows = []
    for s in seeds:
        d = runs / f"seed{s}"
        for name, label in (("ilc_a", "ILC (a) from zero"), ("ilc_b", "ILC (b) from the database")):
            summary = pd.read_csv(d / name / "summary.csv")
            summary = summary[summary["protocol"] == ("learn" if name == "ilc_a" else "loo")]
            for _, r in summary[summary["hole"].isin(holes)].iterrows():
                rows.append({"condition": label, "method": "ilc", "init": name[-1], "seed": s,
                             "hole": r["hole"], "executions": r["epochs"] if r["converged"]
                             else math.nan, "run": int(r["epochs"]), "best_e_p": math.nan})
        for m, mname in METHODS.items():
            for init, ilabel in INITS.items():
                path = d / f"{m}_{init}" / "summary.csv"
                if not path.exists():
                    continue
                for _, r in pd.read_csv(path).iterrows():
                    rows.append({"condition": f"{mname} {ilabel}", "method": m, "init": init,
                                 "seed": s, "hole": r["hole"],
                                 "executions": r["rollouts_to_e_c"], "run": int(r["rollouts"]),
                                 "best_e_p": r["best_e_p"]})
    return pd.DataFrame(rows)


def _median_censored(values: pd.Series) -> float:
    """The median with a never-met e_c (NaN) counted as larger than any number."""
    v = np.sort(np.where(values.isna(), np.inf, values.to_numpy(dtype=float)))
    n = len(v)
    return float(v[n // 2]) if n % 2 else float((v[n // 2 - 1] + v[n // 2]) / 2)


def table(per: pd.DataFrame, budget: int, max_epochs: int) -> pd.DataFrame:
    """Median executions to e_c per condition and its ratio to ILC from the same start."""
    out = []
    ilc = {"zero": _median_censored(per[per["condition"] == "ILC (a) from zero"]["executions"]),
           "database": _median_censored(
               per[per["condition"] == "ILC (b) from the database"]["executions"])}
    for cond, g in per.groupby("condition", sort=False):
        init = "zero" if "zero" in cond else "database"
        med = _median_censored(g["executions"])
        ratio = med / ilc[init]
        out.append({"condition": cond, "instances": len(g),
                    "met_e_c": int(g["executions"].notna().sum()),
                    "median_executions_to_e_c": med,
                    "min": g["executions"].min(), "max": g["executions"].max(),
                    "ilc_median_executions": ilc[init], "ratio_to_ilc": ratio,
                    "orders_of_magnitude": math.log10(ratio) if ratio > 0 else math.nan,
                    "budget": budget if g["method"].iloc[0] != "ilc" else max_epochs,
                    # an instance that never met e_c ran this many executions at least
                    "censored_at": g.loc[g["executions"].isna(), "run"].min(),
                    "median_best_e_p": g["best_e_p"].median()})
    return pd.DataFrame(out)


def curves(runs: Path, seeds: list[int], holes: list[int], budget: int) -> pd.DataFrame:
    """Median over instances of the best e_p so far after n executions, n = 1..budget.

    A run that stopped at e_c (or, for ILC, at convergence) is held at its
    last value; the ILC curves are each epoch's e_p (an epoch is one execution).
    """
    n = np.arange(1, budget + 1)
    rows = []
    groups: dict[str, list[np.ndarray]] = {}
    for s in seeds:
        d = runs / f"seed{s}"
        for name, label in (("ilc_a", "ILC (a) from zero"), ("ilc_b", "ILC (b) from the database")):
            e = pd.read_csv(d / name / "epochs.csv")
            e = e[(e["protocol"] == ("learn" if name == "ilc_a" else "loo"))
                  & e["hole"].isin(holes)]
            for _, g in e.groupby("hole"):
                groups.setdefault(label, []).append(_held(g.sort_values("epoch")["e_p"], n))
        for m, mname in METHODS.items():
            for init, ilabel in INITS.items():
                path = d / f"{m}_{init}" / "rollouts.csv"
                if not path.exists():
                    continue
                r = pd.read_csv(path)
                for _, g in r.groupby("hole"):
                    groups.setdefault(f"{mname} {ilabel}", []).append(
                        _held(g.sort_values("rollout")["best_so_far"], n))
    for label, cs in groups.items():
        stack = np.vstack(cs)
        for k, v in enumerate(np.median(stack, axis=0)):
            rows.append({"condition": label, "executions": int(n[k]), "median_e_p": v,
                         "min_e_p": stack[:, k].min(), "max_e_p": stack[:, k].max()})
    return pd.DataFrame(rows)


def _held(values: pd.Series, n: np.ndarray) -> np.ndarray:
    v = values.to_numpy(dtype=float)[: len(n)]
    return np.concatenate([v, np.full(len(n) - len(v), v[-1])])


def loo_table(runs: Path, seeds: list[int], holes: list[int]) -> pd.DataFrame:
    """The second claim: leave-one-out from the ILC TPs and from the RL TPs."""
    from cmpx.database import Database

    rows = []
    for s in seeds:
        d = runs / f"seed{s}"
        ilc = Database.load(d / "ilc_subset.npz")
        for name, label, db_path in (("loo_ilc", "ILC TPs", d / "ilc_subset.npz"),
                                     *((f"loo_{m}", f"{mname} TPs",
                                        d / f"{m}_zero" / "database.npz")
                                       for m, mname in METHODS.items())):
            if not (d / name / "summary.csv").exists():
                continue
            db = Database.load(db_path)
            summary = pd.read_csv(d / name / "summary.csv")
            for _, r in summary[summary["protocol"] == "loo"].iterrows():
                k = [j for j in range(len(db)) if db.entry_meta[j]["hole"] == r["hole"]][0]
                i = [j for j in range(len(ilc)) if ilc.entry_meta[j]["hole"] == r["hole"]][0]
                rows.append({"database": label, "seed": s, "hole": r["hole"],
                             "e_p_first": r["e_p_first"], "epochs": r["epochs"],
                             "converged": r["converged"],
                             "tp_rms_difference_to_ilc_nm": float(np.sqrt(np.mean(
                                 (db.w_tau[k] - ilc.w_tau[i]) ** 2)))})
    return pd.DataFrame(rows)


def speed(runs: Path, seeds: list[int]) -> pd.DataFrame:
    """Rollouts per wall second of each RL run (from its log line)."""
    rows = []
    for s in seeds:
        for m in METHODS:
            for init in INITS:
                logf = runs / f"seed{s}" / f"{m}_{init}" / "rl.log"
                if not logf.exists():
                    continue
                for line in logf.read_text().splitlines():
                    if "rl: " in line and " rollouts in " in line:
                        words = line.split("rl: ")[1].split()
                        count, wall = int(words[0]), float(words[3])
                        rows.append({"run": f"seed{s}/{m}_{init}", "rollouts": count,
                                     "wall_s": wall, "rollouts_per_s": count / wall})
    return pd.DataFrame(rows)


def time_rollouts(sizes: list[int], repeats: int, holes: list[int], overrides: list[str]
                  ) -> pd.DataFrame:
    """Rollouts per wall second of :func:`cmpx.rl.run_rollouts` (zero TPs, one MuJoCo
    thread) per batch size, the fastest of ``repeats``, as ``cmpx bench`` times its loop."""
    from cmpx.config import default_conf
    from cmpx.learner import Setup
    from cmpx.rl import run_rollouts

    setup = Setup.from_conf(default_conf(["nthread=1", *overrides], command="rl"))
    steps = setup.reference.n_steps
    rows = []
    for size in sizes:
        which = list(np.resize(holes, size))
        weights = np.zeros((size, setup.conf.learner.n_kernels, setup.model.nu))
        best = math.inf
        for _ in range(repeats):
            start = time.perf_counter()
            run_rollouts(setup, which, weights, list(range(1, size + 1)))
            best = min(best, time.perf_counter() - start)
        rows.append({"case": "rollouts", "nsim": size, "nthread": 1,
                     "rollouts_per_s": size / best, "sim_steps_per_s": size * steps / best})
    return pd.DataFrame(rows)
