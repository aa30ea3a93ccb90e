"""``cmpx rl``: the torque primitives optimised by rollouts alone (CMA-ES or PI^BB).

Every selected hole's TP weights (N x M, eq 12) are searched black-box
(:mod:`cmpx.rl.search`) on the learner's task, controller and cost e_p
(eq 21), from zero or, with ``rl.init=database``, from the generalizer's
estimate (eq 23) of the *other* holes' TPs in ``database.path`` (as
``cmpx loo`` starts). Writes into the run directory:

rollouts.csv  method, init, seed, hole, generation, rollout, e_p, best_so_far,
              appended generation by generation (generation 0: the initial TP)
summary.csv   method, init, seed, hole, x, y, rollouts_to_e_c, best_e_p,
              converged, rollouts, failed; ``rollouts_to_e_c`` empty where
              e_c was never met
database.npz  the best TP of every hole (eq 22), readable by
              ``cmpx loo database.path=...``; each entry's metadata says
              whether it met e_c
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import numpy as np

from cmpx import protocols
from cmpx.commands.protocols import load_database, run_query_names
from cmpx.config import CmpxConf
from cmpx.database import Database
from cmpx.learner import Setup
from cmpx.output.atomic import fsync_dir
from cmpx.output.tables import AppendCsv, write_csv_atomic
from cmpx.rl.search import Generation, SearchResult, search

log = logging.getLogger("cmpx")

#: What a run writes; an earlier run's are set aside into previous-<n>/ first.
RUN_FILES = ("rollouts.csv", "summary.csv", "database.npz")

ROLLOUT_COLUMNS = ("method", "init", "seed", "hole", "generation", "rollout", "e_p",
                   "best_so_far")
SUMMARY_COLUMNS = ("method", "init", "seed", "hole", "x", "y", "rollouts_to_e_c", "best_e_p",
                   "converged", "rollouts", "failed")


def initial_tps(setup: Setup, holes: list[int], db: Database | None) -> tuple[np.ndarray, str]:
    """The initial TPs (n, N, M) [Nm] of ``rl.init`` and their name for the tables.

    ``zero`` (``db`` None): zeros. ``database``: for each instance the estimate
    (eq 23) of ``database.generalizer`` from the entries of ``db`` not at its
    own query, as protocol (b) computes it
    (:func:`cmpx.protocols.leave_one_out_initial`).
    """
    if db is None:
        return protocols.zeros(setup, len(holes)), "zero"
    return protocols.leave_one_out_initial(setup, db, holes), setup.conf.database.generalizer


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Run ``cmpx rl``: search, write the three files, print the table."""
    start = time.perf_counter()
    out_dir = Path(out_dir)
    # The given database decides the query (x, y, and tool_mass when it has several).
    given = load_database(conf) if conf.rl.init == "database" else None
    setup = Setup.from_conf(conf, query_names=run_query_names(conf, given))
    holes = protocols.selected_holes(setup)
    initial, init_name = initial_tps(setup, holes, given)
    rc = conf.rl
    base = {"method": rc.method, "init": init_name, "seed": conf.seed}
    _set_aside_earlier_run(out_dir)
    table = AppendCsv(out_dir / "rollouts.csv", ROLLOUT_COLUMNS)
    counted = [0]

    def on_generation(reports: list[Generation]) -> None:
        rows = [{**base, "hole": g.hole, "generation": g.generation, "rollout": int(r),
                 "e_p": float(e), "best_so_far": float(b)}
                for g in reports for r, e, b in zip(g.rollouts, g.e_p, g.best_so_far,
                                                    strict=True)]
        table.write(rows)
        counted[0] += len(rows)

    searching = time.perf_counter()
    try:
        results = search(setup, holes, initial, on_generation)
    finally:
        table.close()
    # the search alone (rollouts, optimisers, rows): the rate `cmpx bench` compares with
    wall = time.perf_counter() - searching
    write_csv_atomic(out_dir / "summary.csv", [_summary_row(setup, base, r) for r in results],
                     SUMMARY_COLUMNS)
    db = protocols.new_database(setup)
    for r in results:
        db.add(setup.queries[r.hole], r.best_weights, setup.dmp_weights[r.hole],
               hole=int(setup.hole_of[r.hole]), tool_mass=float(setup.tool_mass[r.hole]),
               rollouts=r.rollouts, rollouts_to_e_c=r.rollouts_to_e_c, best_e_p=r.best_e_p,
               converged=r.converged, protocol=f"rl-{rc.method}")
    db.save(out_dir / "database.npz")
    print(format_table(results, conf, init_name))
    total = time.perf_counter() - start
    print(f"{counted[0]} rollouts in {wall:.1f} s wall ({counted[0] / wall:.2f} rollouts/s); "
          f"{total:.1f} s in all; outputs in {out_dir}")
    log.info("rl: %d rollouts in %.1f s", counted[0], wall)
    failed = sum(r.failed for r in results)
    if failed:
        log.warning("rl: %d rollout simulation(s) failed; they count as the worst of their "
                    "generation", failed)


def _set_aside_earlier_run(out_dir: Path) -> None:
    """Move an earlier run's files into ``previous-<n>/``, so that the new
    rollouts.csv does not append to the old one and nothing is lost."""
    earlier = [out_dir / name for name in RUN_FILES if (out_dir / name).exists()]
    if not earlier:
        return
    aside = out_dir / f"previous-{1 + sum(1 for _ in out_dir.glob('previous-*'))}"
    aside.mkdir()
    for f in earlier:
        os.replace(f, aside / f.name)
    fsync_dir(aside)
    fsync_dir(out_dir)
    log.info("rl: an earlier run's files in %s moved to %s", out_dir, aside)


def _summary_row(setup: Setup, base: dict, r: SearchResult) -> dict:
    x, y = setup.holes[r.hole]
    return {**base, "hole": r.hole, "x": float(x), "y": float(y),
            "rollouts_to_e_c": "" if r.rollouts_to_e_c is None else r.rollouts_to_e_c,
            "best_e_p": r.best_e_p, "converged": r.converged, "rollouts": r.rollouts,
            "failed": r.failed}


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
