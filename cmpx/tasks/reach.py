"""The reaching task: free-space moves of the tool and its payload to goals in 3D.

From one start pose the tool tip makes a minimum-jerk Cartesian move to each
goal and holds it there; the orientation is held tool-down throughout, as in
the peg-in-hole. There is no hole and no table: the task adds no bodies, so no
execution touches anything. Each goal's path is encoded in a Cartesian
position DMP (eqs 2-4), fitted as each hole's is; its rollout is the desired
p_d, p_dot_d, p_ddot_d of eq 11.

As a task (:data:`TASK`, ``task=reach``, :mod:`cmpx.task_model`): its
instances are the goals (``task.goals``, or the points of ``task.grid`` when
that is null), the query parameters (x, y, z); besides e_p it measures how far
from its goal the tip ended and the tool's largest contact force (zero in free
space); a goal is bad input when the arm, tool down within its joint limits,
cannot reach it or a point of the straight path to it, or touches itself
there.

Shapes: H goals, T steps of dt; positions in metres in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np
from omegaconf import MISSING

from cmpx.config import ConfigError, DmpConf, RobotConf, TaskConf
from cmpx.config.ranges import non_negative, positive
from cmpx.primitives import DMP
from cmpx.sim.ik import solve_ik
from cmpx.sim.scene import compile_scene
from cmpx.sim.tool import PEG_DOWN_MAT
from cmpx.task_model import TaskModel, impedance_gains
from cmpx.tasks.motion import Motion, dmp_motion, minimum_jerk

__all__ = ["COLUMNS", "PATH_CHECKS", "TASK", "GridConf", "ReachConf", "demonstration",
           "grid_goals", "measure", "reference", "unreachable"]

#: Points of the straight path from the start to a goal whose reach is checked
#: (besides the goal): the minimum-jerk move follows that line.
PATH_CHECKS = 4


@dataclass
class GridConf:
    """A box of goals: ``counts`` evenly spaced points per axis from ``min`` to
    ``max`` (both [x, y, z] [m]; a count of 1 takes ``min``)."""

    min: list[float] = MISSING
    max: list[float] = MISSING
    counts: list[int] = MISSING


def grid_goals(grid: GridConf) -> list[list[float]]:
    """The goals of a grid, (nx ny nz, 3) [m]: x slowest, z fastest.

    Parameters
    ----------
    grid : GridConf

    Returns
    -------
    list of [x, y, z]
    """
    axes = [np.linspace(lo, hi, int(n)) if n > 1 else np.array([lo], dtype=float)
            for lo, hi, n in zip(grid.min, grid.max, grid.counts, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    # rounded to 0.1 um so that the tables show 0.55, not 0.5500000000000001
    points = np.round(np.stack([m.ravel() for m in mesh], axis=1), 7)
    return [[float(v) for v in p] for p in points]


@dataclass
class ReachConf(TaskConf):
    """Free-space reaching to a set of goals (``configs/task/reach.yaml``): the
    goals (a list, or a grid), the start pose, the tool and the timing of the
    demonstrated movement."""

    name: str = MISSING
    goals: list[list[float]] | None = MISSING
    grid: GridConf = MISSING
    only: list[int] | None = MISSING
    # null | spanning | uncertainty | random | a list of goal indices (checked in check())
    order: Any = MISSING
    start: list[float] = MISSING
    peg_size: float = MISSING
    tool_mass: float = MISSING
    tool_masses: list[float] | None = MISSING
    t_move: float = MISSING
    t_hold: float = MISSING
    durations: list[float] | None = MISSING
    dmp: DmpConf = MISSING

    positions_key: ClassVar[str] = "goals"
    position_names: ClassVar[tuple[str, ...]] = ("x", "y", "z")
    instance_noun: ClassVar[str] = "goal"
    phase_keys: ClassVar[tuple[str, ...]] = ("t_move", "t_hold")

    @property
    def positions(self) -> list[list[float]]:
        """The goals (H, 3) [m]: ``goals``, or the points of ``grid`` when it is null."""
        return self.goals if self.goals is not None else grid_goals(self.grid)

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (the grid and dmp too)."""
        if self.goals is None:
            self._check_grid(f"{prefix}grid.")
        self.check_positions(prefix)
        self.check_selection(prefix)
        self.check_start(prefix)
        positive(prefix, self, "t_move")
        positive(prefix, self, "peg_size")
        for name in ("t_hold", "tool_mass"):
            non_negative(prefix, self, name)
        self.check_variations(prefix)
        self.dmp.check(f"{prefix}dmp.")

    def _check_grid(self, prefix: str) -> None:
        g = self.grid
        for name in ("min", "max"):
            corner = getattr(g, name)
            if len(corner) != 3 or not all(math.isfinite(v) for v in corner):
                raise ConfigError(f"{prefix}{name}", f"must be a finite [x, y, z], got {corner}")
        if len(g.counts) != 3 or not all(n >= 1 for n in g.counts):
            raise ConfigError(f"{prefix}counts", f"must be 3 counts >= 1, got {g.counts}")
        if any(lo > hi for lo, hi in zip(g.min, g.max, strict=True)):
            raise ConfigError(f"{prefix}max", f"{g.max} is below min={g.min} on an axis")


