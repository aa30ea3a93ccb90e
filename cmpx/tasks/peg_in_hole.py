"""The peg-in-hole task: the kinematics of each hole, computed (not learned).

From one start pose the peg tip makes a minimum-jerk Cartesian approach to a
point above the hole, then a straight vertical minimum-jerk insertion to depth,
then holds; the orientation is held peg-down throughout. Each hole's path is
encoded in a Cartesian position DMP (eqs 2-4) whose rollout is the desired
p_d, p_dot_d, p_ddot_d of eq 11 (the paper assumes the kinematics known).

Shapes: H holes, T steps of dt; positions in metres in the robot base frame.

The learner finds the task by ``task.name`` (:data:`TASK`,
:mod:`cmpx.task_model`); the loop follows its :class:`Reference`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from cmpx.config import CmpxConf, ConfigError, ControllerConf, TaskConf
from cmpx.control import ImpedanceGains
from cmpx.primitives import DMP
from cmpx.sim.hole import hole_body_id, set_hole
from cmpx.sim.ik import solve_ik
from cmpx.sim.scene import START_KEY, TABLE_GEOM, compile_scene
from cmpx.sim.tool import PEG_DOWN_MAT
from cmpx.task_model import TaskModel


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


def minimum_jerk(p0: np.ndarray, p1: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk interpolation from p0 to p1.

    Parameters
    ----------
    p0, p1 : ndarray, shape (..., 3)
        Start and end [m].
    tau : ndarray, shape (T,)
        Normalised times in [0, 1].

    Returns
    -------
    ndarray, shape (..., T, 3)
        The positions [m].
    """
    blend = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return p0[..., None, :] + (p1 - p0)[..., None, :] * blend[:, None]


def demonstration(task: TaskConf, holes: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated tip path of each hole.

    Approach (``t_approach``) from ``task.start`` to ``approach_height`` above
    the hole's top, insertion (``t_insert``) straight down to
    ``insertion_depth`` below it, hold (``t_hold``). Each segment is sampled on
    the common dt grid.

    Parameters
    ----------
    task : TaskConf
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


def hole_reference(task: TaskConf, holes: np.ndarray, dt: float,
                   fit_method: str = "lstsq",
                   duration: float | None = None) -> tuple[Reference, DMP]:
    """Fit one position DMP per hole (eqs 2-4) to its demonstration and integrate it.

    The batch least-squares fit is used by default: the insertion needs the
    desired path straight over the hole to a fraction of the 0.5 mm
    clearance, which it meets (the per-kernel LWR fit bends it by ~1 mm).

    At another ``duration`` the same DMP is integrated with its time
    constant scaled (tau of eqs 2-3 and the phase of eq 6): the same path in
    space, approach, insertion and hold all faster or slower by
    ``duration / task.nominal_duration``, and the phase runs from 1 to the
    same final value, so that a torque primitive over it (eq 12) keeps its
    kernels on the same parts of the movement.

    Parameters
    ----------
    task : TaskConf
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
    d = task.dmp
    dmp = DMP(n_kernels=d.n_kernels, alpha_z=d.alpha_z, beta_z=d.beta_z, alpha_s=d.alpha_s,
              method=fit_method)
    dmp.fit(t, y)
    if duration is None or float(duration) == task.nominal_duration:
        t_roll, p, pd, pdd = dmp.rollout(dt)
        s = dmp.kernels.phase(t_roll, dmp.duration_)
    else:
        # tau scales with the duration; the demonstration's own time constant
        # (its sampled length) times the ratio, so the nominal one is the fit's
        tau = dmp.duration_ * float(duration) / task.nominal_duration
        t_roll, p, pd, pdd = dmp.rollout(dt, duration=tau, v=tau)
        s = dmp.kernels.phase(t_roll, tau)
    top = np.column_stack([np.atleast_2d(holes), np.full(len(y), task.hole_top_z)])
    return Reference(t_roll, s, p, pd, pdd, top, PEG_DOWN_MAT.copy()), dmp


def impedance_gains(controller: ControllerConf) -> ImpedanceGains:
    """The gains of eq 11 from the config's ``controller`` section.

    Parameters
    ----------
    controller : ControllerConf

    Returns
    -------
    ImpedanceGains
    """
    return ImpedanceGains(kp_pos=controller.kp_pos, kp_rot=controller.kp_rot,
                          damping_ratio=controller.damping_ratio, ki=controller.ki,
                          kn=controller.kn)


def unreachable_holes(conf: CmpxConf, model=None) -> list[tuple[int, str]]:
    """The selected holes the arm cannot work at, with the reason.

    A hole is bad when it is off the table, when the block collides with the
    arm at the start pose, or when the point above the hole or the bottom of
    the insertion has no inverse-kinematics solution (peg down, within the
    joint limits).

    Parameters
    ----------
    conf : CmpxConf
        The config (``task.holes``, ``task.only`` select the holes).
    model : mujoco.MjModel, optional
        The compiled scene of ``conf``; default compiled here.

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
            model = compile_scene(conf.robot, conf.task)
        except RuntimeError as exc:  # the start pose has no IK solution
            raise ConfigError("task.start", str(exc)) from None
    data = mujoco.MjData(model)
    hole_body = hole_body_id(model)
    table = model.geom(TABLE_GEOM)
    lo = table.pos[:2] - table.size[:2]
    hi = table.pos[:2] + table.size[:2]
    t = conf.task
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


#: The task as the learner finds it (``task.name: peg_in_hole``).
TASK = TaskModel(name="peg_in_hole", reference=hole_reference, gains=impedance_gains)
