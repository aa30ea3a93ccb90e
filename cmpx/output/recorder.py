"""What a protocol run records as it happens: in memory (:class:`TableRecorder`)
or also into its run directory (:class:`RunRecorder`).

The rows are built by :mod:`cmpx.output.rows`; the recorders only keep and
write them. ``epochs.csv`` gets a row per hole per epoch, appended and flushed
after each epoch; ``summary.csv`` a row per finished hole, rewritten
atomically; the database is saved atomically whenever it changes; ``run.mcap``
gets every epoch's per-step log and is flushed after it (with a scene model,
also the robot's poses and geoms for Foxglove's 3D panel). A progress line goes
to stderr when it is a terminal.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cmpx.database import Database
from cmpx.output.atomic import fsync_dir
from cmpx.output.mcap_log import McapLog
from cmpx.output.previous import Previous, set_aside_earlier_run
from cmpx.output.rows import Instances, frame, summary_columns
from cmpx.output.signals import deferred_interrupts
from cmpx.output.tables import AppendCsv, write_csv_atomic

if TYPE_CHECKING:
    from cmpx.learner import EpochReport, HoleResult

log = logging.getLogger("cmpx")

DATABASE_FILE = "database.npz"


class Progress:
    """One self-overwriting status line on stderr; silent when stderr is not a terminal."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty()
        self._shown = False

    def show(self, text: str) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K" + text)
            sys.stderr.flush()
            self._shown = True

    def clear(self) -> None:
        if self._shown:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
            self._shown = False


#: The files a protocol run writes into its directory (what resume reads back).
RUN_FILES = ("epochs.csv", "summary.csv", "run.mcap", DATABASE_FILE, "epochs.before-resume-*.csv",
             "run.resume-*.mcap", "run.recovered.mcap")


