"""Iterative learning against reinforcement learning on the same torque primitive.

    python experiments/rl_vs_ilc.py --out results/rl [--holes 0,6,12] [--seeds 0,1,2]
                                    [--budget 800] [--population 16] [--from-csv]

Section V of the paper claims that explorative methods need "one or two
orders of magnitude" more executions than its iterative learning, and that
what they learn "might not resemble the other motions in the database".
This script measures both on the selected holes, for every seed:

1. ILC (a): ``cmpx learn`` on all 13 holes (its database is the ILC database);
   ILC (b): ``cmpx loo`` on the selected holes from that database.
2. ``cmpx rl`` with CMA-ES and PI^BB, from zero and from that database
   (``rl.init=database``: the GPR estimate of the other holes' TPs, as loo).
3. The second claim: ``cmpx loo`` on the selected holes from a database of
   their RL-learned TPs (from zero), against one of their ILC TPs (the same
   holes' entries of step 1's database).

Run directories go to OUT/runs/ (a run whose summary.csv exists is not run
again); then OUT/table.csv (executions to e_c per method, the ratio to ILC),
OUT/loo.csv and OUT/loo.png (the second claim), OUT/curves.csv and
OUT/curves.png (e_p against the number of executions), OUT/speed.csv and
OUT/README.md. ``--from-csv`` only redraws from the run directories;
``--speed`` times the rollouts alone (OUT/rollout_speed.csv) and
``--bench-csv`` copies a ``cmpx bench`` table next to them (OUT/bench.csv).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

METHODS = {"cmaes": "CMA-ES", "pibb": "PI^BB"}
INITS = {"zero": "from zero", "database": "from the database"}


def cmpx(args: list[str]) -> float:
    """Run ``cmpx <args>``, its output passed through; its wall time [s]."""
    start = time.perf_counter()
    print("+ cmpx " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True)
    return time.perf_counter() - start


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


def ilc_subset(learn_db: Path, holes_xy: np.ndarray, out: Path) -> None:
    """The entries of the ILC database at the selected holes, as a database file."""
    from cmpx.database import Database

    db = Database.load(learn_db)
    keep = [j for j in range(len(db))
            if any(np.allclose(db.queries[j], xy) for xy in holes_xy)]
    db.subset(keep).save(out)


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


def draw(curve: pd.DataFrame, loo: pd.DataFrame, e_c: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, init in zip(axes, ("zero", "database"), strict=True):
        for label, g in curve.groupby("condition", sort=False):
            if (init == "zero") != ("zero" in label):
                continue
            line, = ax.plot(g["executions"], g["median_e_p"], label=label)
            ax.fill_between(g["executions"], g["min_e_p"], g["max_e_p"], alpha=0.15,
                            color=line.get_color())
        ax.axhline(e_c, color="k", ls="--", lw=0.8, label=f"e_c = {e_c:g}")
        ax.set_xscale("log")
        ax.set_xlabel("executions (ILC epochs, RL rollouts)")
        ax.set_title(INITS[init])
        ax.legend(fontsize=8)
    axes[0].set_ylabel("e_p (eq 21): ILC per epoch, RL best so far\n(median, range over instances)")
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    plt.close(fig)
    if loo.empty:
        return
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    labels = list(dict.fromkeys(loo["database"]))
    for ax, col, name in ((axes[0], "e_p_first", "loo: e_p of the first execution"),
                          (axes[1], "epochs", "loo: epochs to e_c"),
                          (axes[2], "tp_rms_difference_to_ilc_nm",
                           "the database's TP vs the ILC TP, rms [Nm]")):
        data = [loo[loo["database"] == lab][col].to_numpy() for lab in labels]
        for k, v in enumerate(data):
            ax.scatter(np.full(len(v), k) + np.linspace(-0.15, 0.15, len(v)), v, s=18)
            ax.hlines(np.median(v), k - 0.3, k + 0.3, color="k")
        ax.set_xticks(range(len(labels)), labels)
        ax.set_title(name, fontsize=10)
        if col == "e_p_first":
            ax.axhline(e_c, color="k", ls="--", lw=0.8)
    fig.tight_layout()
    fig.savefig(out / "loo.png", dpi=120)
    plt.close(fig)


def readme(tab: pd.DataFrame, loo: pd.DataFrame, spd: pd.DataFrame, args, e_c: float,
           rate: pd.DataFrame | None = None, bench: pd.DataFrame | None = None,
           steps: int = 4001) -> str:
    def fmt(v):
        return "never" if not np.isfinite(v) else f"{v:g}"

    lines = ["# results/rl: iterative learning against reinforcement learning", "",
             "Written by `python experiments/rl_vs_ilc.py --out results/rl "
             f"--holes {','.join(map(str, args.holes))} --seeds {','.join(map(str, args.seeds))} "
             f"--budget {args.budget} --population {args.population}`; "
             "the explanation is in docs/rl.md.", "",
             f"Holes {args.holes} x seeds {args.seeds}; e_c = {e_c:g}; RL budget "
             f"{args.budget} rollouts per instance, population {args.population}; "
             "one execution = one ILC epoch or one RL rollout. A median over instances "
             "counts an instance that never met e_c as larger than any number.", "",
             "| condition | met e_c | median executions to e_c | range | ratio to ILC | "
             "orders of magnitude | budget | median best e_p |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in tab.iterrows():
        censored = not np.isfinite(r["median_executions_to_e_c"])
        ilc = r["ilc_median_executions"]
        bound = r["censored_at"]
        median = f"> {bound:g}" if censored else fmt(r["median_executions_to_e_c"])
        ratio = f"> {bound / ilc:.3g}" if censored else f"{r['ratio_to_ilc']:.3g}"
        orders = (f"> {math.log10(bound / ilc):.2f}" if censored
                  else f"{r['orders_of_magnitude']:.2f}")
        spread = "–" if r["met_e_c"] == 0 else f"{fmt(r['min'])}–{fmt(r['max'])}"
        best = "" if np.isnan(r["median_best_e_p"]) else f"{r['median_best_e_p']:.2f}"
        lines.append(f"| {r['condition']} | {r['met_e_c']}/{r['instances']} | {median} | "
                     f"{spread} | {ratio} | {orders} | {r['budget']} | {best} |")
    if not loo.empty:
        lines += ["", "Leave-one-out (GPR) on these holes from a database of their TPs "
                  "(`loo.csv`): medians over holes x seeds.", "",
                  "| database | e_p of the first execution | epochs | converged | "
                  "TP rms difference to the ILC TP [Nm] |", "| --- | --- | --- | --- | --- |"]
        for lab, g in loo.groupby("database", sort=False):
            lines.append(f"| {lab} | {g['e_p_first'].median():.2f} | {g['epochs'].median():g} | "
                         f"{int(g['converged'].sum())}/{len(g)} | "
                         f"{g['tp_rms_difference_to_ilc_nm'].median():.2f} |")
    if not spd.empty:
        lines += ["", f"Speed: {spd['rollouts'].sum()} rollouts in {spd['wall_s'].sum():.0f} s "
                  f"of wall time, {spd['rollouts'].sum() / spd['wall_s'].sum():.2f} rollouts per "
                  "wall second on one MuJoCo thread over the whole experiment (`speed.csv`), on "
                  "a machine shared with other jobs."]
    if rate is not None and not rate.empty:
        for _, r in rate.iterrows():
            lines.append(f"Timed alone (`rollout_speed.csv`, fastest of 3): {r['nsim']} rollouts "
                         f"in one batch, {r['rollouts_per_s']:.2f} rollouts/s = "
                         f"{r['sim_steps_per_s']:.0f} sim-steps/s.")
    if bench is not None and not bench.empty:
        for _, r in bench[bench["case"] == "loop"].iterrows():
            lines.append(f"`cmpx bench` (`bench.csv`, nthread={r['nthread']}): the learning "
                         f"loop at nsim={r['nsim']}, {r['sim_steps_per_s']:.0f} sim-steps/s = "
                         f"{r['sim_steps_per_s'] / steps:.2f} executions of {steps} steps per s.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/rl"))
    parser.add_argument("--holes", type=lambda s: [int(x) for x in s.split(",")],
                        default=[0, 6, 12])
    parser.add_argument("--seeds", type=lambda s: [int(x) for x in s.split(",")],
                        default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=800)
    parser.add_argument("--population", type=int, default=16)
    parser.add_argument("--from-csv", action="store_true",
                        help="only the tables and figures, from the run directories")
    parser.add_argument("--speed", action="store_true",
                        help="time run_rollouts alone (batches of 13 and 48), rollout_speed.csv")
    parser.add_argument("--bench-csv", type=Path,
                        help="a bench.csv of `cmpx bench`, copied to OUT/bench.csv and cited")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args(argv)
    from cmpx.config import default_conf

    conf = default_conf(args.overrides)
    e_c = conf.learner.e_c
    holes_xy = np.asarray(conf.task.holes)[args.holes]
    runs = args.out / "runs"
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.from_csv:
        for name, run_dir, cmd in plan(runs, args.holes, args.seeds, args.budget,
                                       args.population, args.overrides):
            if name == "loo_ilc":
                ilc_subset(run_dir.parent / "ilc_a" / "database.npz", holes_xy,
                           run_dir.parent / "ilc_subset.npz")
            n = len(conf.task.holes) if name == "ilc_a" else len(args.holes)
            state = run_state(run_dir, n)
            if state == "finished":
                continue
            cmpx([*cmd, f"hydra.run.dir={run_dir}", *(["resume=true"] if state == "partial"
                                                       else [])])
    per = executions_to_e_c(runs, args.seeds, args.holes, args.budget)
    tab = table(per, args.budget, conf.learner.max_epochs)
    per.to_csv(args.out / "instances.csv", index=False)
    tab.to_csv(args.out / "table.csv", index=False)
    curve = curves(runs, args.seeds, args.holes, args.budget)
    curve.to_csv(args.out / "curves.csv", index=False)
    loo = loo_table(runs, args.seeds, args.holes)
    loo.to_csv(args.out / "loo.csv", index=False)
    spd = speed(runs, args.seeds)
    spd.to_csv(args.out / "speed.csv", index=False)
    if args.speed:
        time_rollouts([13, 48], 3, args.holes, args.overrides).to_csv(
            args.out / "rollout_speed.csv", index=False)
    if args.bench_csv is not None:
        pd.read_csv(args.bench_csv).to_csv(args.out / "bench.csv", index=False)
    rate = (pd.read_csv(args.out / "rollout_speed.csv")
            if (args.out / "rollout_speed.csv").exists() else None)
    bench = pd.read_csv(args.out / "bench.csv") if (args.out / "bench.csv").exists() else None
    draw(curve, loo, e_c, args.out)
    steps = round((conf.task.t_approach + conf.task.t_insert + conf.task.t_hold)
                  / conf.robot.timestep) + 1
    text = readme(tab, loo, spd, args, e_c, rate, bench, steps)
    (args.out / "README.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
