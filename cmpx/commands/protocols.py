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
from cmpx.database import DatabaseError
from cmpx.learner import HoleResult, Setup
from cmpx.output.previous import Previous, no_run_to_resume
from cmpx.output.recorder import RunRecorder

# Moved to cmpx.seeding; the old names stay importable from here.
from cmpx.seeding import (  # noqa: F401
    check_robot,
    check_settings,
    load_database,
    run_query_names,
    warn,
)

log = logging.getLogger("cmpx")


def learn(conf: CmpxConf, out_dir: Path) -> None:
    _run("learn", conf, out_dir)


def loo(conf: CmpxConf, out_dir: Path) -> None:
    _run("loo", conf, out_dir)


def expand(conf: CmpxConf, out_dir: Path) -> None:
    _run("expand", conf, out_dir)


def _run(protocol: str, conf: CmpxConf, out_dir: Path) -> None:
    # loo takes the given database as its (a); expand grows a copy of it (the file
    # itself is never written: the run's database goes into the run directory).
    given = (load_database(conf) if protocol in ("loo", "expand") and conf.database.path
             else None)
    start = time.perf_counter()
    # The criterion of eq 19 for these gains as `cmpx stability` cached it: one line
    # on the console and in the run's log file, never an identification.
    stability.log_cached_check(conf, log)
    setup = Setup.from_conf(conf, query_names=run_query_names(conf, given))
    previous = _previous(out_dir, setup) if conf.resume else None

    def done(name: str) -> dict[int, HoleResult]:
        if previous is None:
            return {}
        return previous.results(name, conf.learner.n_kernels, setup.model.nu,
                                instance_of=setup.instance_of)

    # The database of the interrupted run holds exactly its finished holes' TPs.
    db = previous.database if previous is not None else None
    tables: dict[str, list[HoleResult]] = {}
    with RunRecorder(out_dir, conf, setup.holes, previous, hole_of=setup.hole_of,
                     tool_mass=setup.tool_mass, duration=setup.duration,
                     e_c=setup.e_c_of()) as recorder:
        if protocol == "learn":
            tables["learn"], _ = protocols.learn(setup, recorder, done("learn"), db)
        elif protocol == "loo":
            if given is None:
                tables["learn"], given = protocols.learn(setup, recorder, done("learn"), db)
            tables["loo"] = protocols.loo(setup, recorder, given, done("loo"))
        else:
            seed = db if db is not None else (
                protocols.seeded_database(setup, given, str(conf.database.path))
                if given is not None else None)
            tables["expand"], _ = protocols.expand(setup, recorder, done("expand"), seed)
    wall = time.perf_counter() - start
    for name, results in tables.items():
        print(format_table(name, results, conf, setup))
    share = recorder.logging_seconds / wall if wall > 0 else 0.0
    print(f"wall time {wall:.1f} s (MCAP logging {recorder.logging_seconds:.1f} s, "
          f"{100 * share:.0f}%); outputs in {out_dir}")
    failed = [r for rs in tables.values() for r in rs if r.failed]
    if failed:
        raise RuntimeError(f"{len(failed)} simulation(s) diverged (hole "
                           f"{', '.join(str(r.hole) for r in failed)}): {failed[0].reason}; "
                           "the others' results are in the run directory")


def _previous(out_dir: Path, setup: Setup) -> Previous:
    missing = no_run_to_resume(out_dir)
    if missing is not None:
        raise InputError(missing)
    try:
        return Previous.load(out_dir)
    except (DatabaseError, KeyError, ValueError) as exc:
        raise InputError(f"resume: cannot read the run in {out_dir}: {exc}") from None


def format_table(protocol: str, results: list[HoleResult], conf: CmpxConf,
                 setup: Setup | None = None) -> str:
    """Epochs per hole and their mean +- standard error, as the paper's Fig. 5 reports
    (with each instance's tool mass when the task has several)."""
    several = setup is not None and len(set(setup.tool_mass.tolist())) > 1
    timed = setup is not None and len(set(setup.duration.tolist())) > 1
    epochs = np.array([r.epochs for r in results], dtype=float)
    n = len(epochs)
    sem = epochs.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
    lines = [f"protocol {protocol} (seed {conf.seed}, e_c {conf.learner.e_c:g}): "
             f"{epochs.mean():.2f} +- {sem:.2f} epochs over {n} holes, "
             f"{sum(r.converged for r in results)}/{n} converged",
             "  hole       x       y" + ("  mass kg" if several else "")
             + ("  dur s" if timed else "")
             + "  epochs  converged  initial   e_p first -> last"]
    for r in results:
        h = r.hole if setup is None else int(setup.hole_of[r.hole])
        x, y = conf.task.holes[h]
        mass = f"  {setup.tool_mass[r.hole]:7.2f}" if several else ""
        mass += f"  {setup.duration[r.hole]:5.2f}" if timed else ""
        lines.append(f"  {h:4d}  {x:6.3f}  {y:6.3f}{mass}  "
                     f"{r.epochs:6d}  {'yes' if r.converged else 'NO':>9}  {r.initial:<7}  "
                     f"{r.e_p[0]:8.2f} -> {r.e_p[-1]:.2f}")
    return "\n".join(lines)
