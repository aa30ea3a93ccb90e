"""The rows of a protocol run's tables, built in one place: ``epochs.csv``'s and
``summary.csv``'s, for the files a run writes and for the DataFrames
``cmpx.run`` returns (:func:`frame` reads them back exactly as pandas reads the
files).

The columns are :data:`cmpx.output.tables.EPOCH_COLUMNS` and
:data:`cmpx.output.tables.SUMMARY_COLUMNS` (plus ``gp_std`` where a hole has
one) for the peg-in-hole; for any task :attr:`Instances.epoch_columns` and
:attr:`Instances.summary_columns`: the instance's coordinates are the task's
query parameters (``task.position_names``: the peg-in-hole's ``x``, ``y``),
and after ``max_error_mm`` come the task's own measurements
(:attr:`cmpx.task_model.TaskModel.columns`: the peg-in-hole's contact forces
and final depth). ``hole`` is the index into ``task.positions`` (the
peg-in-hole's ``task.holes``), as in the files.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cmpx.output.tables import (
    EPOCH_HEAD,
    EPOCH_MIDDLE,
    EPOCH_TAIL,
    EXTRA_SUMMARY_COLUMNS,
    SUMMARY_COLUMNS,
    SUMMARY_TAIL,
    cell,
    epoch_columns,
    summary_base_columns,
)

__all__ = ["EPOCH_HEAD", "EPOCH_MIDDLE", "EPOCH_TAIL", "SUMMARY_TAIL", "Instances", "csv_text",
           "epoch_columns", "frame", "summary_base_columns", "summary_columns"]


@dataclass(frozen=True)
class Instances:
    """What a row says of each task instance (positions x tool masses x durations).

    Attributes
    ----------
    seed : int
        The run's seed.
    holes : numpy.ndarray, shape (I, D)
        Each instance's position [m] (a hole's (x, y)).
    hole_of : tuple of int, length I
        Each instance's index into ``task.positions`` (the ``hole`` column).
    tool_mass : tuple of float, length I
        Each instance's tool mass [kg].
    duration : tuple of float, length I
        Each instance's movement duration, approach + insertion + hold [s].
    e_c : tuple of float, length I
        Each instance's threshold on e_p (eq 21).
    position_names : tuple of str
        The columns of a position's D components (``task.position_names``).
    task_columns : tuple of str
        The task's own columns of ``epochs.csv``
        (:attr:`cmpx.task_model.TaskModel.columns`).
    measure : callable, optional
        ``measure(execution) -> {column: (B,)}``, their values
        (:meth:`cmpx.task_model.TaskModel.measures`); None with no columns.
    place : callable, optional
        ``place(model, positions) -> {body id: (I, 3)}``, where a scene puts
        the task's bodies for each instance
        (:meth:`cmpx.task_model.TaskScene.placement`); None: nowhere.
    """

    seed: int
    holes: np.ndarray
    hole_of: tuple[int, ...]
    tool_mass: tuple[float, ...]
    duration: tuple[float, ...]
    e_c: tuple[float, ...]
    position_names: tuple[str, ...] = ("x", "y")
    task_columns: tuple[str, ...] = ()
    measure: Callable | None = None
    place: Callable | None = None

    @classmethod
    def of(cls, setup) -> Instances:
        """The instances of a :class:`cmpx.learner.Setup`, and its task's columns."""
        task = setup.task_model
        return cls(seed=int(setup.conf.seed), holes=np.asarray(setup.holes, dtype=float),
                   hole_of=tuple(int(h) for h in setup.hole_of),
                   tool_mass=tuple(float(m) for m in setup.tool_mass),
                   duration=tuple(float(d) for d in setup.duration),
                   e_c=tuple(float(e) for e in setup.e_c_of()),
                   position_names=tuple(setup.conf.task.position_names),
                   task_columns=tuple(task.columns), measure=task.measures,
                   place=task.scene.placement)

    @property
    def epoch_columns(self) -> tuple[str, ...]:
        """``epochs.csv``'s columns (:func:`epoch_columns`)."""
        return epoch_columns(self.position_names, self.task_columns)

    def placement(self, model) -> dict[int, np.ndarray]:
        """The ``body_pos`` rows (I, 3) [m] that put ``model``'s task bodies at each
        instance, by body id (empty when the task places none)."""
        return {} if self.place is None else self.place(model, self.holes)

    @property
    def summary_columns(self) -> tuple[str, ...]:
        """``summary.csv``'s columns, ``gp_std`` aside (:func:`summary_base_columns`)."""
        return summary_base_columns(self.position_names)

    def _where(self, instance: int) -> dict[str, Any]:
        position = self.holes[instance]
        return {"seed": self.seed, "hole": self.hole_of[instance],
                **{name: float(position[k]) for k, name in enumerate(self.position_names)},
                "tool_mass": self.tool_mass[instance], "duration": self.duration[instance]}

    def epoch_rows(self, protocol: str, report) -> list[dict[str, Any]]:
        """One ``epochs.csv`` row per simulation of one execution.

        Parameters
        ----------
        protocol : str
            ``learn``, ``loo`` or ``expand``.
        report : cmpx.learner.EpochReport
            The execution of a batch: its instances, epochs and measurements.

        Returns
        -------
        list of dict
            Keyed by :attr:`epoch_columns`.
        """
        ex = report.execution
        measured = self.measure(ex) if self.measure is not None else {}
        rows = []
        for b, instance in enumerate(report.holes):
            e_c = self.e_c[instance]
            rows.append({
                "protocol": protocol, **self._where(instance),
                "epoch": int(report.epochs[b]), "e_p": float(ex.e_p[b]), "e_c": e_c,
                "converged": bool(ex.e_p[b] <= e_c and not ex.failed[b]),
                "mean_error_mm": float(ex.mean_error[b] * 1e3),
                "max_error_mm": float(ex.max_error[b] * 1e3),
                **{column: float(measured[column][b]) for column in self.task_columns},
                "saturated_steps": int(ex.saturated_steps[b]),
                "failed": bool(ex.failed[b]), "reason": ex.reason[b],
            })
        return rows

    def summary_row(self, protocol: str, result, order: int | None = None,
                    gp_std: float | None = None) -> dict[str, Any]:
        """The ``summary.csv`` row of one finished instance.

        Parameters
        ----------
        protocol : str
        result : cmpx.learner.HoleResult
            Its ``hole`` is the instance index.
        order : int, optional
            Its position in protocol (c)'s learning order.
        gp_std : float, optional
            The GP's predictive standard deviation of its initial TP [Nm].
        """
        r = result
        row = {"protocol": protocol, **self._where(r.hole),
               "order": "" if order is None else order, "epochs": r.epochs,
               "converged": r.converged, "initial": r.initial, "e_p_first": r.e_p[0],
               "e_p_last": r.e_p[-1], "failed": r.failed, "reason": r.reason}
        if gp_std is not None:
            row["gp_std"] = float(gp_std)
        return row


def summary_columns(rows: Iterable[Mapping[str, Any]],
                    base: Sequence[str] = SUMMARY_COLUMNS) -> tuple[str, ...]:
    """``summary.csv``'s columns for these rows: ``base`` (a task's,
    :attr:`Instances.summary_columns`; default the peg-in-hole's), then
    ``gp_std`` (protocol (b) with the GP) as a last column only where some row
    has one."""
    rows = list(rows)
    return tuple(base) + tuple(c for c in EXTRA_SUMMARY_COLUMNS
                               if any(row.get(c, "") != "" for row in rows))


def csv_text(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """The rows as the CSV text the run's files hold (floats as ``repr``)."""
    out = io.StringIO(newline="")
    writer = csv.DictWriter(out, fieldnames=list(columns))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: cell(row.get(k, "")) for k in columns})
    return out.getvalue()


def frame(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]):
    """The rows as the DataFrame ``pandas.read_csv`` gives of the file they make.

    Read back from the very text the file would hold, so that the columns,
    dtypes and values (empty cells as NaN, ``True`` as bool) are those of
    ``pd.read_csv(<the run's file>)``, not merely close to them.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    return pd.read_csv(io.StringIO(csv_text(rows, columns)))