class TableRecorder:
    """Keeps a protocol run's rows and database in memory, writing nothing.

    Parameters
    ----------
    instances : cmpx.output.rows.Instances
        What each row says of its task instance.
    e_c : float
        The threshold the progress line shows (``learner.e_c``).
    progress : bool
        A progress line on stderr when it is a terminal.

    Attributes
    ----------
    epochs, summary : list of dict
        The rows of ``epochs.csv`` and ``summary.csv``, in the order written.
    db : Database or None
        The database as last reported.
    """

    def __init__(self, instances: Instances, e_c: float, progress: bool = False):
        self.instances = instances
        self.e_c = float(e_c)
        self.epochs: list[dict[str, Any]] = []
        self.summary: list[dict[str, Any]] = []
        self.db: Database | None = None
        self.progress = Progress(progress)
        self.logging_seconds = 0.0

    def epoch(self, protocol: str, report: EpochReport) -> list[dict[str, Any]]:
        """Keep one execution's rows; returns them."""
        rows = self.instances.epoch_rows(protocol, report)
        self.epochs.extend(rows)
        ex = report.execution
        learning = len(report.holes) - int(report.converged.sum())
        self.progress.show(
            f"[{protocol}] epoch {int(report.epochs.max())}: {len(report.holes)} holes ran, "
            f"{int(report.converged.sum())} converged, {learning} still learning; "
            f"mean e_p {ex.e_p.mean():.2f} (e_c {self.e_c:g})")
        for row in rows:
            log.debug("%s hole %d epoch %d: e_p %.3f", protocol, row["hole"], row["epoch"],
                      row["e_p"])
        return rows

    def hole_done(self, protocol: str, r: HoleResult, order: int | None = None,
                  gp_std: float | None = None) -> dict[str, Any]:
        """Keep one finished instance's summary row; returns it."""
        row = self.instances.summary_row(protocol, r, order, gp_std)
        self.summary.append(row)
        log.info("%s: hole %d (%g kg, %g s) %s after %d epoch(s) (initial TP: %s)", protocol,
                 row["hole"], row["tool_mass"], row["duration"],
                 "converged" if r.converged else "NOT converged", r.epochs, r.initial)
        return row

    def database(self, db: Database) -> None:
        self.db = db

    def epochs_frame(self):
        """``epochs.csv`` as pandas reads it (:func:`cmpx.output.rows.frame`)."""
        return frame(self.epochs, self.instances.epoch_columns)

    def summary_frame(self):
        """``summary.csv`` as pandas reads it."""
        return frame(self.summary, summary_columns(self.summary,
                                                   self.instances.summary_columns))

    def close(self) -> None:
        self.progress.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RunRecorder(TableRecorder):
    """Keeps a protocol run's rows and writes them into ``out_dir`` (see the module doc).

    Parameters
    ----------
    out_dir : pathlib.Path
    instances : cmpx.output.rows.Instances
    conf : CmpxConf
        The run's config (``log``, ``learner.e_c``).
    previous : Previous, optional
        The interrupted run to resume.
    scene : mujoco.MjModel, optional
        The compiled scene, for ``/tf`` and ``/scene`` in ``run.mcap``
        (:func:`cmpx.sim.scene.compile_scene`; None: the log has no 3D view).
    """

    def __init__(self, out_dir: Path, instances: Instances, conf, previous: Previous | None = None,
                 scene=None):
        super().__init__(instances, conf.learner.e_c, conf.log.progress)
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        mcap_name = "run.mcap"
        if previous is None:
            set_aside_earlier_run(self.out_dir, RUN_FILES)
        if previous is not None:
            # Resuming: the old table is kept aside whole, and epochs.csv restarts
            # from the rows of the finished holes; a new MCAP file beside the old.
            n = 1 + sum(1 for _ in self.out_dir.glob("epochs.before-resume-*.csv"))
            epochs = self.out_dir / "epochs.csv"
            if epochs.exists():
                os.replace(epochs, self.out_dir / f"epochs.before-resume-{n}.csv")
                fsync_dir(self.out_dir)
            write_csv_atomic(epochs, previous.kept_epoch_rows(instances.epoch_columns),
                             instances.epoch_columns)
            self.summary = list(previous.summary)
            mcap_name = f"run.resume-{n}.mcap"
        self.epochs_csv = AppendCsv(self.out_dir / "epochs.csv", instances.epoch_columns)
        self.mcap = None
        if conf.log.mcap:
            self.mcap = McapLog(self.out_dir / mcap_name, scene=scene, holes=instances.holes,
                                placement=None if scene is None else instances.placement(scene))
        self.started = time.perf_counter()

    @classmethod
    def of(cls, out_dir: Path, setup, previous: Previous | None = None,
           scene=None) -> RunRecorder:
        """The recorder of a :class:`cmpx.learner.Setup`'s run (``scene``: as for
        the constructor)."""
        return cls(out_dir, Instances.of(setup), setup.conf, previous, scene)

    def epoch(self, protocol: str, report: EpochReport) -> list[dict[str, Any]]:
        rows = super().epoch(protocol, report)
        # The table first: if the log's write fails (a full disk: the log is the
        # bulk), the epoch is still in epochs.csv. An interrupt waits until both
        # have the epoch; an epoch in the table that the log lacks is simulated
        # again by `cmpx render`.
        with deferred_interrupts():
            self.epochs_csv.write(rows)
            if self.mcap is not None:
                start = time.perf_counter()
                self.mcap.write_execution(report.holes, report.epochs, report.execution.log,
                                          rows, report.duration)
                self.logging_seconds += time.perf_counter() - start
        return rows

    def hole_done(self, protocol: str, r: HoleResult, order: int | None = None,
                  gp_std: float | None = None) -> dict[str, Any]:
        row = super().hole_done(protocol, r, order, gp_std)
        columns = summary_columns(self.summary, self.instances.summary_columns)
        write_csv_atomic(self.out_dir / "summary.csv",
                         [{c: row.get(c, "") for c in columns} for row in self.summary],
                         columns)
        return row

    def database(self, db: Database) -> None:
        super().database(db)
        db.save(self.out_dir / DATABASE_FILE)

    def close(self) -> None:
        super().close()
        self.epochs_csv.close()
        if self.mcap is not None:
            start = time.perf_counter()
            self.mcap.close()
            self.logging_seconds += time.perf_counter() - start
