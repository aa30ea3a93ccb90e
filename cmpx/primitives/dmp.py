"""Discrete dynamic movement primitive of eqs 2-4 (positions only), multi-DOF and batched.

Per DOF (eqs 2, 3, 6)::

    v dz/dt = alpha_z (beta_z (g - y) - z) + f(s)
    v dy/dt = z
    v ds/dt = -alpha_s s

with the forcing term of eq 4, ``f(s) = s * sum_i w_i psi_i(s) / sum_i psi_i(s)``.

Substituting ``z = v dy/dt`` into eq 2 gives the fitting target of eq 7,
``f_t = v^2 ydd + alpha_z v yd - alpha_z beta_z (g - y)``. Because eq 4
multiplies the normalised-kernel blend by ``s``, the weights regress onto
``f_t / s``; ``s >= exp(-alpha_s)`` on the demonstration, so the division
is safe.

Shapes: ``D`` DOFs, ``N`` kernels, an optional leading batch shape ``B``
(one DMP per demonstration, fitted together). Lengths in metres (or
whatever unit the demonstration uses), times in seconds.

The forcing term is not scaled by ``g - y0`` (the paper's eq 2 has no such
factor): a goal change adds to the original trajectory the critically
damped step response of eqs 2-3 towards the new goal; the forcing term,
and so the learned shape, is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import PhaseKernels
from .regression import global_least_squares, recursive_update, weighted_least_squares

FIT_METHODS = ("recursive", "lwr", "lstsq")


@dataclass
class DMPState:
    """Integration state of a (batched) DMP run; arrays are updated in place by :meth:`DMP.step`.

    Attributes
    ----------
    y : ndarray, shape (..., D)
        Position [m].
    z : ndarray, shape (..., D)
        Temporally scaled velocity ``v dy/dt`` of eq 3 [m].
    s : ndarray, shape (...,)
        Phase of eq 6 (dimensionless).
    t : ndarray, shape (...,)
        Time since the start [s].
    goal : ndarray, shape (..., D)
        Goal ``g`` of eq 2 for this run [m].
    v : ndarray, shape (...,)
        Time constant ``v`` of eqs 2-3 and 6 for this run [s].
    """

    y: np.ndarray
    z: np.ndarray
    s: np.ndarray
    t: np.ndarray
    goal: np.ndarray
    v: np.ndarray


@dataclass
class Desired:
    """Desired values at one control step (the ``p_d`` terms of eqs 1, 11 and 15).

    Attributes
    ----------
    p : ndarray, shape (..., D)
        Desired position ``p_d`` [m].
    pd : ndarray, shape (..., D)
        Desired velocity ``dp_d/dt`` [m/s].
    pdd : ndarray, shape (..., D)
        Desired acceleration ``d2p_d/dt2`` [m/s^2].
    s : ndarray, shape (...,)
        The phase at which they were computed.
    """

    p: np.ndarray
    pd: np.ndarray
    pdd: np.ndarray
    s: np.ndarray


def forcing_term(weights, kernels: PhaseKernels, s):
    """Forcing term of eq 4, ``f(s) = s * sum_i w_i psi_i(s) / sum_i psi_i(s)``.

    Parameters
    ----------
    weights : ndarray, shape (..., D, N)
        Kernel weights ``w_i`` per DOF, in the unit of ``f`` ([m], as
        ``alpha_z beta_z (g - y)`` in eq 2).
    kernels : PhaseKernels
        Phase and kernels of eqs 5-6.
    s : ndarray, shape (...,)
        Phase, broadcast against the weights' batch shape.

    Returns
    -------
    f : ndarray, shape (..., D)
        Forcing term [m].
    """
    s = np.asarray(s, dtype=float)
    psi_n = kernels.normalized(s)
    return s[..., None] * (weights @ psi_n[..., None])[..., 0]


def dmp_derivatives(y, z, goal, v, forcing, alpha_z, beta_z):
    """Right-hand side of eqs 2-3.

    Parameters
    ----------
    y : ndarray, shape (..., D)
        Position [m].
    z : ndarray, shape (..., D)
        Scaled velocity ``v dy/dt`` [m].
    goal : ndarray, shape (..., D)
        Goal ``g`` [m].
    v : ndarray, shape (...,)
        Time constant [s].
    forcing : ndarray, shape (..., D)
        ``f(s)`` of eq 4 [m].
    alpha_z, beta_z : float
        Constants of eq 2.

    Returns
    -------
    yd : ndarray, shape (..., D)
        ``dy/dt`` [m/s].
    zd : ndarray, shape (..., D)
        ``dz/dt`` [m/s].
    """
    v_ = np.asarray(v)[..., None]
    zd = (alpha_z * (beta_z * (goal - y) - z) + forcing) / v_
    yd = z / v_
    return yd, zd


def _derivatives_of(t, y):
    """Velocity and acceleration of sampled positions y (..., T, D) by second-order differences."""
    yd = np.gradient(y, t, axis=-2, edge_order=2)
    ydd = np.gradient(yd, t, axis=-2, edge_order=2)
    return yd, ydd


class DMP:
    """Multi-DOF discrete DMP of eqs 2-4, with an optional leading batch axis.

    Parameters
    ----------
    n_kernels, alpha_s, width :
        Passed to :class:`PhaseKernels` (ignored when ``kernels`` is given).
    alpha_z : float
        Damping constant of eq 2 (> 0). Default 48.
    beta_z : float or None
        Stiffness constant of eq 2 (> 0); ``None`` gives ``alpha_z / 4``
        (critical damping).
    method : {"recursive", "lwr", "lstsq"}
        Default fitting method (default ``"lwr"``): ``"recursive"`` is eqs 8-10 with
        ``forgetting``; ``"lwr"`` one weighted least-squares fit per kernel
        (locally weighted regression, the lambda = 1 batch limit of eqs
        8-10); ``"lstsq"`` one least-squares fit of all kernels together.
    forgetting : float
        ``lambda`` of eq 9, in (0, 1]. Default 0.99 (the paper's). NB it is
        per sample: on a 1 kHz demonstration 0.99 remembers ~0.1 s, about
        a kernel's width in time, which lags the fit (see Notes of
        :meth:`fit`); 0.999 remembers ~1 s.
    n_passes : int
        Passes over the demonstration for ``"recursive"``. Weights and
        covariances carry over between passes.
    kernels : PhaseKernels or None
        Share a phase/kernel object with a torque primitive.

    Attributes
    ----------
    kernels : PhaseKernels
        The phase and kernels (eqs 5-6).
    weights_ : ndarray, shape (..., D, N)
        Kernel weights of eq 4 [m], set by :meth:`fit` (or directly).
    y0_ : ndarray, shape (..., D)
        Start of the demonstration [m] (after :meth:`fit`, as below).
    goal_ : ndarray, shape (..., D)
        End of the demonstration, the goal ``g`` [m].
    z0_ : ndarray, shape (..., D)
        Initial ``z = v dy/dt`` of the demonstration [m].
    duration_ : float
        ``v``, the demonstration's duration [s].

    Raises
    ------
    ValueError
        If a parameter is out of the range given above.
    """

    def __init__(self, n_kernels: int = 25, alpha_z: float = 48.0, beta_z: float | None = None,
                 alpha_s: float = 2.0, width: float | None = None, method: str = "lwr",
                 forgetting: float = 0.99, n_passes: int = 1,
                 kernels: PhaseKernels | None = None):
        if not np.isfinite(alpha_z) or alpha_z <= 0:
            raise ValueError(f"alpha_z must be > 0, got {alpha_z!r}")
        if beta_z is None:
            beta_z = alpha_z / 4.0
        if not np.isfinite(beta_z) or beta_z <= 0:
            raise ValueError(f"beta_z must be > 0, got {beta_z!r}")
        _check_method(method)
        _check_forgetting(forgetting)
        if int(n_passes) != n_passes or n_passes < 1:
            raise ValueError(f"n_passes must be an integer >= 1, got {n_passes!r}")
        self.kernels = kernels if kernels is not None else PhaseKernels(n_kernels, alpha_s, width)
        self.alpha_z = float(alpha_z)
        self.beta_z = float(beta_z)
        self.method = method
        self.forgetting = float(forgetting)
        self.n_passes = int(n_passes)

    # ------------------------------------------------------------------ fit
    def forcing_target(self, t, y, yd=None, ydd=None):
        """Target of eq 7, ``f_t = v^2 ydd + alpha_z v yd - alpha_z beta_z (g - y)``.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Sample times [s]; ``v = t[-1] - t[0]``.
        y : ndarray, shape (..., T, D)
            Demonstrated positions [m]; ``g = y[..., -1, :]``.
        yd, ydd : ndarray, shape (..., T, D), optional
            Demonstrated velocity [m/s] and acceleration [m/s^2]; default
            second-order finite differences of ``y``.

        Returns
        -------
        f_t : ndarray, shape (..., T, D)
            Target of eq 7 [m].
        s : ndarray, shape (T,)
            Phase at the samples (eq 6).
        """
        t, y = _check_demo(t, y)
        if yd is None or ydd is None:
            yd_fd, ydd_fd = _derivatives_of(t, y)
            yd = yd_fd if yd is None else np.asarray(yd, dtype=float)
            ydd = ydd_fd if ydd is None else np.asarray(ydd, dtype=float)
        v = t[-1] - t[0]
        g = y[..., -1:, :]
        f_t = v**2 * ydd + self.alpha_z * v * yd - self.alpha_z * self.beta_z * (g - y)
        s = self.kernels.phase(t - t[0], v)
        return f_t, s

    def fit(self, t, y, yd=None, ydd=None, method: str | None = None):
        """Fit the weights of eq 4 to a demonstration; returns ``self``.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Sample times [s], strictly increasing, T >= 3; the duration
            ``t[-1] - t[0]`` becomes ``v``.
        y : ndarray, shape (T, D) or (B, T, D)
            Demonstrated positions [m]; a leading batch shape fits one DMP
            per demonstration (all sharing ``t``).
        yd, ydd : ndarray, the shape of ``y``, optional
            Demonstrated velocity [m/s] / acceleration [m/s^2]; default
            finite differences.
        method : {"recursive", "lwr", "lstsq"} or None
            Overrides the constructor's ``method``.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            If ``method`` is unknown or ``t`` and ``y`` are not a valid
            demonstration.

        Notes
        -----
        ``"recursive"`` runs eqs 8-10 over the samples (target ``f_t / s``,
        residual ``e = f_t / s - w_i``, ``w = 0``, ``P = 1`` at start).
        With forgetting < 1 it weighs recent samples more, so each weight
        represents the forcing term slightly *after* its kernel's centre;
        ``"lwr"`` has no such lag. Measured on a 2 s, 0.3 m, 3-D
        minimum-jerk demonstration at 1 kHz (tests/test_dmp.py): RMS
        reproduction error 1.4 % of the amplitude at lambda = 0.99, 0.8 %
        at 0.995, 0.55 % at 0.999, 0.44 % for ``"lwr"``, 0.01 % for
        ``"lstsq"``. Because of the prior ``P = 1`` the exact
        solution of eqs 8-10 is, per kernel,
        ``w_i = sum_j l^(T-1-j) psi_ij x_j / (l^T + sum_j l^(T-1-j) psi_ij)``
        with ``x = f_t / s`` and ``l = lambda`` (T samples, all passes).
        """
        method = self.method if method is None else method
        _check_method(method)
        t, y = _check_demo(t, y)
        f_t, s = self.forcing_target(t, y, yd, ydd)
        target = f_t / s[:, None]
        if method == "lwr":
            w = weighted_least_squares(self.kernels.kernels(s), target)
        elif method == "lstsq":
            features = self.kernels.normalized(s) * s[:, None]
            w = global_least_squares(features, f_t)
        else:
            w = self._fit_recursive(s, target)
        self.weights_ = np.swapaxes(w, -1, -2).copy()
        self.y0_ = y[..., 0, :].copy()
        self.goal_ = y[..., -1, :].copy()
        if yd is None:
            yd = np.gradient(y, t, axis=-2, edge_order=2)
        yd0 = np.asarray(yd, dtype=float)[..., 0, :]
        self.duration_ = float(t[-1] - t[0])
        self.z0_ = self.duration_ * yd0
        return self

    def _fit_recursive(self, s, target):
        """Eqs 8-10 over the samples; target (..., T, D) -> weights (..., N, D)."""
        psi = self.kernels.kernels(s)
        shape = target.shape[:-2] + (self.kernels.n_kernels, target.shape[-1])
        w = np.zeros(shape)
        P = np.ones(shape)
        for _ in range(self.n_passes):
            for j in range(s.shape[0]):
                err = target[..., j, None, :] - w  # eq 10, per kernel
                recursive_update(w, P, psi[j], err, self.forgetting)
        return w

    # ------------------------------------------------------------ rollout
    @property
    def n_dims(self) -> int:
        """``D``, the number of DOFs of the fitted weights."""
        return self.weights_.shape[-2]

    def forcing_term(self, s):
        """Eq 4 with the fitted weights.

        Parameters
        ----------
        s : ndarray, shape (...,)
            Phase.

        Returns
        -------
        f : ndarray, shape (..., D)
            Forcing term [m].
        """
        return forcing_term(self.weights_, self.kernels, s)

    def start(self, y0=None, goal=None, v=None, z0=None) -> DMPState:
        """Initial state of a run (``s = 1``, ``t = 0``).

        Parameters
        ----------
        y0 : ndarray, shape (..., D), optional
            Start position [m]; default the demonstration's start.
        goal : ndarray, shape (..., D), optional
            Goal ``g`` [m]; default the demonstration's end. A new goal moves
            the end point and keeps the forcing term.
        v : float or ndarray, shape (...,), optional
            Time constant [s] (> 0); default the demonstration's duration.
            Larger is slower along the same path.
        z0 : ndarray, shape (..., D), optional
            Initial ``v dy/dt`` [m]; default the demonstration's (so a
            temporally scaled run keeps the same path).

        Returns
        -------
        DMPState
            With the broadcast batch shape of the DMP and the arguments.

        Raises
        ------
        RuntimeError
            If the DMP is not fitted.
        ValueError
            If a ``v`` is not > 0.

        Notes
        -----
        Any of the arguments may carry a batch shape larger than the DMP's
        (e.g. one DMP started towards 13 goals); everything broadcasts.
        """
        self._check_fitted()
        y0 = self.y0_ if y0 is None else np.asarray(y0, dtype=float)
        goal = self.goal_ if goal is None else np.asarray(goal, dtype=float)
        z0 = self.z0_ if z0 is None else np.asarray(z0, dtype=float)
        v = self.duration_ if v is None else v
        v = np.asarray(v, dtype=float)
        if np.any(v <= 0):
            raise ValueError(f"v must be > 0, got {v!r}")
        shape = np.broadcast_shapes(self.weights_.shape[:-1], y0.shape, goal.shape, z0.shape,
                                    v.shape + (1,))
        batch = shape[:-1]
        return DMPState(
            y=np.broadcast_to(y0, shape).astype(float),
            z=np.broadcast_to(z0, shape).astype(float),
            s=np.ones(batch),
            t=np.zeros(batch),
            goal=np.broadcast_to(goal, shape).astype(float),
            v=np.broadcast_to(v, batch).astype(float),
        )

    def step(self, state: DMPState, dt: float) -> Desired:
        """One control step: desired values at the current time, then advance ``state`` by ``dt``.

        Parameters
        ----------
        state : DMPState
            The run's state, from :meth:`start`; advanced in place.
        dt : float
            Control step [s].

        Returns
        -------
        Desired
            ``p = y`` [m], ``pd = z / v`` [m/s], ``pdd = (dz/dt) / v``
            [m/s^2] from eqs 2-3, and ``s``, at time ``state.t`` (before the
            step).

        Notes
        -----
        The state is integrated with explicit Euler for ``y`` and ``z`` (so
        ``p_{k+1} = p_k + pd_k dt`` and ``pd_{k+1} = pd_k + pdd_k dt``
        exactly, a consistent reference for the controller) and the exact
        exponential for ``s`` (eq 6), so ``s`` equals :meth:`PhaseKernels.phase`.
        """
        f = forcing_term(self.weights_, self.kernels, state.s)
        yd, zd = dmp_derivatives(state.y, state.z, state.goal, state.v, f,
                                 self.alpha_z, self.beta_z)
        out = Desired(p=state.y.copy(), pd=yd, pdd=zd / state.v[..., None], s=state.s.copy())
        state.y += yd * dt
        state.z += zd * dt
        state.s[...] = self.kernels.phase_step(state.s, dt, state.v)
        state.t += dt
        return out

    def rollout(self, dt: float, duration: float | None = None, goal=None, v=None, y0=None):
        """Integrate eqs 2-3 from ``t = 0`` to ``duration`` at step ``dt``.

        Parameters
        ----------
        dt : float
            Integration / sampling step [s].
        duration : float or None
            Length of the rollout [s]; default ``v`` (the run's time
            constant, i.e. the demonstration's duration, scaled if ``v``
            is given). Must be a scalar.
        goal, v, y0 :
            See :meth:`start`.

        Returns
        -------
        t : ndarray, shape (T,)
            Times [s], ``T = round(duration / dt) + 1`` samples including
            both ends.
        p, pd, pdd : ndarray, shape (T, D) or (B, T, D)
            Desired position [m], velocity [m/s] and acceleration [m/s^2].

        Raises
        ------
        ValueError
            If ``dt`` is not > 0, or ``duration`` is missing while ``v``
            differs across the batch.
        """
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        state = self.start(y0=y0, goal=goal, v=v)
        if duration is None:
            if state.v.size and not np.all(state.v == state.v.flat[0]):
                raise ValueError("duration must be given when v differs across the batch")
            duration = float(state.v.flat[0]) if state.v.size else self.duration_
        n = int(round(duration / dt)) + 1
        t = np.arange(n) * dt
        p, pd, pdd = (np.empty(state.y.shape[:-1] + (n, state.y.shape[-1])) for _ in range(3))
        for k in range(n):
            d = self.step(state, dt)
            p[..., k, :], pd[..., k, :], pdd[..., k, :] = d.p, d.pd, d.pdd
        return t, p, pd, pdd

    def _check_fitted(self):
        if not hasattr(self, "weights_"):
            raise RuntimeError("DMP is not fitted; call fit(t, y) first")


def _check_method(method):
    if method not in FIT_METHODS:
        raise ValueError(f"method must be one of {FIT_METHODS}, got {method!r}")


def _check_forgetting(forgetting):
    if not np.isfinite(forgetting) or not 0 < forgetting <= 1:
        raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")


def _check_demo(t, y):
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape[0] < 3:
        raise ValueError(f"t must have shape (T,) with T >= 3, got {t.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    if y.ndim < 2 or y.shape[-2] != t.shape[0]:
        raise ValueError(f"y must have shape (..., T, D) with T = {t.shape[0]}, got {y.shape}")
    return t, y
