"""The README of ``results/rl/``.

Executions to e_c per method, the leave-one-out from RL-learned TPs, and the
speed (``experiments/rl_vs_ilc.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def readme(tab: pd.DataFrame, loo: pd.DataFrame, spd: pd.DataFrame, args, e_c: float,
           rate: pd.DataFrame | None = None, bench: pd.DataFrame | None = None,
           steps: int = 4001) -> str:
    """``results/rl/README.md``.

    Parameters
    ----------
    tab : DataFrame
        :func:`cmpx.analysis.rl_vs_ilc.table`.
    loo : DataFrame
        :func:`cmpx.analysis.rl_vs_ilc.loo_table` (empty: no section).
    spd : DataFrame
        :func:`cmpx.analysis.rl_vs_ilc.speed` (empty: no line).
    args : argparse.Namespace
        The script's ``holes``, ``seeds``, ``budget`` and ``population``.
    e_c : float
        The threshold.
    rate : DataFrame, optional
        :func:`cmpx.analysis.rl_vs_ilc.time_rollouts` (``rollout_speed.csv``).
    bench : DataFrame, optional
        A ``cmpx bench`` table (``bench.csv``).
    steps : int
        Steps of one execution.

    Returns
    -------
    str
    """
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
