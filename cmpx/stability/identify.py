"""Identifying P on the simulated robot and Q from our recursive regression.

* **P**, the mechanism: from the total control signal U (the task-space force
  along ``stability.axis``, feedback plus feed-forward) to the tip position Y
  along that axis. The compliant controller holds the start pose while a
  known feed-forward force U' (the role tau_f plays, applied as ``J^T U'``
  like the TP's torque) is swept along the axis; what this measures is the
  closed loop ``T = Y/U' = P/(1 + PC)``. A third-order model of T (3 poles,
  no zeros: force -> position has relative degree 2, the third pole takes the
  lag of the loop and friction) is fitted by output error, validated on a
  held-out random force, and ``P = T/(1 - CT)`` with the known PD C
  (:func:`identify_plant`). Takes a few seconds.
* **Q**, the recursive regression (eqs 12-14) as a transfer function from
  the error epsilon it is driven with to the torque tau_f it outputs during
  the same movement, identified as the paper did for eq 20
  (:func:`identify_regression`). Takes about a second.

The keys :func:`plant_fingerprint` and :func:`regression_key` name
everything an identified model depends on, so that one identification can
be reused (:mod:`cmpx.stability.store`).

MuJoCo is imported only inside :func:`identify_plant` and
:func:`plant_fingerprint`.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cmpx.provenance import library_versions
from cmpx.registry import STABILITY_AXES as AXES  # axis -> its row of the task space
from cmpx.stability.fit import (
    Fit,
    band_limited_noise,
    fit_percent,
    fit_transfer_function,
    frequency_response_estimate,
)
from cmpx.stability.lti import (
    PAPER_Q,
    TransferFunction,
    closed_loop,
    pd_controller,
    plant_from_closed_loop,
)

if TYPE_CHECKING:
    from cmpx.config import CmpxConf


def is_rotational(axis: str) -> bool:
    """Whether ``axis`` (a key of :data:`AXES`) is one of the orientation's."""
    return AXES[axis] >= 3
#: Seed of the identification's random excitations (fixed: they are test
#: signals of the nominal model, not the run's randomness, so one identified
#: P and Q serve every ``seed``).
SIGNAL_SEED = 0

#: The modules whose code computes an identified model; their source is part
#: of its key, so that a cached model is never reused after the method changed.
_METHOD_MODULES = ("cmpx.stability.lti", "cmpx.stability.fit", "cmpx.stability.identify")
_PLANT_MODULES = (*_METHOD_MODULES, "cmpx.control.impedance", "cmpx.sim.batch")
_REGRESSION_MODULES = (*_METHOD_MODULES, "cmpx.primitives.basis",
                       "cmpx.primitives.regression", "cmpx.primitives.torque_primitive")


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str], ...]:
    """:func:`cmpx.provenance.library_versions`, looked up once per process
    (reading the installed packages' metadata takes a noticeable fraction of a
    second, and the learning commands' check computes two keys)."""
    return tuple(library_versions().items())


def _source_digest(modules: tuple[str, ...]) -> str:
    """sha256 of the modules' source files (located, not imported)."""
    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        h.update(name.encode())
        if origin:
            with open(origin, "rb") as f:
                h.update(f.read())
    return h.hexdigest()


# --------------------------------------------------------------------------
# Q: the recursive regression
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class RegressionSettings:
    """What the regression's transfer function depends on: eqs 12-14 and the movement.

    Attributes
    ----------
    n_kernels : int
        N of eq 12.
    forgetting : float
        lambda of eq 14.
    kernel_width : float or None
        The constant d of eq 5, or None: widths from the centres' spacing.
    max_covariance : float or None
        The cap on the covariance of eq 14 (None: eq 14 as printed).
    alpha_s : float
        The phase decay of eq 6; the phase runs from 1 to ``exp(-alpha_s)``.
    duration : float
        The movement [s].
    dt : float
        The timestep [s].
    """

    n_kernels: int = 25
    forgetting: float = 0.995
    kernel_width: float | None = None
    max_covariance: float | None = 1.0
    alpha_s: float = 2.0
    duration: float = 4.0
    dt: float = 0.001

    @classmethod
    def from_conf(cls, conf: CmpxConf, **changes) -> RegressionSettings:
        """The settings of a configuration's learner and task, with ``changes`` applied."""
        t, lc, dt = conf.task, conf.learner, conf.robot.timestep
        steps = sum(int(round(d / dt)) for d in t.phases.values())  # any task's phases
        base = cls(n_kernels=lc.n_kernels, forgetting=lc.forgetting,
                   kernel_width=lc.kernel_width, max_covariance=lc.max_covariance,
                   alpha_s=t.dmp.alpha_s, duration=steps * dt, dt=dt)
        return RegressionSettings(**{**asdict(base), **changes})


