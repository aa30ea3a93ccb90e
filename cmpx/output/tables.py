"""The run's CSV tables: ``epochs.csv`` appended row by row as epochs finish,
``summary.csv`` rewritten atomically whenever a hole is done.

Both read straight into pandas (``pd.read_csv``). Columns (CONTRACT.md plus
what helps to read a run):

epochs.csv   protocol, seed, hole, x, y, epoch, e_p, e_c, converged,
             mean_error_mm, max_error_mm, max_contact_force_n,
             peak_contact_force_10ms_n, final_depth_mm,
             saturated_steps, failed, reason
summary.csv  protocol, seed, hole, x, y, order, epochs, converged, initial,
             e_p_first, e_p_last, failed, reason

``e_p`` is eq 21 (summed over the execution's steps, m); ``epochs`` counts the
executions up to and including the first with e_p <= e_c (``max_epochs`` and
converged = False when none did); ``initial`` names where the hole's initial
TP came from (zero, gpr, lwr, mean).
"""

from __future__ import annotations

import csv
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

EPOCH_COLUMNS = (
    "protocol", "seed", "hole", "x", "y", "epoch", "e_p", "e_c", "converged",
    "mean_error_mm", "max_error_mm", "max_contact_force_n", "peak_contact_force_10ms_n",
    "final_depth_mm",
    "saturated_steps", "failed", "reason",
)
SUMMARY_COLUMNS = (
    "protocol", "seed", "hole", "x", "y", "order", "epochs", "converged", "initial",
    "e_p_first", "e_p_last", "failed", "reason",
)


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    if hasattr(value, "item"):
        return _cell(value.item())
    return value


class AppendCsv:
    """A CSV file appended to and flushed to disk row batch by row batch, so a
    run that is stopped keeps every row it wrote."""

    def __init__(self, path: Path, columns: Iterable[str]):
        self.path = Path(path)
        self.columns = tuple(columns)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._file = open(self.path, "a", newline="")  # noqa: SIM115 -- closed in close()
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        if new:
            self._writer.writeheader()
            self._sync()

    def write(self, rows: Iterable[Mapping[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow({k: _cell(row[k]) for k in self.columns})
        self._sync()

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


def write_csv_atomic(path: Path, rows: Iterable[Mapping[str, Any]], columns: Iterable[str]) -> None:
    """Write a whole CSV to a temporary file beside ``path`` and rename it over
    ``path``: readers see the old table or the new one, never half of one."""
    path = Path(path)
    columns = tuple(columns)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            for row in rows:
                writer.writerow({k: _cell(row[k]) for k in columns})
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a result table is not
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
