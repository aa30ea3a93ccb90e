"""A ``cmpx rl`` run: every selected hole's TP searched by rollouts alone, its
tables kept in memory or brought up to date in a run directory after every
generation, and an interrupted run's rollouts read back to resume it.

Every selected hole's TP weights (N x M, eq 12) are searched black-box
(:mod:`cmpx.rl.search`) on the learner's task, controller and cost e_p
(eq 21), from zero or, with ``rl.init=database``, from the generalizer's
estimate (eq 23) of the *other* holes' TPs in the given database (as
``cmpx loo`` starts). A run directory gets, after every generation (the three
together, a signal held back while they are written, so that they always
agree on which generations finished):

rollouts.csv  method, init, seed, hole, generation, rollout, e_p, best_so_far,
              appended generation by generation (generation 0: the initial TP)
summary.csv   method, init, seed, hole, x, y, rollouts_to_e_c, best_e_p,
              converged, rollouts, failed, finished; ``rollouts_to_e_c`` empty
              where e_c was never met, ``finished`` False for a hole whose
              search would have gone on
database.npz  the best TP so far of every hole (eq 22), readable by
              ``cmpx loo database.path=...``; each entry's metadata says
              whether it met e_c and whether its search finished

``resume=true`` continues an interrupted run from its rollouts.csv alone: the
recorded generations are replayed (each optimiser asked again and told the
recorded e_p, :func:`cmpx.rl.search.search`), which reproduces the
uninterrupted run bit for bit.
"""

from __future__ import annotations

import csv
import io
import logging
import time
from pathlib import Path

import numpy as np

from cmpx import protocols
from cmpx.config import CmpxConf
from cmpx.database import Database
from cmpx.errors import InputError
from cmpx.learner import Setup
from cmpx.output import previous
from cmpx.output.atomic import atomic_write
from cmpx.output.rows import frame
from cmpx.output.signals import deferred_interrupts
from cmpx.output.tables import AppendCsv, write_csv_atomic
from cmpx.result import Run
from cmpx.rl.search import Generation, ReplayError, SearchResult, search
from cmpx.seeding import run_query_names

log = logging.getLogger("cmpx")

#: What a run writes; an earlier run's are set aside into previous-<n>/ first.
RUN_FILES = ("rollouts.csv", "summary.csv", "database.npz")

ROLLOUT_COLUMNS = ("method", "init", "seed", "hole", "generation", "rollout", "e_p",
                   "best_so_far")
# ``finished`` last: readers of the columns before it are unaffected
SUMMARY_COLUMNS = ("method", "init", "seed", "hole", "x", "y", "rollouts_to_e_c", "best_e_p",
                   "converged", "rollouts", "failed", "finished")


def summary_columns(position_names) -> tuple[str, ...]:
    """``summary.csv``'s columns for a task whose instances' positions are named
    ``position_names`` (the peg-in-hole's x, y: :data:`SUMMARY_COLUMNS`)."""
    i = SUMMARY_COLUMNS.index("x")
    return SUMMARY_COLUMNS[:i] + tuple(position_names) + SUMMARY_COLUMNS[i + 2:]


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


def no_run_to_resume(directory: Path) -> str | None:
    """Why ``directory`` holds no ``cmpx rl`` run to resume (no ``rollouts.csv``),
    or None if it holds one."""
    return previous.no_run_to_resume(directory, ("rollouts.csv",), "cmpx rl run")


