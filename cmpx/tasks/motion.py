"""The desired motion a task's instances follow: demonstrated paths, one Cartesian DMP each.

What every task that encodes its kinematics in a position DMP (eqs 2-4)
shares, so that a task's own module says only where its instances go:

* :func:`minimum_jerk` -- a minimum-jerk segment between two points, the
  demonstrations' building block;
* :func:`dmp_motion` -- the demonstration of every instance fitted in one DMP
  each and integrated, at the task's nominal duration or at another one (the
  time constant scaled);
* :class:`Motion` -- the rollout as the 1 kHz loop follows it (a
  :class:`cmpx.execution.DesiredMotion`), the task's orientation target
  included.

Shapes: H instances, T steps of dt; positions in metres in the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cmpx.primitives import DMP


@dataclass
class Motion:
    """The desired motion of H simulations (a :class:`cmpx.execution.DesiredMotion`).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time [s].
    s : ndarray, shape (T,)
        The shared phase of eq 6.
    p, pd, pdd : ndarray, shape (H, T, 3)
        Desired tip position [m], velocity [m/s], acceleration [m/s^2] (eq 11).
    R_d : ndarray, shape (3, 3)
        The desired tip orientation, held throughout (the task's
        :attr:`cmpx.task_model.TaskModel.orientation`).
    """

    t: np.ndarray
    s: np.ndarray
    p: np.ndarray
    pd: np.ndarray
    pdd: np.ndarray
    R_d: np.ndarray

    @property
    def n_steps(self) -> int:
        """T, the steps of one execution."""
        return len(self.t)

    def take(self, index) -> Motion:
        """The motion of some instances only (``index`` into the H axis)."""
        return Motion(self.t, self.s, self.p[index], self.pd[index], self.pdd[index], self.R_d)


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


def dmp_motion(task, t: np.ndarray, y: np.ndarray, dt: float, R_d: np.ndarray,
               fit_method: str = "lstsq", duration: float | None = None
               ) -> tuple[Motion, DMP]:
    """Fit one position DMP per instance (eqs 2-4) to its demonstration and integrate it.

    At another ``duration`` the same DMP is integrated with its time
    constant scaled (tau of eqs 2-3 and the phase of eq 6): the same path in
    space, every part of it faster or slower by ``duration /
    task.nominal_duration``, and the phase runs from 1 to the same final
    value, so that a torque primitive over it (eq 12) keeps its kernels on
    the same parts of the movement.

    Parameters
    ----------
    task : TaskConf
        The config's ``task`` section: its ``dmp`` and ``nominal_duration``.
    t : ndarray, shape (T0,)
        The demonstration's time [s], on the dt grid.
    y : ndarray, shape (H, T0, 3)
        The demonstrated tip path of each instance [m].
    dt : float
        Time step [s].
    R_d : ndarray, shape (3, 3)
        The orientation target the motion carries.
    fit_method : str
        The DMP's fit (:class:`cmpx.primitives.DMP`).
    duration : float, optional
        The movement's total [s]; default (or equal to) the nominal one, the
        demonstration's own.

    Returns
    -------
    motion : Motion
        The rollout, H instances, ``round(duration / dt) + 1`` steps.
    dmp : DMP
        The fitted DMP (at the demonstration's time constant), whose
        ``weights_`` (H, 3, N) are w_q of eq 22.
    """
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
    return Motion(t_roll, s, p, pd, pdd, np.array(R_d, dtype=float)), dmp
