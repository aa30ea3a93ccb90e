"""``cmpx rl``: the torque primitives optimised by rollouts alone (CMA-ES or PI^BB),
run by :func:`cmpx.rl.runs.run_rl` into the run directory, its table printed.

What it writes, when, and how ``resume=true`` continues it: :mod:`cmpx.rl.runs`.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cmpx.config import CmpxConf
from cmpx.rl.runs import no_run_to_resume  # noqa: F401  (the CLI's resume check)
from cmpx.rl.search import SearchResult

log = logging.getLogger("cmpx")


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Run ``cmpx rl`` into ``out_dir`` and print its table."""
    from cmpx import api

    start = time.perf_counter()
    done = api.run("rl", conf=conf, out_dir=out_dir)
    results, info = done.results["rl"], done.info
    print(format_table(results, conf, info["init"]))
    total = time.perf_counter() - start
    ran, wall = info["rollouts_run"], info["search_seconds"]
    print(f"{ran} rollouts in {wall:.1f} s wall ({ran / wall:.2f} rollouts/s; writing the "
          f"files after each generation {info['writing_seconds']:.2f} s of it); {total:.1f} s "
          f"in all; outputs in {out_dir}")
    log.info("rl: %d rollouts in %.1f s (writing %.2f s)", ran, wall, info["writing_seconds"])
    failed = sum(r.failed for r in results)
    if failed:
        log.warning("rl: %d rollout simulation(s) failed; they count as the worst of their "
                    "generation", failed)


def format_table(results: list[SearchResult], conf: CmpxConf, init_name: str) -> str:
    """Rollouts to e_c per hole, as ``cmpx learn`` prints its epochs."""
    rc = conf.rl
    met = [r.rollouts_to_e_c for r in results if r.converged]
    among = "them" if len(met) < len(results) else "all"
    median = f"median {np.median(met):g} rollouts to e_c among {among}" if met else "e_c never met"
    lines = [f"rl {rc.method} from {init_name} (seed {conf.seed}, e_c {conf.learner.e_c:g}, "
             f"budget {rc.budget}, population {rc.population}, sigma0 {rc.sigma0:g} Nm): "
             f"{len(met)}/{len(results)} met e_c, {median}",
             "  hole  rollouts  to e_c   e_p first    best e_p"]
    for r in results:
        to = "-" if r.rollouts_to_e_c is None else str(r.rollouts_to_e_c)
        lines.append(f"  {r.hole:4d}  {r.rollouts:8d}  {to:>6}  {r.e_p[0]:10.2f}  "
                     f"{r.best_e_p:10.2f}")
    return "\n".join(lines)
