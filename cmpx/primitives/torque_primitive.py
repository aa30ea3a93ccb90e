"""Torque primitive (TP) of eq 12, learned by the recursive regression of eqs 13-14 from eq 15.

A TP is the task-specific feed-forward joint torque ``tau_f(s)`` of a
compliant movement primitive, a normalised-kernel blend over the phase
shared with the DMP. Here one object holds ``B`` TPs (one per parallel
simulation), each over ``M`` joints:

* weights ``w``      (B, N, M) [Nm]
* covariances ``P``  (B, N, M), one per kernel and joint, dimensionless
  per unit kernel activation

Eq 13 is used as printed, ``w_i <- w_i + psi_i P_i epsilon`` with the
feedback error of eq 15 as the increment (the other reading, a residual
``tau_f + epsilon - w_i``, stalled when it was tried early on; no result of
it is kept in this repository).

Hold (eq 12): for ``s < s_eps`` the TP returns ``tau_f(s_eps)``. In the
hold :meth:`TorquePrimitive.update` changes nothing (neither ``w`` nor
``P``): the learned signal ends at ``s_eps``, and errors measured while
holding must not reshape the end of the movement, so the hold keeps
returning the learned ``tau_f(s_eps)``.
"""

from __future__ import annotations

import hashlib

import numpy as np

from .basis import PhaseKernels
from .regression import global_least_squares, recursive_update, weighted_least_squares

TP_FIT_METHODS = ("lstsq", "lwr")

#: What phase_features and gain_schedule computed for the last few executions,
#: by a hash of their inputs (the arrays are returned read-only and shared).
_CACHE: dict[tuple, tuple] = {}
_CACHE_SIZE = 8


def _remember(key: tuple, value: tuple) -> tuple:
    for a in value:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = value
    return value


def feedback_error(J, p_d, p, pd_dot, p_dot, alpha_t, beta_t, *, e_o=None, omega_e=None,
                   alpha_r=0.0, beta_r=0.0):
    """Feedback error of eq 15, ``epsilon = J^T (alpha_t (p_d - p) + beta_t (dp_d - dp))``.

    With ``e_o`` given, also the orientation channel (an extension, not in
    the paper): ``epsilon = J^T [alpha_t e_p + beta_t e_p_dot ; alpha_r e_o +
    beta_r omega_e]`` with the 6 x M geometric Jacobian, position rows first.

    Parameters
    ----------
    J : ndarray, shape (..., K, M)
        Task Jacobian (K = 3 for positions, 6 with orientations) [m/rad, 1];
        with ``e_o``, K = 6: rows 0-2 the linear, rows 3-5 the angular
        Jacobian (world axes).
    p_d, p : ndarray, shape (..., K)
        Desired and actual task-space position [m]. For 6-vectors with an
        orientation part, pass the pose error as ``p_d`` and zeros as ``p``
        (an orientation difference is not a plain subtraction). With ``e_o``,
        K = 3.
    pd_dot, p_dot : ndarray, shape (..., K)
        Desired and actual task-space velocity [m/s, rad/s].
    alpha_t, beta_t : float or ndarray broadcastable to (..., K)
        Update rates [N/m, N s/m] (paper: 20 and 20).
    e_o : ndarray, shape (..., 3), optional
        The orientation error of eq 11 (:class:`cmpx.control.impedance.OrientationError`,
        a rotation vector in world axes, desired relative to actual) [rad].
    omega_e : ndarray, shape (..., 3), optional
        The angular-velocity error, desired minus actual [rad/s] (with ``e_o``).
    alpha_r, beta_r : float or ndarray broadcastable to (..., 3)
        Its rates [Nm/rad, Nm s/rad] (with ``e_o``).

    Returns
    -------
    epsilon : ndarray, shape (..., M)
        Feedback error per joint [Nm].
    """
    wrench = alpha_t * (np.asarray(p_d) - p) + beta_t * (np.asarray(pd_dot) - p_dot)
    if e_o is not None:
        if omega_e is None:
            raise ValueError("e_o needs omega_e")
        wrench = np.concatenate([wrench, alpha_r * np.asarray(e_o) + beta_r * np.asarray(omega_e)],
                                axis=-1)
    return np.einsum("...km,...k->...m", J, wrench)


