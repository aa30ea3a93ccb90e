"""The peg-in-hole task: its config section, hole kinematics, hole block, measures and checks.

The kinematics of each hole are computed, not learned.

From one start pose the peg tip makes a minimum-jerk Cartesian approach to a
point above the hole, then a straight vertical minimum-jerk insertion to depth,
then holds; the orientation is held peg-down throughout. Each hole's path is
encoded in a Cartesian position DMP (eqs 2-4) whose rollout is the desired
p_d, p_dot_d, p_ddot_d of eq 11 (the paper assumes the kinematics known).

As a task (:data:`TASK`, ``task=peg_in_hole``, :mod:`cmpx.task_model`): its
instances are the holes (``task.holes``, the query parameters (x, y)); it adds
the hole block on the table to the scene (:mod:`cmpx.sim.hole`), each
simulation's block moved to its hole; besides e_p it measures the tool's
contact force (its largest single-step value and its 10 ms peak) and the final
insertion depth; a hole is bad input when it is off the table, when the block
hits the arm at the start, or when the arm cannot reach above it or the bottom
of the insertion.

Shapes: H holes, T steps of dt; positions in metres in the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import mujoco
import numpy as np
from omegaconf import MISSING

from cmpx.config import CmpxConf, ConfigError, DmpConf, RobotConf, TaskConf
from cmpx.config.ranges import non_negative, positive
from cmpx.primitives import DMP
from cmpx.sim.hole import (
    HOLE_BODY,
    HOLE_TOP_SITE,
    add_hole,
    hole_body_id,
    hole_body_positions,
    layout_centre,
    set_hole,
    table_z,
)
from cmpx.sim.ik import solve_ik
from cmpx.sim.scene import START_KEY, TABLE_GEOM, compile_scene
from cmpx.sim.tool import PEG_DOWN_MAT
from cmpx.task_model import TaskModel, TaskScene, impedance_gains
from cmpx.tasks.motion import dmp_motion, minimum_jerk

__all__ = ["COLUMNS", "TASK", "PegInHoleConf", "Reference", "demonstration", "hole_reference",
           "impedance_gains", "measure", "minimum_jerk", "unreachable", "unreachable_holes"]


@dataclass
class PegInHoleConf(TaskConf):
    """Peg-in-hole at a set of hole positions, the task parameter c of eq 23
    (``configs/task/peg_in_hole.yaml``): the holes, the start pose, the hole
    block, the tool and the timing of the demonstrated movement."""

    name: str = MISSING
    holes: list[list[float]] = MISSING
    only: list[int] | None = MISSING
    # null | spanning | uncertainty | random | a list of hole indices (checked in check())
    order: Any = MISSING
    hole_top_z: float = MISSING
    start: list[float] = MISSING
    approach_height: float = MISSING
    insertion_depth: float = MISSING
    hole_depth: float = MISSING
    clearance: float = MISSING
    chamfer: float = MISSING
    peg_size: float = MISSING
    tool_mass: float = MISSING
    tool_masses: list[float] | None = MISSING
    t_approach: float = MISSING
    t_insert: float = MISSING
    t_hold: float = MISSING
    durations: list[float] | None = MISSING
    dmp: DmpConf = MISSING

    positions_key: ClassVar[str] = "holes"
    position_names: ClassVar[tuple[str, ...]] = ("x", "y")
    instance_noun: ClassVar[str] = "hole"
    phase_keys: ClassVar[tuple[str, ...]] = ("t_approach", "t_insert", "t_hold")

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (the dmp too)."""
        self.check_positions(prefix)
        self.check_selection(prefix)
        self.check_start(prefix)
        for name in ("hole_depth", "insertion_depth", "peg_size", "t_approach", "t_insert"):
            positive(prefix, self, name)
        for name in ("approach_height", "clearance", "chamfer", "tool_mass", "t_hold"):
            non_negative(prefix, self, name)
        self.check_variations(prefix)
        if self.insertion_depth > self.hole_depth:
            raise ConfigError(
                f"{prefix}insertion_depth",
                f"{self.insertion_depth} is deeper than hole_depth={self.hole_depth}",
            )
        self.dmp.check(f"{prefix}dmp.")


