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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of eq 11. Translational [N/m] and rotational [Nm/rad] stiffness,
    damping ratio, acceleration-error gain K_i [kg], null-space damping K_n [Nm s/rad]."""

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
        """Diagonal of K_p, (6,)."""
        return np.array([self.kp_pos] * 3 + [self.kp_rot] * 3)


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector taking R to R_d, in the world frame, (B, 3) [rad].

    R_d and R are (B, 3, 3) or broadcastable. The log map of R_d R^T is used
    rather than the small-angle cross-product form, so a large error is not
    under-reported.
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


def task_inertia(J: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda, M^-1 J^T): the task-space inertia (B, 6, 6) and M^-1 J^T (B, n, 6)."""
    Minv_Jt = np.linalg.solve(M, np.swapaxes(J, -1, -2))
    Lambda = np.linalg.inv(np.matmul(J, Minv_Jt))
    return Lambda, Minv_Jt


def null_space_projector(J: np.ndarray, Lambda: np.ndarray, Minv_Jt: np.ndarray) -> np.ndarray:
    """Dynamically consistent torque projector N = I - J^T Jbar^T, (B, n, n).

    A torque N tau produces no task-space acceleration: J M^-1 N = 0.
    """
    Jbar = np.matmul(Minv_Jt, Lambda)  # (B, n, 6)
    n = J.shape[-1]
    return np.eye(n) - np.matmul(np.swapaxes(J, -1, -2), np.swapaxes(Jbar, -1, -2))


def critical_damping(Lambda: np.ndarray, stiffness: np.ndarray, zeta: float) -> np.ndarray:
    """Critically damped K_d for inertia Lambda (B, 6, 6) and diagonal stiffness (6,).

    Double diagonalisation (Albu-Schaeffer et al. 2003): with Lambda = L L^T and
    L^-1 K L^-T = U diag(omega^2) U^T, Q = L U gives Lambda = Q Q^T and
    K = Q diag(omega^2) Q^T, and each of the six decoupled modes gets
    2 zeta omega: K_d = Q diag(2 zeta omega) Q^T, symmetric positive definite.
    For Lambda = m I and K = k I this is 2 zeta sqrt(m k) I.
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

    tau_u: the saturated joint torque sent to the motors, (B, n) [Nm];
    tau_task, tau_null: its task-space and null-space parts before saturation;
    saturated: (B, n) bool, which joints hit their limit this step.
    """

    tau_u: np.ndarray
    tau_task: np.ndarray
    tau_null: np.ndarray
    saturated: np.ndarray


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
) -> ControlOutput:
    """Eq 11 for a batch of simulations.

    Args:
        gains: the constant gains.
        J: task Jacobian at the controlled point, (B, 6, n).
        M: joint-space inertia, (B, n, n).
        e, e_dot, e_ddot: desired minus actual task pose, velocity and
            acceleration, (B, 6) (position [m] then orientation [rad]).
        q_dot: joint velocities, (B, n) [rad/s].
        tau_f: feed-forward torques of the torque primitive (eq 12), (B, n) [Nm].
        tau_limit: the actuators' torque limits, (n,) [Nm].
    """
    Lambda, Minv_Jt = task_inertia(J, M)
    K_d = critical_damping(Lambda, gains.stiffness, gains.damping_ratio)
    force = gains.stiffness * e + np.einsum("bij,bj->bi", K_d, e_dot) + gains.ki * e_ddot
    Jt = np.swapaxes(J, -1, -2)
    tau_task = np.einsum("bij,bj->bi", Jt, force)
    N = null_space_projector(J, Lambda, Minv_Jt)
    tau_null = np.einsum("bij,bj->bi", N, -gains.kn * q_dot)
    tau = tau_task + tau_null + tau_f
    tau_u = np.clip(tau, -tau_limit, tau_limit)
    return ControlOutput(tau_u, tau_task, tau_null, np.abs(tau) > tau_limit)
