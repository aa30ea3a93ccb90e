"""Inverse kinematics on a compiled model: damped least squares with a null-space posture.

The arm is found by its motors (:func:`arm_indices`); the robot's posture, which
pulls the redundant elbow and seeds the search, travels with the compiled scene
(:func:`arm_posture`).  Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from cmpx.sim.robots import POSTURE_NUMERIC
from cmpx.sim.tool import PEG_DOWN_QUAT, PEG_TIP_SITE


@dataclass
class IKResult:
    """Outcome of :func:`solve_ik`.

    Attributes
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    converged : bool
        Both errors within their tolerances.
    pos_err, rot_err : float
        The position [m] and rotation [rad] errors at ``q``.
    iterations : int
        Iterations taken.
    """

    q: np.ndarray
    converged: bool
    pos_err: float
    rot_err: float
    iterations: int


@dataclass(frozen=True)
class IKSettings:
    """How :func:`solve_ik` iterates.

    Attributes
    ----------
    limit_margin : float
        Kept from the joint limits [rad] (10 deg).
    damping : float
        Of the pseudo-inverse.
    posture_gain : float
        k of the null-space term, per iteration.
    max_iter : int
        Iterations at most.
    pos_tol, rot_tol : float
        Convergence tolerances [m], [rad].
    """

    limit_margin: float = float(np.deg2rad(10.0))
    damping: float = 1e-3
    posture_gain: float = 0.2
    max_iter: int = 300
    pos_tol: float = 1e-4
    rot_tol: float = 1e-3


#: The settings every caller of this package uses.
IK_SETTINGS = IKSettings()


def arm_indices(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The qpos and dof addresses of the arm's joints: those its motors drive.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm (a robot's model function, :mod:`cmpx.sim.robots`).

    Returns
    -------
    qpos_adr, dof_adr : ndarray of int, shape (n,)
        In motor order (joint 1 first).
    """
    ids = model.actuator_trnid[:, 0]
    return model.jnt_qposadr[ids].copy(), model.jnt_dofadr[ids].copy()


def arm_posture(model: mujoco.MjModel) -> np.ndarray:
    """The robot's null-space posture stored in a compiled scene [rad], shape (n,)."""
    return np.array(model.numeric(POSTURE_NUMERIC).data, dtype=float)