def regression_response(settings: RegressionSettings, epsilon: np.ndarray) -> np.ndarray:
    """The TP's online update (eqs 13-14 from w = 0, P = 1) over one movement.

    At every step the output is ``tau_f = predict(s)`` with the weights so
    far, then ``update(s, epsilon)``, as the execution loop does.

    Parameters
    ----------
    settings : RegressionSettings
    epsilon : ndarray, shape (n, R)
        The error it is driven with, one column per independent joint.

    Returns
    -------
    ndarray, shape (n, R)
        Its output tau_f.
    """
    from cmpx.primitives import TorquePrimitive

    epsilon = np.asarray(epsilon, float)
    n, R = epsilon.shape
    t = np.arange(n) * settings.dt
    s = np.exp(-settings.alpha_s * t / settings.duration)
    tp = TorquePrimitive(n_kernels=settings.n_kernels, n_joints=R, batch_size=1,
                         alpha_s=settings.alpha_s, width=settings.kernel_width,
                         forgetting=settings.forgetting, s_eps=float(s[-1]),
                         max_covariance=settings.max_covariance)
    out = np.empty_like(epsilon)
    for j in range(n):
        out[j] = tp.predict(s[j])[0]
        tp.update(s[j], epsilon[j][None])
    return out


def identify_regression(settings: RegressionSettings, bandwidth: float = 50.0,
                        realisations: int = 4, seed: int = SIGNAL_SEED) -> Fit:
    """Q of eq 17 for our regression, identified as the paper did for eq 20.

    The update is driven over one movement by a known error signal
    (:func:`band_limited_noise`) and a third-order transfer function (2
    zeros, 3 poles) is fitted from epsilon to tau_f.

    Parameters
    ----------
    settings : RegressionSettings
    bandwidth : float
        Of the error signal [rad/s].
    realisations : int
        Independent signals fitted together; as many others are held out.
    seed : int
        Of the signals.

    Returns
    -------
    Fit
        Q and its fit on the estimation and the held-out signals [%].
    """
    n = int(round(settings.duration / settings.dt)) + 1
    eps = band_limited_noise(n, bandwidth, settings.dt, 2 * realisations, seed)
    tau = regression_response(settings, eps)
    est, val = slice(0, realisations), slice(realisations, 2 * realisations)
    fit = fit_transfer_function(eps[:, est], tau[:, est], settings.dt, inits=(PAPER_Q,),
                                svf_bandwidths=(30.0,))
    return Fit(fit.tf, fit.fit_estimation,
               fit_percent(tau[:, val], fit.tf.simulate(eps[:, val], settings.dt)))