@dataclass
class Reference:
    """Desired motion of every simulation of a batch (a
    :class:`cmpx.execution.DesiredMotion`).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time [s].
    s : ndarray, shape (T,)
        The shared phase of eq 6.
    p, pd, pdd : ndarray, shape (H, T, 3)
        Desired tip position [m], velocity [m/s], acceleration [m/s^2] (eq 11).
    hole_top : ndarray, shape (H, 3)
        The top centre of each hole [m].
    R_d : ndarray, shape (3, 3)
        The desired tip orientation, held throughout: peg down
        (:data:`cmpx.sim.tool.PEG_DOWN_MAT`).
    """

    t: np.ndarray
    s: np.ndarray
    p: np.ndarray
    pd: np.ndarray
    pdd: np.ndarray
    hole_top: np.ndarray
    R_d: np.ndarray = field(default_factory=PEG_DOWN_MAT.copy)

    @property
    def n_steps(self) -> int:
        """T, the steps of one execution."""
        return len(self.t)

    def take(self, index) -> Reference:
        """The reference of some holes only, e.g. to repeat each hole for several seeds.

        Parameters
        ----------
        index : int array or slice
            Into the H axis.

        Returns
        -------
        Reference
        """
        return Reference(self.t, self.s, self.p[index], self.pd[index], self.pdd[index],
                         self.hole_top[index], self.R_d)


def peg_down(task: TaskConf) -> np.ndarray:
    """The orientation target: the peg pointing down, (3, 3) (:data:`PEG_DOWN_MAT`)."""
    return PEG_DOWN_MAT.copy()