class TorquePrimitive:
    """``B`` torque primitives of eq 12 over ``M`` joints, learned by eqs 13-14.

    Parameters
    ----------
    n_kernels, alpha_s, width :
        Passed to :class:`PhaseKernels` (ignored when ``kernels`` is given).
    n_joints : int
        ``M``, number of joints (>= 1). Default 7 (LWR-4).
    batch_size : int
        ``B``, number of TPs (parallel simulations) (>= 1).
    forgetting : float
        ``lambda`` of eq 14, in (0, 1]. Default 0.995 (the paper's).
    s_eps : float or None
        Final phase of the learned movement (eq 12's ``s_epsilon``), in
        (0, 1]; ``None`` gives ``exp(-alpha_s)``, the phase at ``t = v``.
    kernels : PhaseKernels or None
        Share the phase/kernels of the DMP.
    max_covariance : float or None
        NOT in the paper; ``None`` (default) is eqs 13-14 as printed. A
        float caps every ``P_{i,j}`` after each update. Why: with
        ``lambda < 1`` a kernel that becomes active late in an epoch has
        had its ``P`` grow by ``1 / lambda`` per step since the reset
        (0.995^-1900 ~ 1.4e4 for the last kernel of a 2 s, 1 kHz epoch),
        so it takes near-unit gain on errors it barely influences
        (covariance windup). In a perfect-plant test the epoch-to-epoch
        map of the literal rule then has spectral radius > 1 (the error
        falls for a few epochs, then creeps up: variant ``uncapped_b20`` in
        results/deviations/deviations.csv); ``max_covariance=1`` (the start
        value) makes it < 1.

    Attributes
    ----------
    weights : ndarray, shape (B, N, M)
        Weights ``w_{i,j}`` of eq 12 [Nm]; settable (broadcast), e.g. an
        initial TP from the database. Starts at 0.
    covariance : ndarray, shape (B, N, M)
        Covariances ``P_{i,j}`` of eq 14; starts at 1, see
        :meth:`reset_covariance`.

    Raises
    ------
    ValueError
        If a parameter is out of the range given above.
    """

    def __init__(self, n_kernels: int = 25, n_joints: int = 7, batch_size: int = 1,
                 alpha_s: float = 2.0, width: float | None = None, forgetting: float = 0.995,
                 s_eps: float | None = None, kernels: PhaseKernels | None = None,
                 max_covariance: float | None = None):
        if int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f"n_joints must be an integer >= 1, got {n_joints!r}")
        if int(batch_size) != batch_size or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if not np.isfinite(forgetting) or not 0 < forgetting <= 1:
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.kernels = kernels if kernels is not None else PhaseKernels(n_kernels, alpha_s, width)
        if s_eps is None:
            s_eps = self.kernels.final_phase
        if not np.isfinite(s_eps) or not 0 < s_eps <= 1:
            raise ValueError(f"s_eps must be in (0, 1], got {s_eps!r}")
        if max_covariance is not None and (not np.isfinite(max_covariance) or max_covariance <= 0):
            raise ValueError(f"max_covariance must be > 0 (or None), got {max_covariance!r}")
        self.max_covariance = None if max_covariance is None else float(max_covariance)
        self.n_joints = int(n_joints)
        self.batch_size = int(batch_size)
        self.forgetting = float(forgetting)
        self.s_eps = float(s_eps)
        shape = (self.batch_size, self.kernels.n_kernels, self.n_joints)
        self._w = np.zeros(shape)
        self._P = np.ones(shape)

    @property
    def n_kernels(self) -> int:
        """``N``, the number of kernels."""
        return self.kernels.n_kernels

    @property
    def weights(self) -> np.ndarray:
        """Weights ``w_{i,j}`` of eq 12, shape (B, N, M) [Nm] (the array itself, not a copy)."""
        return self._w

    @weights.setter
    def weights(self, value):
        value = np.asarray(value, dtype=float)
        try:
            self._w[...] = value
        except ValueError:
            msg = f"weights must broadcast to {self._w.shape}, got {value.shape}"
            raise ValueError(msg) from None

    @property
    def covariance(self) -> np.ndarray:
        """Covariances ``P_{i,j}`` of eq 14, shape (B, N, M) (the array itself)."""
        return self._P

    @covariance.setter
    def covariance(self, value):
        self._P[...] = value

    def reset_covariance(self, value: float = 1.0):
        """Set every ``P_{i,j}`` of eq 14 to ``value`` (the paper's start value 1).

        Parameters
        ----------
        value : float
            The new covariance.

        Notes
        -----
        Call at the start of every epoch: while a kernel is inactive its
        ``P`` grows by ``1 / lambda`` per step, and without a reset its
        gain jumps when it becomes active in the next epoch, and the error
        drifts and, at low stiffness, diverges.
        """
        self._P[...] = value

    def _held_phase(self, s):
        return np.maximum(np.asarray(s, dtype=float), self.s_eps)

    def predict(self, s):
        """Feed-forward torque ``tau_f(s)`` of eq 12, including the hold.

        Parameters
        ----------
        s : float or ndarray, shape (B,)
            Phase of each simulation. For ``s < s_eps`` the value at
            ``s_eps`` is returned (bit-identical to ``predict(s_eps)``).

        Returns
        -------
        tau_f : ndarray, shape (B, M)
            Feed-forward joint torque [Nm].
        """
        psi_n = self.kernels.normalized(self._held_phase(s))
        return (psi_n[..., None, :] @ self._w)[..., 0, :]

    def update(self, s, error):
        """One step of eqs 13-14 with the feedback error ``epsilon`` of eq 15, in place.

        ``P <- P / (lambda + psi P)`` (eq 14), then ``w <- w + psi P epsilon``
        (eq 13, with the new ``P``), per kernel ``i`` and joint ``j``; the
        same ``epsilon_j`` drives every kernel of joint ``j``, weighted by
        that kernel's activation ``psi_i(s)`` (eq 5, not normalised).

        Simulations in the hold (``s < s_eps``) are not updated at all.

        Parameters
        ----------
        s : float or ndarray, shape (B,)
            Phase at this step.
        error : ndarray, shape (B, M) or (M,)
            Feedback error of eq 15 [Nm], e.g. from :func:`feedback_error`.
        """
        s = np.asarray(s, dtype=float)
        active = s >= self.s_eps
        psi = np.where(active[..., None], self.kernels.kernels(s), 0.0)
        # lambda = 1 with psi = 0 leaves P (and w) exactly as they are.
        forgetting = np.where(active, self.forgetting, 1.0)[..., None, None]
        err = np.asarray(error, dtype=float)[..., None, :]
        recursive_update(self._w, self._P, psi, err, forgetting, self.max_covariance)

    def phase_features(self, s):
        """What :meth:`predict` and :meth:`update` compute from the phase alone.

        For phases ``s`` shared by the whole batch, e.g. every step of an
        execution at once (a control loop then evaluates no kernel). The
        arrays are read-only and remembered for the next call with the same
        phases.

        Parameters
        ----------
        s : float or ndarray, shape (T,)
            Phases.

        Returns
        -------
        psi_n : ndarray, shape (T, N)
            Normalised kernels at the held phase (eq 12), for :meth:`predict_from`.
        psi : ndarray, shape (T, N)
            Kernels of eq 5, 0 in the hold, for :meth:`update_from`.
        active : ndarray of bool, shape (T,)
            ``s >= s_eps``: not in the hold.
        """
        s = np.asarray(s, dtype=float)
        k = self.kernels
        key = ("features", k.centers.tobytes(), k.widths.tobytes(), self.s_eps, s.shape,
               hashlib.blake2b(s.tobytes(), digest_size=16).digest())
        if key in _CACHE:  # every epoch of a run has the same phases
            return _CACHE[key]
        active = s >= self.s_eps
        psi = np.where(active[..., None], self.kernels.kernels(s), 0.0)
        return _remember(key, (self.kernels.normalized(self._held_phase(s)), psi, active))

    def predict_from(self, psi_n, out=None):
        """:meth:`predict` from the normalised kernels of one phase shared by the batch.

        Parameters
        ----------
        psi_n : ndarray, shape (N,)
            A row of :meth:`phase_features`' ``psi_n``.
        out : ndarray, shape (B, 1, M), optional
            Array to write into.

        Returns
        -------
        tau_f : ndarray, shape (B, M)
            Feed-forward joint torque of eq 12 [Nm] (a view of ``out`` if given).
        """
        return np.matmul(psi_n[None, :], self._w, out=out)[:, 0, :]

    def update_from(self, psi, active, error, work=None):
        """:meth:`update` (eqs 13-14) at one phase shared by the batch, in place.

        The same arithmetic as :meth:`update` (bit-identical). In the hold
        (``active`` false) nothing changes, as in :meth:`update`.

        Parameters
        ----------
        psi : ndarray, shape (N,)
            Kernels of eq 5 at this phase (a row of :meth:`phase_features`).
        active : bool
            Not in the hold (the same row's ``active``).
        error : ndarray, shape (B, M)
            Feedback error of eq 15 [Nm].
        work : ndarray, shape (B, N, M), optional
            Scratch array.
        """
        if not active:
            return
        psi_ = psi[:, None]
        if work is None:
            work = np.empty_like(self._P)
        P, err = self._P, np.asarray(error, dtype=float)[:, None, :]
        # recursive_update with lambda = forgetting: P /= lambda + psi P ...
        np.multiply(psi_, P, out=work)
        work += self.forgetting
        P /= work
        if self.max_covariance is not None:
            np.minimum(P, self.max_covariance, out=P)
        # ... then w += psi P err with the new P.
        np.multiply(psi_, P, out=work)
        work *= err
        self._w += work

    def gain_schedule(self, psi, active):
        """Eq 14 run ahead for a whole execution, when it can be.

        The covariance does not depend on the errors, so if each kernel's
        ``P`` is the same for every TP and joint (as after
        :meth:`reset_covariance`), the gains ``psi_i P_i`` of eq 13 at every
        step are one (T, N) table.

        Parameters
        ----------
        psi : ndarray, shape (T, N)
            Kernels of eq 5 for the T steps, from :meth:`phase_features`.
        active : ndarray of bool, shape (T,)
            Not in the hold, from :meth:`phase_features`.

        Returns
        -------
        None or tuple
            None if ``P`` is not uniform over the batch and joints; else
            ``(gains, final)``: ``gains`` (T, N), ``psi_i(s_t) P_i(t+1)``
            (0 in the hold), for :meth:`update_from_gain`, and ``final``
            (N,), the covariance after the last step, for
            :meth:`set_covariance_after`. Read-only, remembered for the
            next call with the same inputs.

        Notes
        -----
        The arithmetic is that of :meth:`update`, element for element, so the
        weights come out bit-identical.
        """
        P0 = self._P[:1, :, :1]
        if not np.array_equal(np.broadcast_to(P0, self._P.shape), self._P):
            return None
        # the same for every epoch that starts from the same P (reset_covariance)
        key = ("schedule", self.forgetting, self.max_covariance, P0.tobytes(), psi.shape,
               hashlib.blake2b(psi.tobytes(), digest_size=16).digest(),
               hashlib.blake2b(np.asarray(active).tobytes(), digest_size=16).digest())
        if key in _CACHE:
            return _CACHE[key]
        P = P0[0, :, 0].copy()
        gains = np.zeros((len(active), self.n_kernels))
        lam, cap = self.forgetting, self.max_covariance
        for t in np.flatnonzero(active):
            psi_t = psi[t]
            P /= lam + psi_t * P
            if cap is not None:
                np.minimum(P, cap, out=P)
            np.multiply(psi_t, P, out=gains[t])
        return _remember(key, (gains, P))

    def update_from_gain(self, gain, error, work=None):
        """Eq 13 with the covariance of eq 14 run ahead: ``w += gain_i epsilon``, in place.

        ``P`` is left for :meth:`set_covariance_after`.

        Parameters
        ----------
        gain : ndarray, shape (N,)
            A row of :meth:`gain_schedule`'s ``gains``.
        error : ndarray, shape (B, M)
            Feedback error of eq 15 [Nm].
        work : ndarray, shape (B, N, M), optional
            Scratch array.
        """
        err = np.asarray(error, dtype=float)[:, None, :]
        if work is None:
            work = np.empty_like(self._w)
        np.multiply(gain[:, None], err, out=work)
        self._w += work

    def set_covariance_after(self, final):
        """Set ``P`` of every TP and joint to the covariance at the end of the execution.

        Parameters
        ----------
        final : ndarray, shape (N,)
            The covariance :meth:`gain_schedule` computed for the last step.
        """
        self._P[...] = np.asarray(final)[None, :, None]

    def fit(self, s, tau, method: str = "lstsq", ridge: float = 1e-10):
        """Batch fit of the weights to a known torque profile; returns ``self``.

        Only samples with ``s >= s_eps`` are used (the rest is the hold).
        Leaves the covariance untouched.

        Parameters
        ----------
        s : ndarray, shape (T,)
            Phase of the samples.
        tau : ndarray, shape (T, M) or (B, T, M)
            Torques [Nm]; (T, M) is used for every one of the ``B`` TPs.
        method : {"lstsq", "lwr"}
            ``"lstsq"``: one least-squares fit of all kernels through the
            normalised kernels of eq 12, so ``predict`` reproduces ``tau``;
            ``"lwr"``: one weighted least-squares fit per kernel (a local
            average; smooths the profile).
        ridge : float
            Relative ridge of ``"lstsq"`` (see :func:`global_least_squares`).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            If ``method`` is unknown, the shapes do not match, or fewer than
            2 samples have ``s >= s_eps``.
        """
        if method not in TP_FIT_METHODS:
            raise ValueError(f"method must be one of {TP_FIT_METHODS}, got {method!r}")
        s = np.asarray(s, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if s.ndim != 1 or tau.ndim not in (2, 3) or tau.shape[-2] != s.shape[0]:
            raise ValueError(
                f"s must be (T,) and tau (T, M) or (B, T, M); got {s.shape}, {tau.shape}")
        if tau.shape[-1] != self.n_joints:
            raise ValueError(f"tau must have {self.n_joints} joints, got {tau.shape[-1]}")
        keep = s >= self.s_eps
        if keep.sum() < 2:
            raise ValueError("s must have at least 2 samples with s >= s_eps")
        s, tau = s[keep], tau[..., keep, :]
        if method == "lstsq":
            w = global_least_squares(self.kernels.normalized(s), tau, ridge=ridge)
        else:
            w = weighted_least_squares(self.kernels.kernels(s), tau)
        self.weights = w
        return self