def regression_key(settings: RegressionSettings, bandwidth: float,
                   seed: int = SIGNAL_SEED) -> str:
    """The key of an identified Q.

    Parameters
    ----------
    settings : RegressionSettings
    bandwidth : float
        Of the error signal [rad/s].
    seed : int
        Of the signal.

    Returns
    -------
    str
        16 hex digits: a hash of the settings, the signal, the versions of
        the libraries (:func:`cmpx.provenance.library_versions`) and the
        source of the code that computes Q.
    """
    text = json.dumps({**asdict(settings), "bandwidth": float(bandwidth), "seed": int(seed),
                       **dict(_versions()), "code": _source_digest(_REGRESSION_MODULES)},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------
# P: the mechanism, identified from the simulated robot
# --------------------------------------------------------------------------


@dataclass
class PlantIdentification:
    """The identified closed loop and mechanism, with the data.

    Attributes
    ----------
    axis : str
        The axis of the 1-DOF loop (:data:`AXES`); about a rotation axis every
        unit below reads rad for m and Nm for N.
    closed_loop : Fit
        ``T = Y/U' = P/(1 + PC)``, fitted [m/N].
    plant : TransferFunction
        ``P = T/(1 - CT)``, the mechanism [m/N].
    controller : TransferFunction
        C, the controller's PD on the axis [N/m].
    task_inertia : float
        Lambda of the axis at the start pose [kg; kg m^2 about a rotation axis].
    t : ndarray, shape (n,)
        Time from the excitation's start [s].
    u, y : ndarray, shape (n, 3)
        The feed-forward force [N] and the tip's displacement [m]: column 0
        the chirp, column 1 a random force (estimation), column 2 another
        random force (held out).
    seconds : float
        The identification's wall time [s].
    fingerprint : str
        :func:`plant_fingerprint` of the configuration.
    """

    axis: str
    closed_loop: Fit
    plant: TransferFunction
    controller: TransferFunction
    task_inertia: float
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    seconds: float = 0.0
    fingerprint: str = ""

    def measured_response(self, nperseg: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """The non-parametric estimate of T from the two random forces, no model.

        Returns
        -------
        omega : ndarray, shape (m,)
            [rad/s].
        T : ndarray, complex, shape (m,)
            :func:`frequency_response_estimate` (Welch, H1).
        """
        return frequency_response_estimate(self.u[:, 1:], self.y[:, 1:],
                                           float(self.t[1] - self.t[0]), nperseg)

    def to_dict(self) -> dict[str, Any]:
        """Every coefficient and fit (not the data), for JSON."""
        return {"axis": self.axis, "fingerprint": self.fingerprint,
                "closed_loop": self.closed_loop.to_dict(), "plant": self.plant.to_dict(),
                "plant_poles": [str(np.round(p, 4)) for p in self.plant.poles],
                "controller": self.controller.to_dict(), "task_inertia": self.task_inertia,
                "seconds": self.seconds}


def _hole(conf: CmpxConf) -> np.ndarray:
    """The hole the identification's scene holds (the first selected one)."""
    return np.asarray(conf.task.positions[(conf.task.only or [0])[0]], dtype=float)


def plant_fingerprint(conf: CmpxConf, model=None) -> str:
    """The key of an identified P.

    Parameters
    ----------
    conf : CmpxConf
    model : mujoco.MjModel, optional
        The configuration's compiled scene (compiled here if not given).

    Returns
    -------
    str
        16 hex digits: a hash of the compiled MuJoCo scene (masses, joints,
        damping, friction, the start keyframe: any change of the physics),
        the hole, the controller's gains, the identification's settings, the
        versions of the libraries (:func:`cmpx.provenance.library_versions`)
        and the source of the code that computes P.
    """
    import mujoco

    from cmpx.sim.scene import compile_scene

    model = model if model is not None else compile_scene(conf.robot, conf.task)
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    st = conf.stability
    keys = {"controller": asdict(conf.controller), "tool_mass": conf.task.tool_mass,
            "hole": _hole(conf).tolist(), "axis": st.axis,
            "amplitude": st.amplitude_rot if is_rotational(st.axis) else st.amplitude,
            "bandwidth": st.bandwidth,
            "chirp": [st.chirp_duration, st.chirp_f0, st.chirp_f1],
            **dict(_versions()), "code": _source_digest(_PLANT_MODULES)}
    h = hashlib.sha256(buf.tobytes())
    h.update(json.dumps(keys, sort_keys=True).encode())
    return h.hexdigest()[:16]


def identify_plant(conf: CmpxConf, settle: float = 1.0) -> PlantIdentification:
    """Identify ``T = P/(1 + PC)`` on the simulated robot and derive P.

    Three simulations of the scene (no contact: the start pose is far above
    the hole) are held at the start pose by the compliant controller of eq
    11, with the tool's weight fed forward; after ``settle`` s a feed-forward
    force U' along ``stability.axis`` is applied at the tip as
    ``tau_f = J^T U'`` (as the TP's torque acts; about a rotation axis a
    torque through the angular rows of J, amplitude ``amplitude_rot`` Nm,
    Y the tip's rotation angle and C = kp_rot + K_d s): a logarithmic chirp
    (``chirp_f0`` .. ``chirp_f1`` Hz over ``chirp_duration`` s, amplitude
    ``amplitude`` N) and two band-limited Gaussian forces (``bandwidth``
    rad/s, standard deviation amplitude/2, seed :data:`SIGNAL_SEED`). Y is
    the tip position along the axis minus its value when the excitation
    starts. T, third order without zeros, is fitted to the chirp and the
    first random force by output error; the second is held out.

    Parameters
    ----------
    conf : CmpxConf
        The robot, controller, task and ``stability`` sections are used.
    settle : float
        Time the controller holds the pose before the excitation [s].

    Returns
    -------
    PlantIdentification

    Raises
    ------
    RuntimeError
        When a simulation diverges.
    """
    from scipy import signal  # imported when needed: ~0.3 s

    from cmpx.control import critical_damping, impedance_torque, orientation_error, task_inertia
    from cmpx.sim.batch import SceneBatch
    from cmpx.sim.scene import PEG_DOWN_MAT, compile_scene
    from cmpx.task_model import find_task
    from cmpx.tasks.peg_in_hole import impedance_gains

    start = time.perf_counter()
    st_conf = conf.stability
    axis = AXES[st_conf.axis]
    rotational = is_rotational(st_conf.axis)
    amplitude = st_conf.amplitude_rot if rotational else st_conf.amplitude
    model = compile_scene(conf.robot, conf.task)
    gains = impedance_gains(conf.controller)
    dt = float(model.opt.timestep)
    n0, n = int(round(settle / dt)), int(round(st_conf.chirp_duration / dt))
    t = np.arange(n) * dt
    chirp = amplitude * signal.chirp(t, f0=st_conf.chirp_f0, t1=t[-1], f1=st_conf.chirp_f1,
                                     method="logarithmic", phi=-90.0)
    noise = 0.5 * amplitude * band_limited_noise(n, st_conf.bandwidth, dt, 2, SIGNAL_SEED)
    u = np.column_stack([chirp, noise])
    B = u.shape[1]
    scene, positions = find_task(conf.task).scene, np.tile(_hole(conf), (B, 1))
    sim = SceneBatch(model, positions, nthread=conf.nthread,  # the task's bodies placed
                     placement=scene.placement(model, positions),
                     depth_site=scene.depth_site_id(model))
    sim.reset()
    st = sim.state()
    p_d = st.p.copy()
    Lambda, _ = task_inertia(st.J, st.M)
    kd = float(critical_damping(Lambda, gains.stiffness, gains.damping_ratio)[0, axis, axis])
    # The feed-forward wrench: the tool's weight, plus U' on the axis (a force
    # [N] or, about a rotational axis, a torque [Nm]).
    rows = 6 if rotational else 3
    weight = np.zeros((B, rows))
    weight[:, 2] = 9.81 * conf.task.tool_mass
    zeros6 = np.zeros((B, 6))
    y = np.zeros((n, B))
    for j in range(n0 + n):
        st = sim.state()
        e = np.concatenate([p_d - st.p, orientation_error(PEG_DOWN_MAT, st.R)], axis=1)
        force = weight.copy()
        if j >= n0:
            force[:, axis] += u[j - n0]
            # about a rotational axis Y is the tip's rotation angle: the
            # orientation error is the rotation taking the tip back, so minus it
            y[j - n0] = -e[:, axis] if rotational else st.p[:, axis]
        tau_f = np.einsum("bki,bk->bi", st.J[:, :rows], force)
        out = impedance_torque(gains, st.J, st.M, e, -st.v, zeros6, st.q_dot, tau_f,
                               sim.tau_limit)
        sim.step(out.tau_u)
    if sim.failed.any():
        raise RuntimeError(f"the identification simulation diverged: {sim.reason}")
    y = y - y[0]
    C = pd_controller(gains.kp_rot if rotational else gains.kp_pos, kd)
    m = float(Lambda[0, axis, axis])
    # Start: the rigid body under the PD, 1/(Lambda s^2 + K_d s + K_p), with a 300 rad/s lag.
    rigid = closed_loop(TransferFunction((1.0,), (m, 0.0, 0.0)), C)
    rigid = TransferFunction(rigid.num, tuple(np.polymul(rigid.den, [1 / 300, 1.0])))
    fit = fit_transfer_function(u[:, :2], y[:, :2], dt, n_zeros=0, inits=(rigid,),
                                svf_bandwidths=(30.0,))
    fit = Fit(fit.tf, fit.fit_estimation, fit_percent(y[:, 2], fit.tf.simulate(u[:, 2], dt)))
    return PlantIdentification(
        axis=st_conf.axis, closed_loop=fit, plant=plant_from_closed_loop(fit.tf, C),
        controller=C, task_inertia=m, t=t, u=u, y=y, seconds=time.perf_counter() - start,
        fingerprint=plant_fingerprint(conf, model))