def demonstration(task: PegInHoleConf, holes: np.ndarray, dt: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated tip path of each hole.

    Approach (``t_approach``) from ``task.start`` to ``approach_height`` above
    the hole's top, insertion (``t_insert``) straight down to
    ``insertion_depth`` below it, hold (``t_hold``). Each segment is sampled on
    the common dt grid.

    Parameters
    ----------
    task : PegInHoleConf
        The config's ``task`` section.
    holes : array_like, shape (H, 2)
        Hole centres (x, y) [m].
    dt : float
        Time step [s].

    Returns
    -------
    t : ndarray, shape (T,)
        Time [s].
    y : ndarray, shape (H, T, 3)
        Tip positions [m].
    """
    holes = np.atleast_2d(np.asarray(holes, dtype=float))
    n = len(holes)
    top = np.column_stack([holes, np.full(n, task.hole_top_z)])
    start = np.broadcast_to(np.asarray(task.start, dtype=float), (n, 3))
    above = top + [0.0, 0.0, task.approach_height]
    bottom = top - [0.0, 0.0, task.insertion_depth]
    segments = []
    for p0, p1, duration in ((start, above, task.t_approach), (above, bottom, task.t_insert)):
        k = int(round(duration / dt))
        segments.append(minimum_jerk(p0, p1, np.arange(k) / k))
    k_hold = int(round(task.t_hold / dt))
    segments.append(np.repeat(bottom[:, None, :], k_hold + 1, axis=1))
    y = np.concatenate(segments, axis=1)
    t = np.arange(y.shape[1]) * dt
    return t, y


def hole_reference(task: PegInHoleConf, holes: np.ndarray, dt: float,
                   fit_method: str = "lstsq",
                   duration: float | None = None) -> tuple[Reference, DMP]:
    """Fit one position DMP per hole (eqs 2-4) to its demonstration and integrate it
    (:func:`cmpx.tasks.motion.dmp_motion`).

    The batch least-squares fit is used by default: the insertion needs the
    desired path straight over the hole to a fraction of the 0.5 mm
    clearance, which it meets (the per-kernel LWR fit bends it by ~1 mm).

    At another ``duration`` the same DMP is integrated with its time
    constant scaled: the same path in space, approach, insertion and hold
    all faster or slower by ``duration / task.nominal_duration``.

    Parameters
    ----------
    task : PegInHoleConf
        The config's ``task`` section (its ``dmp`` too).
    holes : array_like, shape (H, 2)
        Hole centres (x, y) [m].
    dt : float
        Time step [s].
    fit_method : str
        The DMP's fit (:class:`cmpx.primitives.DMP`).
    duration : float, optional
        The movement's total [s]; default (or equal to) the nominal
        ``t_approach + t_insert + t_hold``, the demonstration's own.

    Returns
    -------
    reference : Reference
        The rollout, H holes, ``round(duration / dt) + 1`` steps.
    dmp : DMP
        The fitted DMP (at the demonstration's time constant).
    """
    t, y = demonstration(task, holes, dt)
    m, dmp = dmp_motion(task, t, y, dt, PEG_DOWN_MAT, fit_method, duration)
    top = np.column_stack([np.atleast_2d(holes), np.full(len(y), task.hole_top_z)])
    return Reference(m.t, m.s, m.p, m.pd, m.pdd, top, m.R_d), dmp


#: The task's own columns of ``epochs.csv``.
COLUMNS = ("max_contact_force_n", "peak_contact_force_10ms_n", "final_depth_mm")


def measure(ex) -> dict[str, np.ndarray]:
    """The task's columns of an :class:`cmpx.execution.Execution`, per simulation (B,).

    ``max_contact_force_n``: the tool's largest single-step contact force [N]
    (a 1 ms impact spike when the tip hits the hole's floor);
    ``peak_contact_force_10ms_n``: its largest 10 ms mean [N], what a
    force-torque sensor's ~100 Hz reading would show; ``final_depth_mm``: how
    far the tip ended below the hole's top [mm].
    """
    return {"max_contact_force_n": ex.max_contact_force,
            "peak_contact_force_10ms_n": ex.peak_contact_force,
            "final_depth_mm": ex.final_depth * 1e3}


def unreachable(robot: RobotConf, task: PegInHoleConf, model=None) -> list[tuple[int, str]]:
    """The selected holes the arm cannot work at, with the reason.

    A hole is bad when it is off the table, when the block collides with the
    arm at the start pose, or when the point above the hole or the bottom of
    the insertion has no inverse-kinematics solution (peg down, within the
    joint limits).

    Parameters
    ----------
    robot : RobotConf
        The config's ``robot`` section.
    task : PegInHoleConf
        Its ``task`` section (``holes``, ``only`` select the holes).
    model : mujoco.MjModel, optional
        The compiled scene of both; default compiled here.

    Returns
    -------
    list of (int, str)
        Index into ``task.holes`` and the reason; empty when all are fine.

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
    hole_body = hole_body_id(model)
    table = model.geom(TABLE_GEOM)
    lo = table.pos[:2] - table.size[:2]
    hi = table.pos[:2] + table.size[:2]
    t = task
    bad = []
    for k in t.only if t.only is not None else range(len(t.holes)):
        x, y = t.holes[k]
        if not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]):
            bad.append((k, f"({x}, {y}) is off the table (x {lo[0]:.2f}..{hi[0]:.2f}, "
                           f"y {lo[1]:.2f}..{hi[1]:.2f} m)"))
            continue
        set_hole(model, (x, y))
        mujoco.mj_resetDataKeyframe(model, data, model.key(START_KEY).id)
        mujoco.mj_forward(model, data)
        bodies = model.geom_bodyid[data.contact.geom[: data.ncon]] if data.ncon else []
        if np.any(np.asarray(bodies) == hole_body):
            bad.append((k, f"({x}, {y}): the hole block collides with the arm at the start pose"))
            continue
        for what, z in (("above the hole", t.hole_top_z + t.approach_height),
                        ("at the insertion depth", t.hole_top_z - t.insertion_depth)):
            if not solve_ik(model, [x, y, z]).converged:
                bad.append((k, f"({x}, {y}) is out of reach {what} (no IK solution with "
                               "the peg down within the joint limits)"))
                break
    return bad


def unreachable_holes(conf: CmpxConf, model=None) -> list[tuple[int, str]]:
    """:func:`unreachable` of a whole config's ``robot`` and ``task``."""
    return unreachable(conf.robot, conf.task, model)


def add_hole_block(spec: mujoco.MjSpec, task: PegInHoleConf, at=None) -> None:
    """The hole block on the table (:func:`cmpx.sim.hole.add_hole`), at hole ``at``
    ((x, y) [m]; None: :func:`cmpx.sim.hole.layout_centre`)."""
    add_hole(spec, task, layout_centre(task) if at is None else at)


#: The task as the learner finds it (``task.name: peg_in_hole``).
TASK = TaskModel(
    name="peg_in_hole", conf=PegInHoleConf, reference=hole_reference, orientation=peg_down,
    scene=TaskScene(add=add_hole_block, table_z=table_z, placed_body=HOLE_BODY,
                    place=hole_body_positions, depth_site=HOLE_TOP_SITE),
    demonstration=demonstration, columns=COLUMNS, measure=measure, unreachable=unreachable,
    gains=impedance_gains)
