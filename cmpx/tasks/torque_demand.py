"""The joint torques a desired movement demands, by inverse dynamics: can the arm
follow it at a given duration within its motors' torque limits?

A shorter movement needs larger accelerations: along the same path at
duration D the inertial and velocity-product torques grow as 1 / D^2, while
the tool's weight (not gravity-compensated) stays. Before any run, each
instance's demonstrated path (the task's
:attr:`cmpx.task_model.TaskModel.demonstration`, which its DMP reproduces: for
the peg-in-hole the minimum-jerk approach, insertion and hold,
:func:`cmpx.tasks.peg_in_hole.demonstration`) is followed by differential
inverse kinematics (at the task's orientation target, from the start pose) to
a joint path q; scaled in time to each duration, its velocities and accelerations
(finite differences) go into MuJoCo's inverse dynamics (``mj_inverse``, with
contacts and the other constraints off: the free movement), which gives the
joint torques the motors must produce, the arm's own weight compensated as
in the simulation. To them is added each joint's friction loss. A duration
is too short when this exceeds a motor's limit somewhere on the path: no TP
could make the arm follow it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from cmpx.config import CmpxConf


@dataclass(frozen=True)
class TorqueDemand:
    """The largest torque the movement demands of each joint.

    Attributes
    ----------
    duration : float
        The movement's total [s].
    tool_mass : float
        [kg] of the tool it was computed with.
    peak : ndarray, shape (H, n)
        The largest |tau| [Nm] per instance (of those checked) and joint.
    holes : ndarray of int, shape (H,)
        Indices into ``task.positions`` (the peg-in-hole's ``task.holes``).
    limit : ndarray, shape (n,)
        The motors' torque limits [Nm].
    joints : list of str
        The joints' names.
    """

    duration: float
    tool_mass: float
    peak: np.ndarray
    holes: np.ndarray
    limit: np.ndarray
    joints: list[str]

    @property
    def worst(self) -> tuple[int, int, float]:
        """(hole, joint index, torque [Nm]) of the largest demand relative to its limit."""
        ratio = self.peak / self.limit
        h, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        return int(self.holes[h]), int(j), float(self.peak[h, j])

    @property
    def feasible(self) -> bool:
        """Every joint within its limit at every step and hole."""
        return bool(np.all(self.peak <= self.limit))


def joint_path(model: mujoco.MjModel, p: np.ndarray, pd: np.ndarray, h: float,
               gain: float = 20.0, damping: float = 1e-4,
               R_d: np.ndarray | None = None) -> np.ndarray:
    """Differential IK of the peg tip along a Cartesian path, at a fixed orientation.

    q_{k+1} = q_k + h J^+ [pd_k + gain (p_k - x(q_k)); gain r(q_k)], with
    J the tip's 6 x n Jacobian, J^+ its damped pseudo-inverse, r the rotation
    vector from the tip's orientation to ``R_d``; from the model's start
    keyframe (whose tip is at ``p[0]``).

    Parameters
    ----------
    model : mujoco.MjModel
        The scene (:func:`cmpx.sim.scene.compile_scene`).
    p, pd : ndarray, shape (K, 3)
        Desired tip position [m] and velocity [m/s] every ``h``.
    h : float
        The path's sampling step [s].
    gain : float
        Of the drift correction [1/s].
    damping : float
        Of the pseudo-inverse.
    R_d : ndarray, shape (3, 3), optional
        The orientation held (the task's target); default peg down.

    Returns
    -------
    ndarray, shape (K, n)
        Joint angles [rad].
    """
    from cmpx.sim.ik import rotation_vector
    from cmpx.sim.scene import START_KEY
    from cmpx.sim.tool import PEG_DOWN_MAT, PEG_TIP_SITE

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(START_KEY).id)
    site = model.site(PEG_TIP_SITE).id
    nv = model.nv
    jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
    R_down = np.asarray(PEG_DOWN_MAT if R_d is None else R_d, dtype=float).reshape(3, 3)
    q = np.empty((len(p), nv))
    for k in range(len(p)):
        q[k] = data.qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        J = np.vstack([jacp, jacr])
        v = np.concatenate([pd[k] + gain * (p[k] - data.site_xpos[site]),
                            gain * rotation_vector(R_down @ data.site_xmat[site].reshape(3, 3).T)])
        qdot = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), v)
        data.qpos[:] = data.qpos + h * qdot
    return q


#: Samples of each path, whatever its duration.
PATH_SAMPLES = 200


def torque_demands(conf: CmpxConf, durations: list[float],
                   holes: list[int] | None = None) -> list[TorqueDemand]:
    """The joint torques the task's movement demands at each duration, with the
    heaviest of ``task.masses`` on the tool.

    Parameters
    ----------
    conf : CmpxConf
        The config (its robot, its task, whose
        :attr:`~cmpx.task_model.TaskModel.demonstration` is followed).
    durations : list of float
        The movement's total [s], each.
    holes : list of int, optional
        Indices into ``task.positions``; default ``task.only`` (null: all).

    Returns
    -------
    list of TorqueDemand
        One per duration.
    """
    from cmpx.sim.scene import compile_scene
    from cmpx.task_model import find_task

    task = conf.task
    model_of = find_task(task)
    chosen = np.array(holes if holes is not None else (
        task.only if task.only is not None else range(len(task.positions))), dtype=int)
    mass = max(task.masses)
    model = compile_scene(conf.robot, replace(task, tool_mass=mass), task_model=model_of)
    dt = conf.robot.timestep
    t, y = model_of.demonstration(task, np.asarray(task.positions, dtype=float)[chosen], dt)
    R_d = model_of.orientation(task)
    stride = max(1, len(t) // PATH_SAMPLES)
    h0 = dt * stride  # the sampling step at the nominal duration [s]
    paths = []
    for i in range(len(chosen)):
        p = y[i, ::stride]
        paths.append(joint_path(model, p, np.gradient(p, h0, axis=0), h0, R_d=R_d))
    data = mujoco.MjData(model)
    # the free movement: contacts, joint limits and friction loss off (the
    # friction is added as a bound below)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    actuated = model.actuator_trnid[:, 0]
    dofs = model.jnt_dofadr[actuated]
    friction = np.asarray(model.dof_frictionloss[dofs], dtype=float)
    limit = np.asarray(model.actuator_ctrlrange[:, 1], dtype=float).copy()
    names = [model.joint(int(j)).name for j in actuated]
    out = []
    for duration in durations:
        h = h0 * float(duration) / task.nominal_duration
        peak = np.zeros((len(chosen), model.nu))
        for i, q in enumerate(paths):
            qdot = np.gradient(q, h, axis=0)
            qacc = np.gradient(qdot, h, axis=0)
            for k in range(len(q)):
                data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qdot[k], qacc[k]
                mujoco.mj_inverse(model, data)
                np.maximum(peak[i], np.abs(data.qfrc_inverse[dofs]) + friction, out=peak[i])
        out.append(TorqueDemand(duration=float(duration), tool_mass=float(mass), peak=peak,
                                holes=chosen, limit=limit, joints=names))
    return out


def too_fast(conf: CmpxConf) -> str | None:
    """The first of ``task.durations`` the arm cannot follow, as one line, or None.

    A task without a demonstration (:attr:`cmpx.task_model.TaskModel.demonstration`
    None) is not checked.

    Returns
    -------
    str or None
        The key, the duration, the instance, the joint, its torque and its limit.
    """
    from cmpx.task_model import find_task

    if conf.task.durations is None or find_task(conf.task).demonstration is None:
        return None
    durations = conf.task.durations
    for k, demand in enumerate(torque_demands(conf, durations)):
        d = durations[k]
        if not demand.feasible:
            hole, j, tau = demand.worst
            noun = conf.task.instance_noun
            return (f"task.durations[{k}]={d:g} s is too short for the torque limits: at {noun} "
                    f"{hole} with the {demand.tool_mass:g} kg tool, joint {demand.joints[j]} "
                    f"needs {tau:.1f} Nm (limit {demand.limit[j]:g} Nm)")
    return None
