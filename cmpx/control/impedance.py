"""The compliant controller of eq 11, vectorised over a batch of simulations.

    tau_u = J^T (K_p e + K_d e_dot + K_i e_ddot) + N K_n q_dot_n + tau_f

with J the 6 x n task Jacobian (position rows first, then orientation), e the
task-space error (position [m] and orientation [rad]), N the dynamically
consistent null-space projector of the paper's ref [42] (Khatib),

    N = I - J^T Jbar^T,   Jbar = M^-1 J^T Lambda,   Lambda = (J M^-1 J^T)^-1,

and q_dot_n = -q_dot: the null-space term damps the self-motion of the
redundant arm (the paper writes K_n q_dot_n; with K_n a positive damping the
torque opposes the velocity). K_d is chosen per step as the critically damped
gain for the task-space inertia Lambda (damping ratio zeta, see
:func:`critical_damping`); for a scalar inertia m it is 2 zeta sqrt(m k).

Pure numpy over the leading batch axis B; no Python loop over simulations or
joints. Shapes: J (B, 6, n), M (B, n, n), errors (B, 6), q_dot and tau (B, n).

:func:`impedance_torque` is called at 1 kHz, so it evaluates eq 11 in few
numpy calls, without forming N, K_d or Lambda (see its docstring for the
algebra); :func:`task_inertia`, :func:`null_space_projector` and
:func:`critical_damping` compute the matrices themselves, as written above.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

try:  # numpy's own batched LAPACK gufuncs, without the wrappers' per-call checks
    from numpy.linalg import _umath_linalg

    def _cholesky(a: np.ndarray, out: np.ndarray) -> np.ndarray:
        return _umath_linalg.cholesky_lo(a, signature="d->d", out=out)

    def _eigh(a: np.ndarray, out: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return _umath_linalg.eigh_lo(a, signature="d->dd", out=out)

    _cholesky(np.eye(2)[None], np.zeros((1, 2, 2)))
    _eigh(np.eye(2)[None], (np.zeros((1, 2)), np.zeros((1, 2, 2))))
except Exception:  # another numpy: the public functions (the same LAPACK calls)

    def _cholesky(a: np.ndarray, out: np.ndarray) -> np.ndarray:
        out[...] = np.linalg.cholesky(a)
        return out

    def _eigh(a: np.ndarray, out: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        w, v = np.linalg.eigh(a)
        out[0][...], out[1][...] = w, v
        return out


@dataclass(frozen=True)
class ImpedanceGains:
    """Constant gains of the impedance law of eq 11.

    Parameters
    ----------
    kp_pos : float
        Translational stiffness, the position diagonal of ``K_p`` [N/m] (> 0).
    kp_rot : float
        Rotational stiffness, the orientation diagonal of ``K_p`` [Nm/rad] (> 0).
    damping_ratio : float
        Damping ratio ``zeta`` of every task-space mode (> 0; 1 is critical):
        ``K_d`` is not a constant but follows from ``K_p`` and the task-space
        inertia at every step (:func:`critical_damping`).
    ki : float
        Acceleration-error gain ``K_i`` of eq 11 [kg] (>= 0; 0 skips the term).
    kn : float
        Null-space damping ``K_n`` of eq 11 [Nm s/rad] (>= 0).

    Raises
    ------
    ValueError
        If a stiffness or the damping ratio is not > 0, or ``ki`` or ``kn`` is
        negative.
    """

    kp_pos: float
    kp_rot: float
    damping_ratio: float = 1.0
    ki: float = 0.0
    kn: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp_pos", "kp_rot", "damping_ratio"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("ki", "kn"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def stiffness(self) -> np.ndarray:
        """Diagonal of ``K_p``, shape (6,): [N/m] x 3 then [Nm/rad] x 3."""
        return np.array([self.kp_pos] * 3 + [self.kp_rot] * 3)


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector taking ``R`` to ``R_d`` (world frame): the orientation part of eq 11's ``e``.

    Parameters
    ----------
    R_d : ndarray, shape (B, 3, 3) or broadcastable
        Desired orientation (rotation matrices).
    R : ndarray, shape (B, 3, 3) or broadcastable
        Actual orientation.

    Returns
    -------
    ndarray, shape (B, 3)
        Rotation vector [rad], norm in [0, pi].

    Notes
    -----
    The log map of ``R_d R^T`` is used rather than the small-angle
    cross-product form, so a large error is not under-reported.
    """
    E = np.matmul(R_d, np.swapaxes(R, -1, -2))
    vee = 0.5 * np.stack(
        [E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]],
        axis=-1,
    )
    sin = np.linalg.norm(vee, axis=-1)
    cos = 0.5 * (np.trace(E, axis1=-2, axis2=-1) - 1.0)
    angle = np.arctan2(sin, cos)
    # angle / sin -> 1 as the error vanishes; avoid 0/0 there.
    scale = np.where(sin > 1e-12, angle / np.maximum(sin, 1e-12), 1.0)
    return vee * scale[..., None]


