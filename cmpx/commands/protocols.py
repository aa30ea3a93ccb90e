"""``cmpx learn``, ``cmpx loo``, ``cmpx expand``: run a protocol, write its files,
print its table."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cmpx import protocols, stability
from cmpx.commands import InputError
from cmpx.config import CmpxConf
from cmpx.database import Database, DatabaseError
from cmpx.learner import HoleResult, Setup
from cmpx.output.previous import Previous
from cmpx.output.recorder import RunRecorder

log = logging.getLogger("cmpx")


def load_database(conf: CmpxConf, n_dofs: int = 7) -> Database:
    """The database at ``database.path``, checked against this run's TP shape."""
    try:
        return Database.load(conf.database.path, n_kernels=conf.learner.n_kernels,
                             n_dofs=n_dofs, query_dim=2)
    except DatabaseError as exc:
        raise InputError(f"database.path: {exc}") from None


def learn(conf: CmpxConf, out_dir: Path) -> None:
    _run("learn", conf, out_dir)


def loo(conf: CmpxConf, out_dir: Path) -> None:
    _run("loo", conf, out_dir)


def expand(conf: CmpxConf, out_dir: Path) -> None:
    _run("expand", conf, out_dir)


def _run(protocol: str, conf: CmpxConf, out_dir: Path) -> None:
    given = load_database(conf) if protocol == "loo" and conf.database.path else None
    start = time.perf_counter()
    # The criterion of eq 19 for these gains as `cmpx stability` cached it: one line
    # on the console and in the run's log file, never an identification.
    stability.log_cached_check(conf, log)
    setup = Setup.from_conf(conf)
    previous = _previous(out_dir, setup) if conf.resume else None

    def done(name: str) -> dict[int, HoleResult]:
        if previous is None:
            return {}
        return previous.results(name, conf.learner.n_kernels, setup.model.nu)

    # The database of the interrupted run holds exactly its finished holes' TPs.
    db = previous.database if previous is not None else None
    tables: dict[str, list[HoleResult]] = {}
    with RunRecorder(out_dir, conf, setup.holes, previous) as recorder:
        if protocol == "learn":
            tables["learn"], _ = protocols.learn(setup, recorder, done("learn"), db)
        elif protocol == "loo":
            if given is None:
                tables["learn"], given = protocols.learn(setup, recorder, done("learn"), db)
            tables["loo"] = protocols.loo(setup, recorder, given, done("loo"))
        else:
            tables["expand"], _ = protocols.expand(setup, recorder, done("expand"), db)
    wall = time.perf_counter() - start
    for name, results in tables.items():
        print(format_table(name, results, conf))
    share = recorder.logging_seconds / wall if wall > 0 else 0.0
    print(f"wall time {wall:.1f} s (MCAP logging {recorder.logging_seconds:.1f} s, "
          f"{100 * share:.0f}%); outputs in {out_dir}")
    failed = [r for rs in tables.values() for r in rs if r.failed]
    if failed:
        raise RuntimeError(f"{len(failed)} simulation(s) diverged (hole "
                           f"{', '.join(str(r.hole) for r in failed)}): {failed[0].reason}; "
                           "the others' results are in the run directory")


def _previous(out_dir: Path, setup: Setup) -> Previous:
    if not (out_dir / "epochs.csv").exists() and not (out_dir / "summary.csv").exists():
        raise InputError(f"resume: no interrupted run in {out_dir} (no epochs.csv or "
                         "summary.csv); give its directory with hydra.run.dir=...")
    try:
        return Previous.load(out_dir)
    except (DatabaseError, KeyError, ValueError) as exc:
        raise InputError(f"resume: cannot read the run in {out_dir}: {exc}") from None


def format_table(protocol: str, results: list[HoleResult], conf: CmpxConf) -> str:
    """Epochs per hole and their mean +- standard error, as the paper's Fig. 5 reports."""
    epochs = np.array([r.epochs for r in results], dtype=float)
    n = len(epochs)
    sem = epochs.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
    lines = [f"protocol {protocol} (seed {conf.seed}, e_c {conf.learner.e_c:g}): "
             f"{epochs.mean():.2f} +- {sem:.2f} epochs over {n} holes, "
             f"{sum(r.converged for r in results)}/{n} converged",
             "  hole       x       y  epochs  converged  initial   e_p first -> last"]
    holes = conf.task.holes
    for r in results:
        lines.append(f"  {r.hole:4d}  {holes[r.hole][0]:6.3f}  {holes[r.hole][1]:6.3f}  "
                     f"{r.epochs:6d}  {'yes' if r.converged else 'NO':>9}  {r.initial:<7}  "
                     f"{r.e_p[0]:8.2f} -> {r.e_p[-1]:.2f}")
    return "\n".join(lines)
