"""Many peg-in-hole simulations stepped in lockstep in one ``mujoco.batch.Batch``.

One compiled scene serves every simulation; each has its own hole position
(a per-simulation ``body_pos`` of the hole block) and, optionally, its own
joint friction. Per step this module hands the controller numpy arrays over
the batch axis: the task Jacobian at the peg tip, the dense joint-space
inertia, the tip's pose and velocity and the tool's contact force. They are
computed from MuJoCo's own per-step quantities (``cdof``, ``subtree_com``,
the sparse ``M``), without a Python loop over simulations or joints.

Performance: the per-step work is a handful of numpy calls into arrays
allocated once (the Jacobian is one batched matmul of ``cdof`` with a 6 x 6
matrix holding the tip offset's cross-product matrix, the dense inertia one
``take`` from the sparse one), and :meth:`SceneBatch.step` checks the batch
with a few reductions, falling back to the per-simulation checks only when
one of them trips. ``state(copy=False)`` hands out these buffers and MuJoCo's
own bound fields without copying (the 1 kHz loop of :mod:`cmpx.execution`
uses it); ``state()`` copies, so what it returns stays valid.

Shapes: B simulations, n arm joints, as many as the compiled model has dofs and
motors (the scene has no other dofs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from cmpx.sim.hole import HOLE_TOP_SITE, hole_body_id, hole_body_positions
from cmpx.sim.scene import START_KEY, USERDATA_SLOTS
from cmpx.sim.tool import CONTACT_SENSOR, PEG_TIP_SITE, TOOL_BODY

_NONFINITE = "non-finite torque at step {step}"
_UNSTABLE = ("MuJoCo found the state unstable at step {step} (NaN/Inf or huge qacc/qvel) "
             "and reset it")
#: MuJoCo's mjMAXVAL: a state component beyond it makes mj_step reset the simulation.
_MAX_VALUE = 1e10
_STAGE_VEL = mujoco.mjtStage.mjSTAGE_VEL


@dataclass
class TipState:
    """The peg tip and the arm over the batch, at the current state.

    Attributes
    ----------
    p : ndarray, shape (B, 3)
        Tip position [m], world frame.
    R : ndarray, shape (B, 3, 3)
        Tip orientation (rotation matrix).
    v : ndarray, shape (B, 6)
        Tip linear then angular velocity [m/s, rad/s], ``J q_dot``.
    J : ndarray, shape (B, 6, n)
        Task Jacobian at the tip, linear rows first.
    M : ndarray, shape (B, n, n)
        Joint-space inertia [kg m^2], dense and symmetric.
    q : ndarray, shape (B, n)
        Joint positions [rad].
    q_dot : ndarray, shape (B, n)
        Joint velocities [rad/s].
    contact_force : ndarray, shape (B,)
        The tool's summed contact normal force [N], from the last physics step.
    depth : ndarray, shape (B,)
        How far the tip is below the hole's top [m].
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

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene (:func:`cmpx.sim.scene.compile_scene`): an n-dof
        arm with one motor per dof.
    holes : array_like, shape (B, D)
        The task instance of each simulation: its position [m] (a hole's
        (x, y)).
    nthread : int
        MuJoCo worker threads (0: all CPUs). Results do not depend on it.
    frictionloss : ndarray, shape (B, n) or broadcastable, optional
        Per-simulation joint friction [Nm].
    tool_mass : ndarray, shape (B,), optional
        Per-simulation tool mass [kg]; MuJoCo's derived constants (subtree
        masses, the inverse weights that set contact softness) are recomputed
        per simulation, so each behaves as a scene compiled at its mass.
        Default: the model's.
    tool_inertia : ndarray, shape (B, 3), optional
        With ``tool_mass``: the tool's principal inertia [kg m^2] per
        simulation (as ``model.body_inertia``); default the model's scaled
        by the mass ratio (the same solid).
    placement : mapping of int to ndarray (B, 3), optional
        The task's bodies each simulation moves to its instance: body id ->
        ``body_pos`` rows [m] (:meth:`cmpx.task_model.TaskScene.placement`);
        default the peg-in-hole's hole block at ``holes``.
    depth_site : int, optional
        The site the tip's depth is measured below
        (:meth:`cmpx.task_model.TaskScene.depth_site_id`; -1: none, the depth
        stays 0); default the hole's top.

    Attributes
    ----------
    model : mujoco.MjModel
        The model every simulation shares.
    holes : ndarray, shape (B, 2)
        Hole positions [m].
    nsim : int
        ``B``, the number of simulations.
    batch : mujoco.batch.Batch
        The B simulations.
    qpos, qvel, ctrl : ndarray, shape (B, n)
        MuJoCo's bound fields (joint positions [rad], velocities [rad/s],
        motor torques [Nm]), updated in place by every step.
    time : ndarray, shape (B,)
        Simulated time of each simulation [s], bound likewise.
    tau_limit : ndarray, shape (n,)
        The motors' torque limits [Nm], from the model's ``ctrlrange``.
    failed : ndarray of bool, shape (B,)
        Which simulations failed since the last :meth:`reset`.
    reason : list of str, length B
        Why each failed simulation failed ("" if it did not).

    Raises
    ------
    ValueError
        If the model's dofs are not its motors' (nv != nu).
    """

    def __init__(self, model: mujoco.MjModel, holes, nthread: int = 0,
                 frictionloss: np.ndarray | None = None, tool_mass: np.ndarray | None = None,
                 tool_inertia: np.ndarray | None = None, *, placement=None,
                 depth_site: int | None = None):
        if model.nv != model.nu:
            raise ValueError(f"expected an arm with one motor per dof, got nv={model.nv}, "
                             f"nu={model.nu}")
        self.model = model
        self.holes = np.atleast_2d(np.asarray(holes, dtype=float))
        self.nsim = len(self.holes)
        self.batch = mujoco.batch.Batch(model, self.nsim, nthread=nthread, persistent=True)
        if placement is None:
            placement = {hole_body_id(model): hole_body_positions(model, self.holes)}
        for body, rows in placement.items():
            self.batch.expand("body_pos")[:, body] = rows
        if frictionloss is not None:
            self.batch.expand("dof_frictionloss")[:] = np.broadcast_to(
                frictionloss, (self.nsim, model.nv))
        if tool_mass is not None:
            self._set_tool_mass(np.broadcast_to(np.asarray(tool_mass, dtype=float), (self.nsim,)),
                                tool_inertia)
        self.tau_limit = np.asarray(model.actuator_ctrlrange[:, 1], dtype=float).copy()

        self._tip = model.site(PEG_TIP_SITE).id
        self._hole_top = model.site(HOLE_TOP_SITE).id if depth_site is None else int(depth_site)
        self._root = model.body_rootid[model.body(TOOL_BODY).id]
        self._sensor = model.sensor_adr[model.sensor(CONTACT_SENSOR).id]
        self._key = model.key(START_KEY).id
        nv = model.nv
        self._m_rows, self._m_cols, self._m_take = _dense_inertia_index(model)
        # Jacobian work arrays: [o, 1] @ _X_MAP builds X (see _X_MAP).
        self._offset1 = np.ones((self.nsim, 4))
        self._x_map = _X_MAP
        self._X = np.zeros((self.nsim, 6, 6))
        self._Jt = np.zeros((self.nsim, nv, 6))  # J^T: linear columns first
        self._v = np.zeros((self.nsim, 1, 6))
        self._depth = np.zeros(self.nsim)
        self._time_ok = np.zeros(self.nsim, dtype=bool)
        self._timestep = float(model.opt.timestep)  # the batch's copy of the model keeps it
        # The fields read every step, bound once (each binding is copied per call).
        b = self.batch
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.time = b.bind("time")
        self._site_xpos, self._site_xmat = b.bind("site_xpos"), b.bind("site_xmat")
        self._cdof, self._subtree_com = b.bind("cdof"), b.bind("subtree_com")
        self._M, self._sensordata = b.bind("M"), b.bind("sensordata")
        self._M_dense = np.zeros((self.nsim, model.nv, model.nv))
        # (simulation index, cookie) per simulation, for the native loop's callback
        self.userdata = b.bind("userdata") if model.nuserdata >= USERDATA_SLOTS else None
        # Views into the bound fields and the work arrays, made once: bound fields
        # are updated in place by every call, so these stay live.
        B = self.nsim
        self._tip_pos = self._site_xpos[:, self._tip]
        self._com = self._subtree_com[:, self._root]
        self._tip_z = self._tip_pos[:, 2]
        self._hole_top_z = self._site_xpos[:, self._hole_top, 2] if self._hole_top >= 0 else None
        self._X_flat = self._X.reshape(B, 36)
        self._M_flat = self._M_dense.reshape(B, nv * nv)
        self._q_dot_row = self.qvel[:, None, :]
        self._views = TipState(
            p=self._tip_pos, R=self._site_xmat[:, self._tip].reshape(B, 3, 3), v=self._v[:, 0],
            J=np.swapaxes(self._Jt, 1, 2), M=self._M_dense, q=self.qpos, q_dot=self.qvel,
            contact_force=self._sensordata[:, self._sensor], depth=self._depth)
        self.failed = np.zeros(self.nsim, dtype=bool)
        self.reason = [""] * self.nsim
        self._steps = 0

    def _set_tool_mass(self, mass: np.ndarray, inertia: np.ndarray | None) -> None:
        """Give each simulation its tool mass (B,) [kg] and inertia (B, 3) [kg m^2]."""
        tool = self.model.body(TOOL_BODY).id
        compiled = float(self.model.body_mass[tool])
        if not np.all(mass > 0) or compiled <= 0:
            raise ValueError(f"tool masses must be > 0 kg and the model's too, got {mass} "
                             f"(model {compiled})")
        self.batch.expand("body_mass")[:, tool] = mass
        if inertia is None:
            inertia = np.outer(mass / compiled, self.model.body_inertia[tool])
        self.batch.expand("body_inertia")[:, tool] = inertia
        self.batch.set_const()

    @property
    def native_ids(self) -> tuple[int, int, int, int]:
        """Where the native loop reads the tip, the depth and the contact force.

        Returns
        -------
        tuple of int
            (peg tip site, hole top site, arm root body, contact sensor address).
        """
        return self._tip, self._hole_top, self._root, int(self._sensor)

    def steps_plainly(self) -> bool:
        """Whether the native loop, which steps inside MuJoCo, may run this batch.

        Returns
        -------
        bool
            True if stepping is :meth:`SceneBatch.step` itself (not overridden
            or patched, e.g. to record per-step sensors) and the model has the
            userdata slots.
        """
        return self.userdata is not None and type(self).step is _PLAIN_STEP

    def reset(self) -> None:
        """Every simulation to the start keyframe (peg tip at the start pose, at rest)."""
        self.batch.reset(keyframe=np.full(self.nsim, self._key))
        self.ctrl[:] = 0.0
        self.failed[:] = False
        self.reason = [""] * self.nsim
        self._steps = 0

    def state(self, copy: bool = True) -> TipState:
        """The quantities eq 11 needs, at the current state (after reset or step).

        Parameters
        ----------
        copy : bool
            True (default): return copies, valid for good. False: return the
            same :class:`TipState` of views every time, views of MuJoCo's
            fields and of this batch's work arrays, which the next
            :meth:`step` or ``state`` call overwrites (``J`` is a transposed
            view of ``J^T``); the 1 kHz loop uses it to copy nothing.

        Returns
        -------
        TipState
            Tip pose, velocity, Jacobian, inertia, joint state, contact force
            and depth, each with a leading batch axis B.
        """
        np.subtract(self._tip_pos, self._com, out=self._offset1[:, :3])
        np.matmul(self._offset1, self._x_map, out=self._X_flat)
        # As mj_jac: every arm dof is an ancestor of the tool, so no chain mask.
        np.matmul(self._cdof, self._X, out=self._Jt)
        if self._m_take is not None:
            np.take(self._M, self._m_take, axis=1, out=self._M_flat, mode="wrap")
        else:
            M = self._M_dense
            M[:, self._m_rows, self._m_cols] = self._M
            M[:, self._m_cols, self._m_rows] = self._M
        np.matmul(self._q_dot_row, self._Jt, out=self._v)
        if self._hole_top_z is not None:  # else no depth site: the depth stays 0
            np.subtract(self._hole_top_z, self._tip_z, out=self._depth)
        views = self._views
        if not copy:
            return views
        return TipState(p=views.p.copy(), R=views.R.copy(), v=views.v.copy(),
                        J=np.ascontiguousarray(views.J), M=views.M.copy(), q=views.q.copy(),
                        q_dot=views.q_dot.copy(), contact_force=views.contact_force.copy(),
                        depth=views.depth.copy())

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques for one timestep and advance every simulation.

        Parameters
        ----------
        tau : ndarray, shape (B, n)
            Joint torques [Nm], e.g. ``tau_u`` of eq 11.

        Notes
        -----
        A simulation whose torques are not finite, or that MuJoCo resets for
        an unstable state (its time falls back), is marked failed with its
        reason (:attr:`failed`, :attr:`reason`); it keeps stepping from its
        reset state so the batch stays in lockstep, and its results are not
        to be used.
        """
        tau = np.asarray(tau, dtype=float)
        qvel = self.qvel
        # One reduction each says whether every simulation is fine (a non-finite
        # value makes the sum, or the max, non-finite); only then are the
        # per-simulation checks below needed.
        fine = math.isfinite(np.add.reduce(tau, axis=None))
        if not fine:
            self._fail(~np.all(np.isfinite(tau), axis=1), _NONFINITE, self._steps)
        # mj_checkVel's test, made here too: at time 0 its reset leaves no trace in time.
        if not (np.maximum.reduce(qvel, axis=None) < _MAX_VALUE
                and np.minimum.reduce(qvel, axis=None) > -_MAX_VALUE):
            self._fail(~np.all(np.abs(qvel) < _MAX_VALUE, axis=1), _UNSTABLE, self._steps)
        if fine:
            self.ctrl[...] = tau
        else:
            self.ctrl[...] = np.where(np.isfinite(tau), tau, 0.0)
        expected = self.time + self._timestep
        self.batch.step(nstep=1, stage=_STAGE_VEL)
        self._steps += 1
        # MuJoCo advances time by the same addition, so the time of a simulation
        # it did not reset is exactly the expected one (then np.isclose below is
        # true); and a finite sum means every qvel is finite: nothing diverged.
        if (np.logical_and.reduce(np.equal(self.time, expected, out=self._time_ok))
                and math.isfinite(np.add.reduce(qvel, axis=None))):
            return
        diverged = ~np.isclose(self.time, expected, rtol=0, atol=1e-9)
        diverged |= ~np.all(np.isfinite(qvel), axis=1)
        self._fail(diverged, _UNSTABLE, self._steps)

    def stepped_natively(self, nsteps: int, controlled: np.ndarray, first_failure: np.ndarray,
                         at_step: np.ndarray, expected_time: np.ndarray) -> None:
        """Book the steps that the native loop made inside one ``batch.step``.

        Marks the failures as :meth:`step` does, from what the loop's
        callback saw.

        Parameters
        ----------
        nsteps : int
            Steps the native loop made.
        controlled : ndarray of int, shape (B,)
            Steps the callback controlled, per simulation (fewer than
            ``nsteps`` when MuJoCo's reset cleared the simulation's userdata).
        first_failure : ndarray of int, shape (B,)
            The first failure: 0 none, 1 a non-finite torque, 2 MuJoCo's
            reset (loop.c's FAIL_NONE, FAIL_TORQUE, FAIL_UNSTABLE).
        at_step : ndarray of int, shape (B,)
            The step of that failure.
        expected_time : ndarray, shape (B,)
            The time [s] MuJoCo's last step should have reached.
        """
        for kind, reason in ((1, _NONFINITE), (2, _UNSTABLE)):
            for k in np.flatnonzero((first_failure == kind) & ~self.failed):
                self._fail(np.arange(self.nsim) == k, reason, int(at_step[k]))
        # MuJoCo's reset clears a simulation's userdata, and with it the
        # callback's mark: it stepped on uncontrolled from there
        for k in np.flatnonzero((controlled < nsteps) & ~self.failed):
            self._fail(np.arange(self.nsim) == k, _UNSTABLE, int(controlled[k]))
        self._steps += nsteps
        if nsteps:
            last = (self.time != expected_time) | ~np.all(np.isfinite(self.qvel), axis=1)
            self._fail(last, _UNSTABLE, self._steps)

    def _fail(self, which: np.ndarray, reason: str, step: int) -> None:
        """Mark the simulations in ``which`` (B,) bool failed, unless they already are."""
        for k in np.flatnonzero(which & ~self.failed):
            self.failed[k] = True
            self.reason[k] = reason.format(step=step)


