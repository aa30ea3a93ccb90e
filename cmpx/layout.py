"""The task instances of a run (positions x tool masses x durations), their queries and e_c.

Their indices, their task parameters (the database query c of eq 23) and their
thresholds e_c. A task's instances are its section's ``positions`` (the
peg-in-hole's holes), whose components are the query's first parameters
(``position_names``: the peg-in-hole's x, y).

Pure numpy from the ``task`` and ``learner`` sections and the time step: no
model is compiled, so the recorder, ``cmpx render`` and ``cmpx rl`` can lay a
run out without a simulation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Units of the query's components, stored in the database header: a position's
#: components are in metres, whatever the task names them.
QUERY_UNITS = {"x": "m", "y": "m", "z": "m", "tool_mass": "kg", "duration": "s"}


def query_units(names) -> list[str]:
    """The unit of each query component (:data:`QUERY_UNITS`; a task's own position
    components in metres)."""
    return [QUERY_UNITS.get(name, "m") for name in names]


def instance_index(hole: int, mass: int, duration: int, n_holes: int, n_masses: int) -> int:
    """The index of a task instance in the layout, i = (d M + m) H + h.

    Parameters
    ----------
    hole : int
        h, the index into ``task.positions`` (of H = ``n_holes``; the
        peg-in-hole's ``task.holes``).
    mass : int
        m, the index into ``task.masses`` (of M = ``n_masses``).
    duration : int
        d, the index into ``task.duration_list``.
    n_holes, n_masses : int
        H and M.

    Returns
    -------
    int
        i, also the ``hole`` field of a run's MCAP log.
    """
    return (duration * n_masses + mass) * n_holes + hole


def steps_of(duration: float, dt: float) -> int:
    """I, the steps of one execution of a ``duration`` [s] movement at step ``dt``
    [s] (the DMP's rollout, both ends included)."""
    return int(round(duration / dt)) + 1


def task_query_names(task) -> tuple[str, ...]:
    """The database query of the task alone: its ``position_names`` (the
    peg-in-hole's (x, y)), plus ``tool_mass`` when ``task.masses`` has more
    than one value, plus ``duration`` when ``task.duration_list`` has.

    Parameters
    ----------
    task : TaskConf
        The ``task`` section.
    """
    return (tuple(task.position_names) + (("tool_mass",) if len(task.masses) > 1 else ())
            + (("duration",) if len(task.duration_list) > 1 else ()))


@dataclass(frozen=True)
class InstanceLayout:
    """Every task instance i = (d M + m) H + h: position h of ``task.positions``
    (the peg-in-hole's hole h) with the m-th of the M ``task.masses`` and the
    d-th of ``task.duration_list``. With one mass and one duration, instance i
    is position i.

    Attributes
    ----------
    hole_of : ndarray of int, shape (I,)
        Each instance's index into ``task.positions`` (the tables' ``hole``).
    holes : ndarray, shape (I, D)
        Each instance's position [m] (a hole's (x, y)).
    tool_mass : ndarray, shape (I,)
        [kg].
    duration : ndarray, shape (I,)
        The movement's total [s] (approach + insertion + hold).
    e_c : ndarray, shape (I,)
        Each instance's threshold on e_p (:meth:`of`).
    query_names : tuple of str
        The database query c of each instance (:attr:`queries`).
    position_names : tuple of str
        The names of a position's D components (``task.position_names``).
    """

    hole_of: np.ndarray
    holes: np.ndarray
    tool_mass: np.ndarray
    duration: np.ndarray
    e_c: np.ndarray
    query_names: tuple[str, ...] = ("x", "y")
    position_names: tuple[str, ...] = ("x", "y")

    @classmethod
    def of(cls, task, e_c: float, timestep: float,
           query_names: Sequence[str] | None = None) -> InstanceLayout:
        """The layout of a ``task`` section.

        Parameters
        ----------
        task : TaskConf
        e_c : float
            ``learner.e_c``, the threshold at the nominal duration.
        timestep : float
            ``robot.timestep`` [s].
        query_names : sequence of str, optional
            The database query (default :func:`task_query_names`; a database
            over more components may widen it).

        Notes
        -----
        e_p sums the tracking error over the I steps of an execution, so the
        same tracking at another duration sums to I / I_0 times as much: each
        instance's e_c is ``learner.e_c`` times its steps over the nominal
        duration's, the same mean tracking error at every duration (exactly
        ``learner.e_c`` at the nominal one).
        """
        holes = np.asarray(task.positions, dtype=float)
        masses, durations = task.masses, task.duration_list
        H, M = len(holes), len(masses)
        hole_of = np.tile(np.arange(H), M * len(durations))
        duration = np.repeat(np.asarray(durations, dtype=float), H * M)
        nominal = steps_of(task.nominal_duration, timestep)
        steps = np.array([steps_of(float(d), timestep) for d in duration])
        return cls(hole_of=hole_of, holes=holes[hole_of],
                   tool_mass=np.tile(np.repeat(np.asarray(masses, dtype=float), H),
                                     len(durations)),
                   duration=duration, e_c=e_c * (steps / nominal),
                   query_names=tuple(query_names or task_query_names(task)),
                   position_names=tuple(task.position_names))

    def __len__(self) -> int:
        return len(self.hole_of)

    @property
    def queries(self) -> np.ndarray:
        """The database query c (eq 23) of every instance, (I, Dc): its position's
        components [m] (:attr:`position_names`), then ``tool_mass`` [kg] and
        ``duration`` [s] when :attr:`query_names` has them."""
        columns = {name: self.holes[:, k] for k, name in enumerate(self.position_names)}
        columns.update(tool_mass=self.tool_mass, duration=self.duration)
        return np.column_stack([columns[name] for name in self.query_names])

    def instance_of(self, hole: int, tool_mass: float | None = None,
                    duration: float | None = None) -> int:
        """The instance of position ``hole`` (index into task.positions) at ``tool_mass`` [kg]
        and ``duration`` [s] (None: the first of each), e.g. to read back a run's
        tables.

        Raises
        ------
        KeyError
            No such instance in this layout.
        """
        match = ((self.hole_of == hole)
                 & (self.tool_mass == (self.tool_mass[0] if tool_mass is None else tool_mass))
                 & (self.duration == (self.duration[0] if duration is None else duration)))
        if not match.any():
            raise KeyError(f"no instance of hole {hole} at tool mass {tool_mass} kg, "
                           f"duration {duration} s")
        return int(np.flatnonzero(match)[0])

    def selected(self, only: Sequence[int] | None) -> list[int]:
        """The instances of the positions ``only`` (``task.only``; None: every one),
        position by position in its order, mass after mass, duration after duration."""
        n = int(self.hole_of.max()) + 1 if len(self.hole_of) else 0
        holes = list(range(n)) if only is None else list(only)
        return [m * n + h for m in range(len(self) // max(n, 1)) for h in holes]
