"""One execution (epoch) of a CMP on a batch of simulations: the 1 kHz loop.

Each step: read the tip state of every simulation, form the task-space error
against the DMP's reference, evaluate the torque primitive (eq 12) as tau_f,
apply the impedance law (eq 11), optionally update the TP online by eqs 13-14
with the feedback error of eq 15, and step the physics. Everything inside the
loop is numpy over the batch axis.

e_p of eq 21 is summed over every step of the execution: sum_j ||p_d(j) - p(j)||
[m]; e.g. a mean error of 2.5 mm over 4001 steps is e_p = 10.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cmpx.control import ImpedanceGains, impedance_torque, orientation_error
from cmpx.primitives import TorquePrimitive, feedback_error
from cmpx.sim.batch import SceneBatch
from cmpx.sim.scene import PEG_DOWN_MAT
from cmpx.tasks.peg_in_hole import Reference

#: The per-step signals an execution records, with their per-simulation shapes.
LOG_FIELDS = {
    "t": (),
    "q": (7,),
    "q_dot": (7,),
    "tau_u": (7,),
    "tau_f": (7,),
    "p": (3,),
    "p_d": (3,),
    "e": (3,),
    "e_rot": (3,),
    "contact_force": (),
    "depth": (),
}


@dataclass(frozen=True)
class LearningGains:
    """alpha_t, beta_t of eq 15."""

    alpha_t: float
    beta_t: float


@dataclass
class Execution:
    """What one execution of B simulations produced.

    e_p: eq 21 per simulation (B,) [m, summed over steps]; mean_error,
    max_error: (B,) [m]; max_contact_force: (B,) [N]; final_depth: (B,) [m];
    saturated_steps: (B,) joint-steps whose torque hit a limit; failed (B,) and
    reason: simulations that diverged; log: per-step arrays (B, K, ...) every
    ``log_stride`` steps, keys LOG_FIELDS.
    """

    e_p: np.ndarray
    mean_error: np.ndarray
    max_error: np.ndarray
    max_contact_force: np.ndarray
    final_depth: np.ndarray
    saturated_steps: np.ndarray
    failed: np.ndarray
    reason: list[str]
    log: dict[str, np.ndarray] = field(default_factory=dict)


def execute(
    sim: SceneBatch,
    ref: Reference,
    gains: ImpedanceGains,
    tp: TorquePrimitive | None = None,
    learning: LearningGains | None = None,
    log_stride: int = 1,
) -> Execution:
    """Run the reference once on every simulation of ``sim`` from the start pose.

    Args:
        sim: the batch (B simulations); reset here.
        ref: the desired motion, (B, T, 3) per signal.
        gains: the impedance gains of eq 11.
        tp: the torque primitive over the batch (its batch size B), or None for
            tau_f = 0.
        learning: gains of eq 15 to update ``tp`` online (eqs 13-14); None to
            execute without learning.
        log_stride: record every this many steps (1: the full 1 kHz).
    """
    B, T = sim.nsim, ref.n_steps
    if ref.p.shape[0] != B:
        raise ValueError(f"reference has {ref.p.shape[0]} simulations, the batch {B}")
    if learning is not None and tp is None:
        raise ValueError("learning needs a torque primitive")
    n_log = (T + log_stride - 1) // log_stride
    log = {k: np.zeros((B, n_log, *shape)) for k, shape in LOG_FIELDS.items()}
    e_p = np.zeros(B)
    max_error = np.zeros(B)
    max_force = np.zeros(B)
    saturated = np.zeros(B, dtype=np.int64)
    zeros6 = np.zeros((B, 6))
    tau_zero = np.zeros((B, sim.model.nu))
    R_d = PEG_DOWN_MAT

    sim.reset()
    for j in range(T):
        st = sim.state()
        e_pos = ref.p[:, j] - st.p
        e_rot = orientation_error(R_d, st.R)
        e = np.concatenate([e_pos, e_rot], axis=1)
        e_dot = np.concatenate([ref.pd[:, j] - st.v[:, :3], -st.v[:, 3:]], axis=1)
        s = ref.s[j]
        tau_f = tp.predict(s) if tp is not None else tau_zero
        out = impedance_torque(gains, st.J, st.M, e, e_dot, zeros6, st.q_dot, tau_f,
                               sim.tau_limit)
        if learning is not None:
            eps = feedback_error(st.J[:, :3], ref.p[:, j], st.p, ref.pd[:, j], st.v[:, :3],
                                 learning.alpha_t, learning.beta_t)
            tp.update(s, eps)
        norm = np.sqrt(np.einsum("bi,bi->b", e_pos, e_pos))
        e_p += norm
        np.maximum(max_error, norm, out=max_error)
        np.maximum(max_force, st.contact_force, out=max_force)
        saturated += out.saturated.sum(axis=1)
        if j % log_stride == 0:
            k = j // log_stride
            log["t"][:, k] = ref.t[j]
            log["q"][:, k], log["q_dot"][:, k] = st.q, st.q_dot
            log["tau_u"][:, k], log["tau_f"][:, k] = out.tau_u, tau_f
            log["p"][:, k], log["p_d"][:, k] = st.p, ref.p[:, j]
            log["e"][:, k], log["e_rot"][:, k] = e_pos, e_rot
            log["contact_force"][:, k], log["depth"][:, k] = st.contact_force, st.depth
        sim.step(out.tau_u)
    final = sim.state()
    return Execution(
        e_p=e_p,
        mean_error=e_p / T,
        max_error=max_error,
        max_contact_force=max_force,
        final_depth=final.depth,
        saturated_steps=saturated,
        failed=sim.failed.copy(),
        reason=list(sim.reason),
        log=log,
    )
