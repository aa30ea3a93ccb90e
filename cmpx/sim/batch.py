"""Many peg-in-hole simulations stepped in lockstep in one ``mujoco.batch.Batch``.

One compiled scene serves every simulation; each has its own hole position
(a per-simulation ``body_pos`` of the hole block) and, optionally, its own
joint friction. Per step this module hands the controller numpy arrays over
the batch axis: the task Jacobian at the peg tip, the dense joint-space
inertia, the tip's pose and velocity and the tool's contact force. They are
computed from MuJoCo's own per-step quantities (``cdof``, ``subtree_com``,
the sparse ``M``), without a Python loop over simulations or joints.

Shapes: B simulations, n = 7 arm joints (the scene has no other dofs).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from cmpx.sim.lwr4 import TORQUE_LIMITS
from cmpx.sim.scene import (
    CONTACT_SENSOR,
    HOLE_TOP_SITE,
    PEG_TIP_SITE,
    START_KEY,
    TOOL_BODY,
    hole_body_id,
    hole_body_positions,
)

#: MuJoCo's mjMAXVAL: a state component beyond it makes mj_step reset the simulation.
_MAX_VALUE = 1e10


@dataclass
class TipState:
    """The peg tip and the arm over the batch, at the current state.

    p: tip position (B, 3) [m]; R: tip orientation (B, 3, 3); v: tip linear and
    angular velocity (B, 6) [m/s, rad/s]; J: task Jacobian (B, 6, n), linear rows
    first; M: joint-space inertia (B, n, n) [kg m^2]; q, q_dot: (B, n);
    contact_force: the tool's summed contact normal force (B,) [N], from the
    last physics step; depth: how far the tip is below the hole's top (B,) [m].
    """

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    J: np.ndarray
    M: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    contact_force: np.ndarray
    depth: np.ndarray


class SceneBatch:
    """B peg-in-hole simulations of one model, stepped together.

    Args:
        model: the compiled scene (:func:`cmpx.sim.scene.compile_scene`).
        holes: hole positions (B, 2) [m], one per simulation.
        nthread: MuJoCo worker threads (0: all CPUs). Results do not depend on it.
        frictionloss: optional per-simulation joint friction (B, n) [Nm].
    """

    def __init__(self, model: mujoco.MjModel, holes, nthread: int = 0,
                 frictionloss: np.ndarray | None = None):
        if model.nv != model.nu or model.nv != len(TORQUE_LIMITS):
            raise ValueError(f"expected a 7-dof arm with 7 motors, got nv={model.nv}, "
                             f"nu={model.nu}")
        self.model = model
        self.holes = np.atleast_2d(np.asarray(holes, dtype=float))
        self.nsim = len(self.holes)
        self.batch = mujoco.batch.Batch(model, self.nsim, nthread=nthread, persistent=True)
        self.batch.expand("body_pos")[:, hole_body_id(model)] = hole_body_positions(
            model, self.holes)
        if frictionloss is not None:
            self.batch.expand("dof_frictionloss")[:] = np.broadcast_to(
                frictionloss, (self.nsim, model.nv))
        self.tau_limit = np.asarray(model.actuator_ctrlrange[:, 1], dtype=float).copy()

        self._tip = model.site(PEG_TIP_SITE).id
        self._hole_top = model.site(HOLE_TOP_SITE).id
        self._root = model.body_rootid[model.body(TOOL_BODY).id]
        self._sensor = model.sensor_adr[model.sensor(CONTACT_SENSOR).id]
        self._key = model.key(START_KEY).id
        # Dense inertia from MuJoCo's sparse lower triangle (CSR, row by row).
        rows = np.repeat(np.arange(model.nv), model.M_rownnz)
        self._m_rows, self._m_cols = rows, np.asarray(model.M_colind)
        # The fields read every step, bound once (each binding is copied per call).
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.time = b.bind("time")
        self._site_xpos, self._site_xmat = b.bind("site_xpos"), b.bind("site_xmat")
        self._cdof, self._subtree_com = b.bind("cdof"), b.bind("subtree_com")
        self._M, self._sensordata = b.bind("M"), b.bind("sensordata")
        self._M_dense = np.zeros((self.nsim, model.nv, model.nv))
        self.failed = np.zeros(self.nsim, dtype=bool)
        self.reason = [""] * self.nsim
        self._steps = 0

    def reset(self) -> None:
        """Every simulation to the start keyframe (peg tip at the start pose, at rest)."""
        self.batch.reset(keyframe=np.full(self.nsim, self._key))
        self.ctrl[:] = 0.0
        self.failed[:] = False
        self.reason = [""] * self.nsim
        self._steps = 0

    def state(self) -> TipState:
        """The quantities eq 11 needs, at the current state (after reset or step)."""
        tip = self._site_xpos[:, self._tip]
        R = self._site_xmat[:, self._tip].reshape(self.nsim, 3, 3)
        cdof = self._cdof  # (B, nv, 6): angular then linear motion of each dof
        offset = tip - self._subtree_com[:, self._root]
        # As mj_jac: every arm dof is an ancestor of the tool, so no chain mask.
        jacr = np.swapaxes(cdof[:, :, :3], 1, 2)
        jacp = np.swapaxes(cdof[:, :, 3:] + np.cross(cdof[:, :, :3], offset[:, None, :]), 1, 2)
        J = np.concatenate([jacp, jacr], axis=1)
        M = self._M_dense
        M[:, self._m_rows, self._m_cols] = self._M
        M[:, self._m_cols, self._m_rows] = self._M
        q_dot = self.qvel
        v = np.einsum("bij,bj->bi", J, q_dot)
        depth = self._site_xpos[:, self._hole_top, 2] - tip[:, 2]
        return TipState(p=tip.copy(), R=R.copy(), v=v, J=J, M=M.copy(), q=self.qpos.copy(),
                        q_dot=q_dot.copy(), contact_force=self._sensordata[:, self._sensor].copy(),
                        depth=depth)

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques (B, n) [Nm] for one timestep and advance every simulation.

        A simulation whose torques are not finite, or that MuJoCo resets for an
        unstable state (its time falls back), is marked failed with its reason;
        it keeps stepping from its reset state so the batch stays in lockstep,
        and its results are not to be used.
        """
        bad = ~np.all(np.isfinite(tau), axis=1) & ~self.failed
        for k in np.flatnonzero(bad):
            self.failed[k], self.reason[k] = True, f"non-finite torque at step {self._steps}"
        # mj_checkVel's test, made here too: at time 0 its reset leaves no trace in time.
        huge = ~np.all(np.abs(self.qvel) < _MAX_VALUE, axis=1) & ~self.failed
        for k in np.flatnonzero(huge):
            self.failed[k] = True
            self.reason[k] = (f"MuJoCo found the state unstable at step {self._steps} "
                              "(NaN/Inf or huge qvel) and reset it")
        self.ctrl[:] = np.where(np.isfinite(tau), tau, 0.0)
        expected = self.time + self.model.opt.timestep
        self.batch.step(nstep=1, stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._steps += 1
        diverged = ~np.isclose(self.time, expected, rtol=0, atol=1e-9) & ~self.failed
        diverged |= ~np.all(np.isfinite(self.qvel), axis=1) & ~self.failed
        for k in np.flatnonzero(diverged):
            self.failed[k] = True
            self.reason[k] = (f"MuJoCo found the state unstable at step {self._steps} "
                              "(NaN/Inf or huge qacc/qvel) and reset it")
