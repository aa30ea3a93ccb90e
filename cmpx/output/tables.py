"""The run's CSV tables: ``epochs.csv`` appended row by row as epochs finish,
``summary.csv`` rewritten atomically whenever a hole is done.

Both read straight into pandas (``pd.read_csv``). Columns (those of the
command-line contract in ``docs/``, and what helps to read a run):

epochs.csv   protocol, seed, hole, x, y, tool_mass, duration, epoch, e_p, e_c, converged,
             mean_error_mm, max_error_mm, max_contact_force_n,
             peak_contact_force_10ms_n, final_depth_mm,
             saturated_steps, failed, reason
summary.csv  protocol, seed, hole, x, y, tool_mass, duration, order, epochs, converged,
             initial,
             e_p_first, e_p_last, failed, reason[, gp_std]

These are the peg-in-hole's; another task's tables have its position's
components for x, y (reach: x, y, z) and its own columns for the forces and
the depth (:class:`cmpx.output.rows.Instances`). ``hole`` indexes
``task.positions`` (the peg-in-hole's ``task.holes``); ``tool_mass`` [kg] and ``duration`` (the
movement's total, approach + insertion + hold, s) are the task instance's
other parameters (with several tool masses a hole has a row per mass).
``e_p`` is eq 21 (summed over the execution's steps, m); ``epochs`` counts the
executions up to and including the first with e_p <= e_c (``max_epochs`` and
converged = False when none did); ``initial`` names where the hole's initial
TP came from (zero, gpr, lwr, mean); ``gp_std``, in a ``loo`` run with the
GP only, that GP's predictive standard deviation of the initial TP [Nm].
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cmpx.output.atomic import atomic_open, fsync_dir

#: The columns of ``epochs.csv`` before an instance's coordinates, between them
#: and the task's own, and after those.
EPOCH_HEAD = ("protocol", "seed", "hole")
EPOCH_MIDDLE = ("tool_mass", "duration", "epoch", "e_p", "e_c", "converged", "mean_error_mm",
                "max_error_mm")
EPOCH_TAIL = ("saturated_steps", "failed", "reason")
#: The columns of ``summary.csv`` after an instance's coordinates.
SUMMARY_TAIL = ("tool_mass", "duration", "order", "epochs", "converged", "initial",
                "e_p_first", "e_p_last", "failed", "reason")


def epoch_columns(position_names: Sequence[str], task_columns: Sequence[str]) -> tuple[str, ...]:
    """``epochs.csv``'s columns for a task whose positions have ``position_names``
    and whose own measurements are ``task_columns`` (for the peg-in-hole,
    :data:`EPOCH_COLUMNS`)."""
    return (*EPOCH_HEAD, *position_names, *EPOCH_MIDDLE, *task_columns, *EPOCH_TAIL)


def summary_base_columns(position_names: Sequence[str]) -> tuple[str, ...]:
    """``summary.csv``'s columns, ``gp_std`` aside, for a task whose positions
    have ``position_names`` (for the peg-in-hole, :data:`SUMMARY_COLUMNS`)."""
    return (*EPOCH_HEAD, *position_names, *SUMMARY_TAIL)


#: The peg-in-hole's (the default task's) tables, built as every task's are: its
#: positions (x, y) and its own columns (:data:`cmpx.tasks.peg_in_hole.COLUMNS`,
#: named here so that the tables need no MuJoCo; tests/test_task_interface.py
#: checks they agree).
EPOCH_COLUMNS = epoch_columns(("x", "y"), ("max_contact_force_n", "peak_contact_force_10ms_n",
                                           "final_depth_mm"))
SUMMARY_COLUMNS = summary_base_columns(("x", "y"))
#: Columns of summary.csv written only by the runs that have them, after the others:
#: ``gp_std``, the GP's predictive standard deviation of a ``loo`` hole's initial TP
#: (mean over its weights, Nm), with ``database.generalizer=gpr``.
EXTRA_SUMMARY_COLUMNS = ("gp_std",)


def cell(value: Any) -> Any:
    """A value as its CSV cell: floats as ``repr`` (they read back exactly), numpy
    scalars as Python's."""
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    if hasattr(value, "item"):
        return cell(value.item())
    return value


class AppendCsv:
    """A CSV file appended to and flushed to disk row batch by row batch, so a
    run that is stopped keeps every row it wrote.

    Parameters
    ----------
    path : path-like
        The table; created with its header line if absent or empty.
    columns : iterable of str
        The column names, in order.
    """

    def __init__(self, path: Path, columns: Iterable[str]):
        self.path = Path(path)
        self.columns = tuple(columns)
        new = not self.path.exists() or self.path.stat().st_size == 0
        # closed in close()
        self._file = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        if new:
            self._writer.writeheader()
            self._sync()
            fsync_dir(self.path.parent)  # the new file's name, not only its bytes

    def write(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append rows and make them durable, or leave the file as it was.

        A write that fails (a full disk) is cut back to the last whole batch,
        so the table never ends in half a row; the error names the file.
        """
        size = self._file.tell()
        try:
            for row in rows:
                self._writer.writerow({k: cell(row[k]) for k in self.columns})
            self._sync()
        except OSError as exc:
            self._cut_back(size)
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None

    def _cut_back(self, size: int) -> None:
        """Drop what a failed write left after ``size`` bytes (buffer and file)."""
        # The unwritten buffer is thrown away with the file object: a new one at
        # the old length takes its place.
        fd = os.dup(self._file.fileno())
        try:
            self._file.close()
        except OSError:
            pass
        try:
            os.ftruncate(fd, size)
            os.fsync(fd)
        except OSError:
            pass
        self._file = os.fdopen(fd, "a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


def write_csv_atomic(path: Path, rows: Iterable[Mapping[str, Any]], columns: Iterable[str]) -> None:
    """Replace ``path`` by a whole CSV table, through :func:`cmpx.output.atomic.atomic_open`.

    Readers see the old table or the new one, never half of one.

    Parameters
    ----------
    path : path-like
        The table.
    rows : iterable of mapping
        One mapping per row, holding at least ``columns``; floats are written
        with ``repr`` (they read back exactly).
    columns : iterable of str
        The column names, in order.
    """
    columns = tuple(columns)
    with atomic_open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: cell(row[k]) for k in columns})