def run_rl(conf: CmpxConf, given: Database | None, directory: Path | None):
    """Search every selected hole's TP; its tables in memory or in ``directory``.

    Parameters
    ----------
    conf : CmpxConf
        The run's validated config (``rl`` and the task's).
    given : Database or None
        The database ``rl.init=database`` starts from, checked against the run.
    directory : Path or None
        The run directory (``resume=true``: the interrupted run there is
        continued); None keeps the tables in memory.

    Returns
    -------
    cmpx.result.Run
        ``rollouts``, ``summary``, ``database`` (every hole's best TP);
        ``results["rl"]`` the searches; ``info``: ``init`` (its name in the
        tables), ``rollouts_run`` (by this process), ``search_seconds`` and
        ``writing_seconds`` [s].
    """
    import pandas as pd

    if conf.resume:  # before the minutes a database's estimates may take
        missing = no_run_to_resume(directory)
        if missing is not None:
            raise InputError(missing)
    setup = Setup.from_conf(conf, query_names=run_query_names(conf, given))
    holes = protocols.selected_holes(setup)
    initial, init_name = initial_tps(setup, holes, given)
    base = {"method": conf.rl.method, "init": init_name, "seed": conf.seed}
    recorded = None
    if conf.resume:
        recorded = read_recorded(directory, base, holes, conf.rl.population)
    elif directory is not None:
        previous.set_aside_earlier_run(directory, RUN_FILES)
    tables = RolloutTables(setup, base) if directory is None else RunFiles(directory, setup, base)

    def on_generation(reports: list[Generation], results: list[SearchResult]) -> None:
        # a signal now would leave rollouts.csv a generation ahead of the other two
        with deferred_interrupts():
            tables.write(reports, results)

    searching = time.perf_counter()
    try:
        results = search(setup, holes, initial, on_generation, recorded)
    except ReplayError as exc:  # the recorded run is not this config's
        raise InputError(f"resume: {directory}/rollouts.csv: {exc}") from None
    finally:
        tables.close()
    # the search alone (rollouts, optimisers, rows): the rate `cmpx bench` compares with
    wall = time.perf_counter() - searching
    if directory is None:
        rollouts, summary = tables.rollouts_frame(), tables.summary_frame()
    else:  # a resumed run's rollouts.csv holds the earlier process's rows too
        rollouts = pd.read_csv(directory / "rollouts.csv")
        summary = pd.read_csv(directory / "summary.csv")
    return Run("rl", conf, summary, rollouts=rollouts, database=tables.db,
               directory=directory, results={"rl": results},
               info={"init": init_name, "rollouts_run": tables.rows, "search_seconds": wall,
                     "writing_seconds": tables.seconds})


class RolloutTables:
    """The run's tables kept in memory, brought up to date after every generation.

    Parameters
    ----------
    setup : Setup
    base : dict
        The columns every row shares: method, init, seed.

    Attributes
    ----------
    rollouts, summary : list of dict
        The rows of ``rollouts.csv`` and, as of the last generation, ``summary.csv``.
    db : Database or None
        Every hole's best TP as of the last generation.
    rows : int
        The rollouts run by this process.
    seconds : float
        Wall time spent keeping (and writing) the tables [s].
    """

    def __init__(self, setup: Setup, base: dict):
        self.setup = setup
        self.base = base
        self.rollouts: list[dict] = []
        self.summary: list[dict] = []
        self.db: Database | None = None
        self.rows = 0
        self.seconds = 0.0

    def write(self, reports: list[Generation], results: list[SearchResult]) -> None:
        """Keep a generation's rollouts, every hole's summary and best TP.

        Parameters
        ----------
        reports : list of Generation
            The generation just run (empty after a replay).
        results : list of SearchResult
            Every hole's search so far.
        """
        t0 = time.perf_counter()
        rows = rollout_rows(self.base, reports)
        self.rows += len(rows)
        self.summary = [summary_row(self.setup, self.base, r) for r in results]
        self.db = best_database(self.setup, results)
        self.keep(rows)
        self.seconds += time.perf_counter() - t0

    def keep(self, rows: list[dict]) -> None:
        self.rollouts.extend(rows)

    def rollouts_frame(self):
        """``rollouts.csv`` as pandas reads it (:func:`cmpx.output.rows.frame`)."""
        return frame(self.rollouts, ROLLOUT_COLUMNS)

    def summary_frame(self):
        """``summary.csv`` as pandas reads it."""
        return frame(self.summary, summary_columns(self.setup.conf.task.position_names))

    def close(self) -> None:
        pass