_PLAIN_STEP = SceneBatch.step


def _jacobian_offset_map() -> np.ndarray:
    """The (4, 36) map whose product with [o, 1] is X (6, 6), flattened.

    cdof rows are (angular, linear) motions; with o the tip's offset from the
    subtree's centre of mass, each dof's columns of J^T are (lin + ang x o, ang)
    = cdof @ X, X = [[[o]x, I], [I, 0]]: one matmul builds X from o."""
    x_map = np.zeros((4, 6, 6))
    for (r, c), (k, sign) in {(0, 1): (2, -1.0), (0, 2): (1, 1.0), (1, 0): (2, 1.0),
                              (1, 2): (0, -1.0), (2, 0): (1, -1.0), (2, 1): (0, 1.0)}.items():
        x_map[k, r, c] = sign  # [o]x, so that ang @ [o]x = ang x o
    x_map[3, 3:, :3] = x_map[3, :3, 3:] = np.eye(3)
    return x_map.reshape(4, 36)


#: See :func:`_jacobian_offset_map`; read-only, shared by every batch.
_X_MAP = _jacobian_offset_map()
_X_MAP.flags.writeable = False


def _dense_inertia_index(model: mujoco.MjModel
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """How the dense M (n, n) is filled from MuJoCo's sparse lower triangle
    (CSR, row by row): the rows and columns of its entries, and each entry (i, j)
    of the dense M as an index into the sparse one (flattened), so that one take
    fills it; None when the lower triangle has structural zeros (not a serial
    chain), and the two scatters of :meth:`SceneBatch.state` fill it instead."""
    nv = model.nv
    rows = np.repeat(np.arange(nv), model.M_rownnz)
    cols = np.asarray(model.M_colind)
    where = np.full((nv, nv), -1)
    where[rows, cols] = np.arange(len(rows))
    where[cols, rows] = np.arange(len(rows))
    return rows, cols, (where.ravel() if np.all(where >= 0) else None)