def tool_down(task: TaskConf) -> np.ndarray:
    """The orientation target: the tool pointing down, (3, 3) (:data:`PEG_DOWN_MAT`)."""
    return PEG_DOWN_MAT.copy()


def demonstration(task: ReachConf, goals, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated tip path to each goal: minimum jerk from ``task.start``
    over ``t_move``, then ``t_hold`` at the goal, on the common dt grid.

    Parameters
    ----------
    task : ReachConf
        The config's ``task`` section.
    goals : array_like, shape (H, 3)
        The goals [m].
    dt : float
        Time step [s].

    Returns
    -------
    t : ndarray, shape (T,)
        Time [s], T = round(t_move / dt) + round(t_hold / dt) + 1.
    y : ndarray, shape (H, T, 3)
        Tip positions [m].
    """
    goals = np.atleast_2d(np.asarray(goals, dtype=float))
    start = np.broadcast_to(np.asarray(task.start, dtype=float), goals.shape)
    k = int(round(task.t_move / dt))
    move = minimum_jerk(start, goals, np.arange(k) / k)
    hold = np.repeat(goals[:, None, :], int(round(task.t_hold / dt)) + 1, axis=1)
    y = np.concatenate([move, hold], axis=1)
    return np.arange(y.shape[1]) * dt, y


def reference(task: ReachConf, goals, dt: float,
              duration: float | None = None) -> tuple[Motion, DMP]:
    """One position DMP per goal fitted to its demonstration and integrated
    (:func:`cmpx.tasks.motion.dmp_motion`, the batch least-squares fit as for the
    holes), at ``duration`` [s] (None: the nominal ``t_move + t_hold``).

    Returns
    -------
    motion : Motion
        The rollout, H goals, ``round(duration / dt) + 1`` steps, tool down.
    dmp : DMP
        The fitted DMP, whose ``weights_`` (H, 3, N) are w_q of eq 22.
    """
    t, y = demonstration(task, goals, dt)
    return dmp_motion(task, t, y, dt, PEG_DOWN_MAT, duration=duration)


#: The task's own columns of ``epochs.csv``.
COLUMNS = ("final_error_mm", "max_contact_force_n")


def measure(ex) -> dict[str, np.ndarray]:
    """The task's columns of an :class:`cmpx.execution.Execution`, per simulation (B,).

    ``final_error_mm``: how far from its goal the tip was at the last logged
    step [mm]; ``max_contact_force_n``: the tool's largest single-step contact
    force [N], zero when nothing was touched.
    """
    return {"final_error_mm": np.linalg.norm(ex.log["e"][:, -1], axis=-1) * 1e3,
            "max_contact_force_n": ex.max_contact_force}


def unreachable(robot: RobotConf, task: ReachConf, model=None) -> list[tuple[int, str]]:
    """The selected goals the arm cannot reach, with the reason.

    A goal is bad when the goal, or one of :data:`PATH_CHECKS` points of the
    straight path from the start to it, has no inverse-kinematics solution with
    the tool down within the joint limits, or when the arm touches itself (or
    its base) at the goal.

    Parameters
    ----------
    robot : RobotConf
        The config's ``robot`` section.
    task : ReachConf
        Its ``task`` section (``only`` selects the goals).
    model : mujoco.MjModel, optional
        The compiled scene of both; default compiled here.

    Returns
    -------
    list of (int, str)
        Index into ``task.positions`` and the reason; empty when all are fine.

    Raises
    ------
    ConfigError
        ``task.start`` has no IK solution.
    """
    if model is None:
        try:
            model = compile_scene(robot, task)
        except RuntimeError as exc:  # the start pose has no IK solution
            raise ConfigError("task.start", str(exc)) from None
    data = mujoco.MjData(model)
    goals = np.asarray(task.positions, dtype=float)
    start = np.asarray(task.start, dtype=float)
    bad = []
    for k in task.only if task.only is not None else range(len(goals)):
        goal = goals[k]
        shown = f"({', '.join(f'{v:g}' for v in goal)})"
        why = _unreachable_goal(model, data, start, goal)
        if why:
            bad.append((k, f"{shown} {why}"))
    return bad


def _unreachable_goal(model: mujoco.MjModel, data: mujoco.MjData, start: np.ndarray,
                      goal: np.ndarray) -> str:
    """Why the arm cannot reach ``goal`` (3,) [m] from ``start`` (3,) [m], or ""."""
    ik = solve_ik(model, goal)
    if not ik.converged:
        return "is out of reach (no IK solution with the tool down within the joint limits)"
    data.qpos[:] = ik.q
    mujoco.mj_forward(model, data)
    if data.ncon:
        return "is out of reach: the arm touches itself there"
    q = None  # the path from the start outwards, each point's solution seeding the next
    for f in np.arange(1, PATH_CHECKS + 1) / (PATH_CHECKS + 1):
        ik = solve_ik(model, start + f * (goal - start), q_init=q)
        if not ik.converged:
            return (f"is out of reach on the way there, {f:.0%} of the straight path from "
                    "task.start (no IK solution with the tool down within the joint limits)")
        q = ik.q
    return ""


#: The task as the learner finds it (``task.name: reach``): no bodies, no table.
TASK = TaskModel(
    name="reach", conf=ReachConf, reference=reference, orientation=tool_down,
    demonstration=demonstration, columns=COLUMNS, measure=measure, unreachable=unreachable,
    gains=impedance_gains)