class RunFiles(RolloutTables):
    """The run's three files, brought up to date after every generation.

    Parameters
    ----------
    out_dir : Path
        The run directory.
    setup : Setup
    base : dict
        The columns every row shares: method, init, seed.
    """

    def __init__(self, out_dir: Path, setup: Setup, base: dict):
        super().__init__(setup, base)
        self.out_dir = Path(out_dir)
        self.table = AppendCsv(self.out_dir / "rollouts.csv", ROLLOUT_COLUMNS)

    def keep(self, rows: list[dict]) -> None:
        """Append the rows, then rewrite summary.csv and database.npz (a reader
        never sees a table ahead of the other two by more than this call)."""
        if rows:
            self.table.write(rows)
        write_csv_atomic(self.out_dir / "summary.csv", self.summary,
                         summary_columns(self.setup.conf.task.position_names))
        self.db.save(self.out_dir / "database.npz")

    def close(self) -> None:
        self.table.close()


def rollout_rows(base: dict, reports: list[Generation]) -> list[dict]:
    """One ``rollouts.csv`` row per rollout of a generation's reports."""
    return [{**base, "hole": g.hole, "generation": g.generation, "rollout": int(r),
             "e_p": float(e), "best_so_far": float(b)}
            for g in reports for r, e, b in zip(g.rollouts, g.e_p, g.best_so_far, strict=True)]


def best_database(setup: Setup, results: list[SearchResult]) -> Database:
    """Every hole's best TP so far as a database (eq 22), met e_c or not.

    Each entry's metadata holds what the protocols' entries hold (hole,
    tool_mass, the duration when ``task.durations`` is set, protocol
    ``rl-<method>``) and the search's rollouts, rollouts_to_e_c, best_e_p,
    converged and finished.
    """
    db = protocols.new_database(setup)
    for r in results:
        db.add(setup.queries[r.hole], r.best_weights, setup.dmp_weights[r.hole],
               **protocols.entry_meta(setup, r.hole), rollouts=r.rollouts,
               rollouts_to_e_c=r.rollouts_to_e_c,
               best_e_p=r.best_e_p, converged=r.converged, finished=r.finished,
               protocol=f"rl-{setup.conf.rl.method}")
    return db


def read_recorded(out_dir: Path, base: dict, holes: list[int],
                  population: int) -> dict[int, list[np.ndarray]]:
    """The finished generations of the interrupted run in ``out_dir``, per hole.

    rollouts.csv decides: summary.csv and database.npz are rewritten from the
    replay. A hole's generations are kept up to the first that is not whole
    (1 rollout for generation 0, ``population`` after it): one a SIGKILL cut
    short, or an older cmpx's rows written as it was interrupted. Such rows
    are dropped from rollouts.csv (replaced atomically), to be run again.

    Parameters
    ----------
    out_dir : Path
        The run directory.
    base : dict
        This run's method, init and seed; every row must have them.
    holes : list of int
        The selected holes; every row's hole must be one.
    population : int
        ``rl.population``.

    Returns
    -------
    dict of int to list of ndarray
        Per hole, the e_p [m, summed over steps] of each finished generation,
        in order (see :func:`cmpx.rl.search.search`).

    Raises
    ------
    InputError
        No rollouts.csv, or one of another run (its header, method, init,
        seed or holes).
    """
    path = Path(out_dir) / "rollouts.csv"
    missing = no_run_to_resume(out_dir)
    if missing is not None:
        raise InputError(missing)
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    torn = bool(lines) and not lines[-1].endswith("\n")
    if torn:
        lines.pop()  # the part of a row a SIGKILL cut off
    if not lines:  # not even the header: the new run starts the file again
        path.unlink()
        return {}
    if next(csv.reader([lines[0]])) != list(ROLLOUT_COLUMNS):
        raise InputError(f"resume: {path}: not the rollouts of a cmpx rl run (its header is "
                         f"{lines[0].strip()!r})")
    per_hole: dict[int, list[tuple[int, int, float, int]]] = {}
    for i, row in enumerate(csv.DictReader(io.StringIO("".join(lines))), start=1):
        _check_row(path, i, row, base, holes)
        try:
            parsed = int(row["generation"]), int(row["rollout"]), float(row["e_p"]), i
        except (TypeError, ValueError):  # a field missing or not a number
            raise InputError(f"resume: {path} row {i} cannot be read: {lines[i].strip()!r}"
                             ) from None
        per_hole.setdefault(int(row["hole"]), []).append(parsed)
    recorded, kept = {}, set()
    for hole, rows in per_hole.items():
        recorded[hole], lines_of_hole = _whole_generations(rows, population)
        done = len(lines_of_hole)
        if not _cut_short(rows[done:], len(recorded[hole]), done + 1, population):
            raise InputError(f"resume: {path}: hole {hole}'s rows after generation "
                             f"{len(recorded[hole]) - 1} do not make generations of "
                             f"rl.population={population}; is it this config's run?")
        kept.update(lines_of_hole)
    dropped = len(lines) - 1 - len(kept)
    if dropped or torn:  # rows are appended after the kept ones, never after a torn one
        atomic_write(path, "".join([lines[0], *(lines[i] for i in sorted(kept))]))
        log.warning("rl: resume: %d rollout(s) of unfinished generations dropped from %s; "
                    "they run again", dropped + torn, path)
    log.info("rl: resume: %d rollouts of %d holes replayed from %s", len(kept),
             len(recorded), path)
    return recorded


