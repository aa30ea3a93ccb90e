"""Everything a protocol run writes into its run directory, as it happens.

``epochs.csv`` gets a row per hole per epoch, appended and flushed after each
epoch; ``summary.csv`` a row per finished hole, rewritten atomically; the
database is saved atomically whenever it changes; ``run.mcap`` gets every
epoch's per-step log and is flushed after it (with ``log.scene`` also the
robot's poses and geoms for Foxglove's 3D panel). A progress line goes to stderr
when it is a terminal.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from cmpx.config import CmpxConf
from cmpx.database import Database
from cmpx.learner import EpochReport, HoleResult
from cmpx.output.atomic import fsync_dir
from cmpx.output.mcap_log import McapLog
from cmpx.output.previous import Previous
from cmpx.output.signals import deferred_interrupts
from cmpx.output.tables import (
    EPOCH_COLUMNS,
    EXTRA_SUMMARY_COLUMNS,
    SUMMARY_COLUMNS,
    AppendCsv,
    write_csv_atomic,
)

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


def _set_aside_earlier_run(out_dir: Path) -> None:
    """Move an earlier run's files out of the way of a new (not resumed) run.

    They move into ``previous-<n>/`` whole, so the new tables start empty
    (appending to the old epochs.csv would mix two runs) and nothing written
    before is lost.

    Parameters
    ----------
    out_dir : pathlib.Path
        The run directory; nothing happens if it holds none of :data:`RUN_FILES`.
    """
    earlier = [f for pattern in RUN_FILES for f in sorted(out_dir.glob(pattern))]
    if not earlier:
        return
    n = 1 + sum(1 for _ in out_dir.glob("previous-*"))
    aside = out_dir / f"previous-{n}"
    aside.mkdir()
    for f in earlier:
        os.replace(f, aside / f.name)
    fsync_dir(aside)  # the moves are durable before the new run writes anything
    fsync_dir(out_dir)
    log.info("an earlier run's files in %s moved to %s", out_dir, aside)


class RunRecorder:
    """Writes a protocol run's outputs into ``out_dir`` (see the module doc)."""

    def __init__(self, out_dir: Path, conf: CmpxConf, holes, previous: Previous | None = None,
                 hole_of=None, tool_mass=None, duration=None, e_c=None):
        """
        Parameters
        ----------
        out_dir : pathlib.Path
        conf : CmpxConf
        holes : array_like, shape (I, 2)
            The hole position [m] of each task instance (the indices that
            reports and results carry).
        previous : Previous, optional
            The interrupted run to resume.
        hole_of : array_like of int, shape (I,), optional
            Each instance's index into ``task.holes``; default the identity.
        tool_mass : array_like, shape (I,), optional
            Each instance's tool mass [kg]; default ``task.tool_mass``.
        duration : array_like, shape (I,), optional
            Each instance's movement duration [s]; default the nominal
            ``t_approach + t_insert + t_hold``.
        e_c : array_like, shape (I,), optional
            Each instance's threshold on e_p (:meth:`cmpx.learner.Setup.e_c_of`);
            default ``learner.e_c``.
        """
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.conf = conf
        self.holes = holes
        n = len(holes)
        self.hole_of = list(range(n)) if hole_of is None else [int(h) for h in hole_of]
        self.tool_mass = ([float(conf.task.tool_mass)] * n if tool_mass is None
                          else [float(m) for m in tool_mass])
        # The movement's total [s] (approach, insertion and hold) and the
        # threshold on e_p, per instance.
        self.duration = ([conf.task.nominal_duration] * n if duration is None
                         else [float(d) for d in duration])
        self.e_c = [float(conf.learner.e_c)] * n if e_c is None else [float(e) for e in e_c]
        self.summary: list[dict[str, Any]] = []
        mcap_name = "run.mcap"
        if previous is None:
            _set_aside_earlier_run(self.out_dir)
        if previous is not None:
            # Resuming: the old table is kept aside whole, and epochs.csv restarts
            # from the rows of the finished holes; a new MCAP file beside the old.
            n = 1 + sum(1 for _ in self.out_dir.glob("epochs.before-resume-*.csv"))
            epochs = self.out_dir / "epochs.csv"
            if epochs.exists():
                os.replace(epochs, self.out_dir / f"epochs.before-resume-{n}.csv")
                fsync_dir(self.out_dir)
            write_csv_atomic(epochs, previous.kept_epoch_rows(), EPOCH_COLUMNS)
            self.summary = list(previous.summary)
            mcap_name = f"run.resume-{n}.mcap"
        self.epochs_csv = AppendCsv(self.out_dir / "epochs.csv", EPOCH_COLUMNS)
        self.mcap = None
        if conf.log.mcap:
            scene = None
            if conf.log.scene:
                from cmpx.sim.scene import compile_scene

                scene = compile_scene(conf.robot, conf.task, start_keyframe=False)
            self.mcap = McapLog(self.out_dir / mcap_name, scene=scene, holes=holes)
        self.progress = Progress(conf.log.progress)
        self.logging_seconds = 0.0
        self.started = time.perf_counter()

    def epoch(self, protocol: str, report: EpochReport) -> None:
        ex = report.execution
        rows = []
        for b, hole in enumerate(report.holes):
            e_c = self.e_c[hole]
            rows.append({
                "protocol": protocol, "seed": self.conf.seed, "hole": self.hole_of[hole],
                "x": float(self.holes[hole][0]), "y": float(self.holes[hole][1]),
                "tool_mass": self.tool_mass[hole], "duration": self.duration[hole],
                "epoch": int(report.epochs[b]), "e_p": float(ex.e_p[b]), "e_c": e_c,
                "converged": bool(ex.e_p[b] <= e_c and not ex.failed[b]),
                "mean_error_mm": float(ex.mean_error[b] * 1e3),
                "max_error_mm": float(ex.max_error[b] * 1e3),
                "max_contact_force_n": float(ex.max_contact_force[b]),
                "peak_contact_force_10ms_n": float(ex.peak_contact_force[b]),
                "final_depth_mm": float(ex.final_depth[b] * 1e3),
                "saturated_steps": int(ex.saturated_steps[b]),
                "failed": bool(ex.failed[b]), "reason": ex.reason[b],
            })
        # The table first: if the log's write fails (a full disk: the log is the
        # bulk), the epoch is still in epochs.csv. An interrupt waits until both
        # have the epoch; an epoch in the table that the log lacks is simulated
        # again by `cmpx render`.
        with deferred_interrupts():
            self.epochs_csv.write(rows)
            if self.mcap is not None:
                start = time.perf_counter()
                self.mcap.write_execution(report.holes, report.epochs, ex.log, rows,
                                          report.duration)
                self.logging_seconds += time.perf_counter() - start
        learning = len(report.holes) - int(report.converged.sum())
        self.progress.show(
            f"[{protocol}] epoch {int(report.epochs.max())}: {len(report.holes)} holes ran, "
            f"{int(report.converged.sum())} converged, {learning} still learning; "
            f"mean e_p {ex.e_p.mean():.2f} (e_c {self.conf.learner.e_c:g})")
        for row in rows:
            log.debug("%s hole %d epoch %d: e_p %.3f", protocol, row["hole"], row["epoch"],
                      row["e_p"])

    def hole_done(self, protocol: str, r: HoleResult, order: int | None = None,
                  gp_std: float | None = None) -> None:
        row = {
            "protocol": protocol, "seed": self.conf.seed, "hole": self.hole_of[r.hole],
            "x": float(self.holes[r.hole][0]), "y": float(self.holes[r.hole][1]),
            "tool_mass": self.tool_mass[r.hole], "duration": self.duration[r.hole],
            "order": "" if order is None else order, "epochs": r.epochs,
            "converged": r.converged, "initial": r.initial, "e_p_first": r.e_p[0],
            "e_p_last": r.e_p[-1], "failed": r.failed, "reason": r.reason,
        }
        if gp_std is not None:
            row["gp_std"] = float(gp_std)
        self.summary.append(row)
        # gp_std (protocol (b) with the GP) is a last column only where some hole has one.
        columns = SUMMARY_COLUMNS + tuple(c for c in EXTRA_SUMMARY_COLUMNS
                                          if any(row.get(c, "") != "" for row in self.summary))
        write_csv_atomic(self.out_dir / "summary.csv",
                         [{c: row.get(c, "") for c in columns} for row in self.summary],
                         columns)
        log.info("%s: hole %d (%g kg, %g s) %s after %d epoch(s) (initial TP: %s)", protocol,
                 self.hole_of[r.hole], self.tool_mass[r.hole], self.duration[r.hole],
                 "converged" if r.converged else "NOT converged", r.epochs, r.initial)

    def database(self, db: Database) -> None:
        db.save(self.out_dir / DATABASE_FILE)

    def close(self) -> None:
        self.progress.clear()
        self.epochs_csv.close()
        if self.mcap is not None:
            start = time.perf_counter()
            self.mcap.close()
            self.logging_seconds += time.perf_counter() - start

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