class OrientationError:
    """:func:`orientation_error` against a fixed ``R_d``, in few numpy calls (for a control loop).

    Parameters
    ----------
    R_d : ndarray, shape (3, 3)
        The desired orientation, fixed for the object's life.

    Raises
    ------
    ValueError
        If ``R_d`` is not (3, 3).

    Notes
    -----
    ``E = R_d R^T`` is linear in ``R``, and so are the vee of E's skew part
    and its trace: one matmul of the flattened ``R`` (B, 9) with a (9, 4) map
    gives both. For a signed permutation ``R_d`` (the peg-down orientation)
    every entry of the map is 0 or +-0.5 (vee) or +-1 (trace), so the vee is
    bit-identical to :func:`orientation_error`'s and the trace differs at
    most by the order of its three-term sum.
    """

    def __init__(self, R_d: np.ndarray):
        R_d = np.asarray(R_d, dtype=float)
        if R_d.shape != (3, 3):
            raise ValueError(f"R_d must be (3, 3), got {R_d.shape}")
        # E[i, k] = sum_j R_d[i, j] R[k, j]: its coefficient on each entry of R
        dE = np.zeros((3, 3, 3, 3))
        for i in range(3):
            for k in range(3):
                dE[i, k, k, :] = R_d[i, :]
        dE = dE.reshape(3, 3, 9)
        # the vee and half the trace (so that cos = that - 0.5, exactly 0.5 (tr - 1))
        cols = [0.5 * (dE[2, 1] - dE[1, 2]), 0.5 * (dE[0, 2] - dE[2, 0]),
                0.5 * (dE[1, 0] - dE[0, 1]), 0.5 * (dE[0, 0] + dE[1, 1] + dE[2, 2])]
        self._map = np.stack(cols, axis=1)  # (9, 4)
        self._map.flags.writeable = False

    @property
    def map(self) -> np.ndarray:
        """The linear map of the flattened ``R`` onto (vee, half the trace).

        Returns
        -------
        ndarray, shape (9, 4)
            Read-only; the native loop (:mod:`cmpx.native`) evaluates the
            same map.
        """
        return self._map

    def __call__(self, R: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Rotation vector taking ``R`` to ``R_d``.

        Parameters
        ----------
        R : ndarray, shape (B, 3, 3)
            Actual orientation.
        out : ndarray, shape (B, 3), optional
            Array to write the result into.

        Returns
        -------
        ndarray, shape (B, 3)
            Rotation vector [rad] (``out`` if given).
        """
        R = np.asarray(R)
        # (..., 1, 9) @ (9, 4): one vector-matrix product per rotation, so a
        # rotation's result does not depend on how many are stacked with it
        vt = np.matmul(R.reshape(*R.shape[:-2], 1, 9), self._map)[..., 0, :]
        vee = vt[..., :3]
        sin = np.sqrt(np.add.reduce(vee * vee, axis=-1))
        angle = np.arctan2(sin, vt[..., 3] - 0.5)
        # angle / sin -> 1 as the error vanishes; avoid 0/0 there.
        if sin.size and sin.min() > 1e-12:
            scale = np.divide(angle, sin, out=angle)
        else:
            scale = np.ones_like(sin)
            np.divide(angle, sin, out=scale, where=sin > 1e-12)
        return np.multiply(vee, scale[..., None], out=out)


def task_inertia(J: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Task-space inertia ``Lambda = (J M^-1 J^T)^-1`` of the null-space projector of eq 11.

    Parameters
    ----------
    J : ndarray, shape (B, 6, n)
        Task Jacobian, position rows first ([m/rad] in the position rows,
        dimensionless in the orientation rows).
    M : ndarray, shape (B, n, n)
        Joint-space inertia [kg m^2].

    Returns
    -------
    Lambda : ndarray, shape (B, 6, 6)
        Task-space inertia ([kg] in the position block).
    Minv_Jt : ndarray, shape (B, n, 6)
        ``M^-1 J^T``, reused by :func:`null_space_projector`.
    """
    Minv_Jt = np.linalg.solve(M, np.swapaxes(J, -1, -2))
    Lambda = np.linalg.inv(np.matmul(J, Minv_Jt))
    return Lambda, Minv_Jt


def null_space_projector(J: np.ndarray, Lambda: np.ndarray, Minv_Jt: np.ndarray) -> np.ndarray:
    """Dynamically consistent torque projector ``N = I - J^T Jbar^T`` of eq 11.

    Parameters
    ----------
    J : ndarray, shape (B, 6, n)
        Task Jacobian.
    Lambda : ndarray, shape (B, 6, 6)
        Task-space inertia, from :func:`task_inertia`.
    Minv_Jt : ndarray, shape (B, n, 6)
        ``M^-1 J^T``, from :func:`task_inertia`.

    Returns
    -------
    N : ndarray, shape (B, n, n)
        Dimensionless. A torque ``N tau`` produces no task-space
        acceleration: ``J M^-1 N = 0``.
    """
    Jbar = np.matmul(Minv_Jt, Lambda)  # (B, n, 6)
    n = J.shape[-1]
    return np.eye(n) - np.matmul(np.swapaxes(J, -1, -2), np.swapaxes(Jbar, -1, -2))


def critical_damping(Lambda: np.ndarray, stiffness: np.ndarray, zeta: float) -> np.ndarray:
    """Damping ``K_d`` of eq 11 for a damping ratio ``zeta`` of every task-space mode.

    Parameters
    ----------
    Lambda : ndarray, shape (B, 6, 6)
        Task-space inertia, from :func:`task_inertia`.
    stiffness : ndarray, shape (6,)
        Diagonal of ``K_p`` [N/m, Nm/rad] (:attr:`ImpedanceGains.stiffness`).
    zeta : float
        Damping ratio (1: critical).

    Returns
    -------
    K_d : ndarray, shape (B, 6, 6)
        Symmetric positive definite [N s/m, Nm s/rad].

    Notes
    -----
    Double diagonalisation (Albu-Schaeffer et al. 2003): with
    ``Lambda = L L^T`` and ``L^-1 K L^-T = U diag(omega^2) U^T``, ``Q = L U``
    gives ``Lambda = Q Q^T`` and ``K = Q diag(omega^2) Q^T``, and each of the
    six decoupled modes gets ``2 zeta omega``:
    ``K_d = Q diag(2 zeta omega) Q^T``. For ``Lambda = m I`` and ``K = k I``
    this is ``2 zeta sqrt(m k) I``.
    """
    L = np.linalg.cholesky(0.5 * (Lambda + np.swapaxes(Lambda, -1, -2)))
    Linv = np.linalg.inv(L)
    A = np.matmul(Linv * stiffness[None, :], np.swapaxes(Linv, -1, -2))
    omega2, U = np.linalg.eigh(A)
    Q = np.matmul(L, U)
    modal = 2.0 * zeta * np.sqrt(np.maximum(omega2, 0.0))
    return np.matmul(Q * modal[..., None, :], np.swapaxes(Q, -1, -2))


@dataclass
class ControlOutput:
    """One step of eq 11 over the batch.

    Attributes
    ----------
    tau_u : ndarray, shape (B, n)
        The saturated joint torque sent to the motors [Nm].
    tau_task : ndarray, shape (B, n)
        Its task-space part ``J^T (K_p e + K_d e_dot + K_i e_ddot)`` before
        saturation [Nm].
    tau_null : ndarray, shape (B, n)
        Its null-space part ``N K_n q_dot_n`` before saturation [Nm].
    saturated : ndarray of bool, shape (B, n)
        Which joints hit their torque limit this step.
    """

    tau_u: np.ndarray
    tau_task: np.ndarray
    tau_null: np.ndarray
    saturated: np.ndarray


#: The lower-right block of the augmented matrix of :func:`impedance_torque`:
#: far above any J M^-1 J^T, so the Cholesky factorisation never fails there,
#: and small enough that no square or product of its factors over- or underflows.
_AUGMENT = 1e150


class ImpedanceWork:
    """Work arrays of :func:`impedance_torque` for one batch shape.

    Allocated once and reused by every call that is given them (a control
    loop), so the 1 kHz loop allocates nothing. The :class:`ControlOutput`
    of such a call is made of these arrays: the next call overwrites it.

    Parameters
    ----------
    batch_shape : tuple of int
        The leading batch shape, ``(B,)`` for a batch of B simulations.
    n : int
        Number of joints.
    """

    def __init__(self, batch_shape: tuple[int, ...], n: int):
        self.batch_shape, self.n = tuple(batch_shape), int(n)
        b = self.batch_shape
        self.augmented = np.zeros(b + (2 * n, 2 * n))
        self.augmented[..., n:, n:] = _AUGMENT * np.eye(n)
        self.factor = np.zeros(b + (2 * n, 2 * n))
        self.P = np.zeros(b + (6, n))
        self.mu, self.W = np.zeros(b + (6,)), np.zeros(b + (6, 6))
        self.Y = np.zeros(b + (6, 2))
        self.Z = np.zeros(b + (6, 2))
        self.scale = np.zeros(b + (6, 2))
        self.V = np.zeros(b + (6, 2))
        self.T = np.zeros(b + (n, 2))
        self.force = np.zeros(b + (6,))
        self.tau_null = np.zeros(b + (n,))
        self.tau = np.zeros(b + (n,))
        self.tau_u = np.zeros(b + (n,))
        self.abs_tau = np.zeros(b + (n,))
        self.saturated = np.zeros(b + (n,), dtype=bool)
        # views, made once
        A, X = self.augmented, self.factor[..., n:, :n]
        self.A_M, self.A_SJ = A[..., :n, :n], A[..., n:n + 6, :n]
        self.A_q_dot = A[..., 2 * n - 1, :n]
        self.X_SJ, self.Xt = X[..., :6, :], np.swapaxes(X, -1, -2)
        self.C, self.SJMq = self.P[..., :6], self.P[..., 6]
        self.Wt, self.eigh_out = np.swapaxes(self.W, -1, -2), (self.mu, self.W)
        self.Y0, self.Y1 = self.Y[..., 0], self.Y[..., 1]
        self.scale0, self.scale1 = self.scale[..., 0], self.scale[..., 1]
        self.V0 = self.V[..., 0]
        self.T0, self.T1 = self.T[..., 0], self.T[..., 1]
        self._limit_of: np.ndarray | None = None

    def fits(self, J: np.ndarray) -> bool:
        """Whether these arrays fit a Jacobian ``J`` of shape (*batch_shape, 6, n)."""
        return J.shape[:-2] == self.batch_shape and J.shape[-1] == self.n

    def limits(self, tau_limit) -> tuple[np.ndarray, np.ndarray]:
        """The torque limits and their negatives as float arrays.

        Parameters
        ----------
        tau_limit : array_like, shape (n,)
            The actuators' torque limits [Nm].

        Returns
        -------
        limit, neg_limit : ndarray, shape (n,)
            ``limit`` and ``-limit`` [Nm], kept (not rebuilt) while the same
            array object is passed.
        """
        if tau_limit is not self._limit_of:
            self._limit = np.array(tau_limit, dtype=float)
            self._neg_limit = -self._limit
            self._limit_of = tau_limit if isinstance(tau_limit, np.ndarray) else None
        return self._limit, self._neg_limit


@lru_cache(maxsize=16)
def gain_vectors(kp_pos: float, kp_rot: float, zeta: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-axis gains :func:`impedance_torque` works with.

    The native loop (:mod:`cmpx.native`) takes the same three vectors, so both
    loops start from the same numbers.

    Parameters
    ----------
    kp_pos : float
        Translational stiffness [N/m] (:attr:`ImpedanceGains.kp_pos`).
    kp_rot : float
        Rotational stiffness [Nm/rad] (:attr:`ImpedanceGains.kp_rot`).
    zeta : float
        Damping ratio (:attr:`ImpedanceGains.damping_ratio`).

    Returns
    -------
    k : ndarray, shape (6,)
        K_p's diagonal [N/m] x 3 then [Nm/rad] x 3.
    root : ndarray, shape (6,)
        S = sqrt(k).
    damping : ndarray, shape (6,)
        2 zeta S.

    Notes
    -----
    Cached and read-only: the 1 kHz loop asks for them at every step.
    """
    k = np.array([kp_pos] * 3 + [kp_rot] * 3)
    root = np.sqrt(k)
    damping = 2.0 * zeta * root
    for a in (k, root, damping):
        a.flags.writeable = False
    return k, root, damping


def impedance_torque(
    gains: ImpedanceGains,
    J: np.ndarray,
    M: np.ndarray,
    e: np.ndarray,
    e_dot: np.ndarray,
    e_ddot: np.ndarray,
    q_dot: np.ndarray,
    tau_f: np.ndarray,
    tau_limit: np.ndarray,
    work: ImpedanceWork | None = None,
) -> ControlOutput:
    """Joint torque ``tau_u`` of eq 11 for a batch of simulations, saturated at the limits.

    ``tau_u = J^T (K_p e + K_d e_dot + K_i e_ddot) + N K_n q_dot_n + tau_f``
    with ``q_dot_n = -q_dot`` and ``K_d`` critically damped for the
    task-space inertia (see the module docstring).

    Parameters
    ----------
    gains : ImpedanceGains
        The constant gains.
    J : ndarray, shape (B, 6, n)
        Task Jacobian at the controlled point, position rows first.
    M : ndarray, shape (B, n, n)
        Joint-space inertia [kg m^2]; only its lower triangle is read.
    e : ndarray, shape (B, 6)
        Desired minus actual task pose (position [m] then orientation [rad]).
    e_dot : ndarray, shape (B, 6)
        Desired minus actual task velocity [m/s, rad/s].
    e_ddot : ndarray, shape (B, 6)
        Desired minus actual task acceleration [m/s^2, rad/s^2]; not read
        when ``K_i = 0``.
    q_dot : ndarray, shape (B, n)
        Joint velocities [rad/s].
    tau_f : ndarray, shape (B, n)
        Feed-forward torques of the torque primitive (eq 12) [Nm].
    tau_limit : ndarray, shape (n,)
        The actuators' torque limits [Nm].
    work : ImpedanceWork, optional
        Work arrays of this batch shape to compute in (then the output is
        overwritten by the next call with them).

    Returns
    -------
    ControlOutput
        ``tau_u`` (B, n) [Nm], its task and null-space parts, and which
        joints saturated.

    Notes
    -----
    The same quantities as :func:`task_inertia`, :func:`critical_damping`
    and :func:`null_space_projector`, equal in exact arithmetic, in fewer
    numpy calls and without forming Lambda, K_d or N.

    * One Cholesky factorisation of the augmented matrix [[M, .], [B^T, E]],
      B = [J^T S, q_dot] (n x n), E = 1e150 I, has the lower-left block
      X = B^T C^-T (C C^T = M, as in a triangular solve), so X X^T =
      B^T M^-1 B holds S Lambda^-1 S = S J M^-1 J^T S and S J M^-1 q_dot.
    * With S = K_p^(1/2) (diagonal) and the eigen-decomposition
      S Lambda^-1 S = W diag(mu) W^T (mu = omega^2 of the double
      diagonalisation: the matrix is similar to L^-1 K_p L^-T),

          Lambda = S W diag(1 / mu) W^T S,
          K_d    = 2 zeta S W diag(1 / sqrt(mu)) W^T S,

      the latter being Q diag(2 zeta omega) Q^T for Q = S W diag(1 / omega),
      which has Lambda = Q Q^T and K_p = Q diag(omega^2) Q^T.
    * The null-space torque is N (-K_n q_dot) = K_n (J^T Lambda J M^-1 q_dot - q_dot).

    K_d e_dot and Lambda J M^-1 q_dot are applied as two columns of matrix-
    vector products in the eigenbasis. The results differ from the explicit
    formulas by floating-point rounding only.
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[-1]
    if work is None or not work.fits(J):
        work = ImpedanceWork(J.shape[:-2], n)
    k, root, damping = gain_vectors(gains.kp_pos, gains.kp_rot, gains.damping_ratio)
    w = work
    w.A_M[...] = M  # only the lower triangle is read
    np.multiply(J, root[:, None], out=w.A_SJ)  # S J
    w.A_q_dot[...] = q_dot
    _cholesky(w.augmented, w.factor)  # lower-left block: X = [S J; q_dot^T] C^-T
    np.matmul(w.X_SJ, w.Xt, out=w.P)  # [S Lambda^-1 S, S J M^-1 q_dot]
    mu, W = _eigh(w.C, w.eigh_out)
    # Columns [2 zeta S e_dot, S J M^-1 q_dot] into the eigenbasis, scaled by
    # [1 / sqrt(mu), 1 / mu] and back: [K_d e_dot, Lambda J M^-1 q_dot].
    np.multiply(e_dot, damping, out=w.Y0)
    w.Y1[...] = w.SJMq
    Z = np.matmul(w.Wt, w.Y, out=w.Z)
    np.reciprocal(mu, out=w.scale1)
    np.sqrt(w.scale1, out=w.scale0)
    Z *= w.scale
    V = np.matmul(W, Z, out=w.V)
    V *= root[:, None]
    # the task-space force K_p e + K_d e_dot (+ K_i e_ddot) in column 0
    w.V0 += np.multiply(k, e, out=w.force)
    if gains.ki != 0.0:
        w.V0 += gains.ki * np.asarray(e_ddot)
    np.matmul(np.swapaxes(J, -1, -2), V, out=w.T)  # [J^T F, J^T Lambda J M^-1 q_dot]
    tau_task = w.T0
    tau_null = np.subtract(w.T1, q_dot, out=w.tau_null)
    if gains.kn != 1.0:
        tau_null *= gains.kn
    tau = np.add(tau_task, tau_null, out=w.tau)
    tau += tau_f
    limit, neg_limit = w.limits(tau_limit)
    tau_u = np.maximum(tau, neg_limit, out=w.tau_u)  # np.clip, in fewer calls
    np.minimum(tau_u, limit, out=tau_u)
    saturated = np.greater(np.abs(tau, out=w.abs_tau), limit, out=w.saturated)
    return ControlOutput(tau_u, tau_task, tau_null, saturated)