def _check_row(path: Path, line: int, row: dict, base: dict, holes: list[int]) -> None:
    """InputError unless the row of rollouts.csv belongs to this run."""
    for key, value in base.items():
        if row[key] != str(value):  # None (a field missing) too
            raise InputError(f"resume: {path} row {line}: {key} {row[key]}, this run's is "
                             f"{value}")
    if row["hole"] not in {str(h) for h in holes}:
        raise InputError(f"resume: {path} row {line}: hole {row['hole']} is not among this "
                         f"run's holes {holes}")


def _whole_generations(rows: list[tuple[int, int, float, int]], population: int
                       ) -> tuple[list[np.ndarray], list[int]]:
    """A hole's rows (generation, rollout, e_p, line) cut to its whole generations.

    Returns
    -------
    generations : list of ndarray
        The e_p of each whole generation, generation 0 first.
    lines : list of int
        The rows' line numbers in rollouts.csv (1: the first row).
    """
    generations, lines = [], []
    k = 0
    while k < len(rows):
        g = len(generations)
        size = 1 if g == 0 else population
        chunk = rows[k:k + size]
        # whole: the generation's rollouts, numbered on from the last, and nothing else
        if len(chunk) < size or any(r[0] != g or r[1] != k + 1 + i
                                    for i, r in enumerate(chunk)):
            break
        generations.append(np.array([r[2] for r in chunk]))
        lines.extend(r[3] for r in chunk)
        k += size
    return generations, lines


def _cut_short(rest: list[tuple[int, int, float, int]], generation: int, first: int,
               population: int) -> bool:
    """Whether a hole's rows (generation, rollout, e_p, line) after its whole
    generations are one generation cut short, or none: all of ``generation``,
    fewer than it has, their rollouts numbered on from ``first``."""
    size = 1 if generation == 0 else population
    return len(rest) < size and all(r[0] == generation and r[1] == first + i
                                    for i, r in enumerate(rest))


def summary_row(setup: Setup, base: dict, r: SearchResult) -> dict:
    """The ``summary.csv`` row of one hole's search so far: its position under the
    task's names (the peg-in-hole's x, y; reach's x, y, z)."""
    position = dict(zip(setup.conf.task.position_names, map(float, setup.holes[r.hole]),
                        strict=True))
    return {**base, "hole": r.hole, **position,
            "rollouts_to_e_c": "" if r.rollouts_to_e_c is None else r.rollouts_to_e_c,
            "best_e_p": r.best_e_p, "converged": r.converged, "rollouts": r.rollouts,
            "failed": r.failed, "finished": r.finished}