def posture_for(target_pos, posture) -> np.ndarray:
    """The robot's posture with joint 1 (a vertical axis) aimed at the target's azimuth.

    Parameters
    ----------
    target_pos : (3,) array_like
        The target [m], base frame.
    posture : (n,) array_like
        The robot's null-space posture [rad] (:func:`arm_posture`).

    Returns
    -------
    ndarray, shape (n,)
        Joint angles [rad].
    """
    q = np.array(posture, dtype=float)
    q[0] = np.arctan2(target_pos[1], target_pos[0])
    return q


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle) of a rotation matrix (log map).

    With ``R = R_target @ R_current.T`` it is the world-frame orientation error that
    the rotational Jacobian (mj_jacSite's jacr) maps joint velocities onto.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        A rotation matrix.

    Returns
    -------
    ndarray, shape (3,)
        [rad].
    """
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def solve_ik(model: mujoco.MjModel, target_pos, target_quat=PEG_DOWN_QUAT, *,
             site: str = PEG_TIP_SITE, q_init=None, q_posture=None,
             settings: IKSettings = IK_SETTINGS) -> IKResult:
    """Damped-least-squares IK of ``site`` to a pose, on the MuJoCo model's kinematics.

    Each iteration takes dq = J+ e + (I - J+ J) k (q_posture - q), with the damped pseudo-
    inverse J+ = J^T (J J^T + damping^2 I)^-1 of the site's 6 x n Jacobian (mj_jacSite) and
    e the position error [m] and rotation vector [rad] (steps clipped to 5 cm / 0.3 rad),
    then clips q to the joint limits (the model's ranges) shrunk by
    ``settings.limit_margin`` [rad].  The null-space term pulls the redundant elbow
    towards ``q_posture`` (default :func:`posture_for` with the robot's posture).
    Converged: position error < ``settings.pos_tol`` [m] and rotation error <
    ``settings.rot_tol`` [rad].  Other joints (none in this scene) keep their qpos0.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm.
    target_pos : (3,) array_like
        The site's position in the world [m].
    target_quat : (4,) array_like
        The site's orientation (w, x, y, z); default peg down.
    site : str
        The site to place.
    q_init : (n,) array_like, optional
        Initial joint angles [rad]; default the posture.
    q_posture : (n,) array_like, optional
        The null-space posture [rad]; default :func:`posture_for` the target and the
        robot's posture (:func:`arm_posture`).
    settings : IKSettings
        Damping, null-space gain, iterations, tolerances and the limits' margin.

    Returns
    -------
    IKResult
    """
    cfg = settings
    qadr, dadr = arm_indices(model)
    data = mujoco.MjData(model)
    target_pos = np.asarray(target_pos, float)
    R_target = _rotation_matrix(target_quat)
    posture = (posture_for(target_pos, arm_posture(model)) if q_posture is None
               else np.asarray(q_posture, float))
    q = posture.copy() if q_init is None else np.asarray(q_init, float).copy()
    ranges = model.jnt_range[model.actuator_trnid[:, 0]]
    lo, hi = ranges[:, 0] + cfg.limit_margin, ranges[:, 1] - cfg.limit_margin
    q = np.clip(q, lo, hi)
    sid = model.site(site).id
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    pos_err = rot_err = np.inf
    it = 0
    for it in range(cfg.max_iter + 1):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # mj_jac needs subtree_com
        e_p = target_pos - data.site_xpos[sid]
        e_r = rotation_vector(R_target @ data.site_xmat[sid].reshape(3, 3).T)
        pos_err, rot_err = float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r))
        if (pos_err < cfg.pos_tol and rot_err < cfg.rot_tol) or it == cfg.max_iter:
            break
        # Clip the task step so the linearisation holds far from the target.
        e_p = e_p * min(1.0, 0.05 / max(pos_err, 1e-12))
        e_r = e_r * min(1.0, 0.3 / max(rot_err, 1e-12))
        mujoco.mj_jacSite(model, data, jacp, jacr, sid)
        J = np.vstack([jacp[:, dadr], jacr[:, dadr]])
        q = np.clip(q + _dls_step(J, np.concatenate([e_p, e_r]), posture - q, cfg), lo, hi)
    return IKResult(q=q, converged=bool(pos_err < cfg.pos_tol and rot_err < cfg.rot_tol),
                    pos_err=pos_err, rot_err=rot_err, iterations=it)


def _rotation_matrix(quat) -> np.ndarray:
    """The rotation matrix (3, 3) of a quaternion (w, x, y, z), normalised first."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, float) / np.linalg.norm(quat))
    return R.reshape(3, 3)


def _dls_step(J: np.ndarray, e: np.ndarray, to_posture: np.ndarray,
              settings: IKSettings) -> np.ndarray:
    """One step dq = J+ e + (I - J+ J) k (q_posture - q) of :func:`solve_ik`.

    ``J`` (6, n), ``e`` (6,) [m, rad], ``to_posture`` = q_posture - q (n,) [rad];
    returns dq (n,) [rad]."""
    J_pinv = J.T @ np.linalg.solve(J @ J.T + settings.damping**2 * np.eye(6), np.eye(6))
    dq = J_pinv @ e
    dq += (np.eye(J.shape[1]) - J_pinv @ J) @ (settings.posture_gain * to_posture)
    return dq


def start_configuration(model: mujoco.MjModel, tip_pos, tip_quat=PEG_DOWN_QUAT,
                        **kwargs) -> IKResult:
    """The joint configuration with the peg tip at ``tip_pos``, peg down (:func:`solve_ik`).

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the arm and the tool.
    tip_pos : (3,) array_like
        The peg tip [m] (``task.start``).
    tip_quat : (4,) array_like
        The tip's orientation (w, x, y, z); default peg down.
    **kwargs
        Passed to :func:`solve_ik`.

    Returns
    -------
    IKResult
    """
    return solve_ik(model, tip_pos, tip_quat, **kwargs)
