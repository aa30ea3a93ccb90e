"""Rollouts: many fixed torque primitives executed as one batch, their e_p (eq 21).

A rollout is one execution of a hole's DMP under the compliant controller
(eq 11) with a given TP as tau_f (eq 12) and learning switched off: the TP
stays as it was sampled for the whole execution. Everything else is the
learner's: the scene, the references, the gains, this seed's joint friction,
the sensor noise and the execution code (:func:`cmpx.execution.execute`, the
native loop when it applies). A whole population, every sample of every
hole, is one ``mujoco.batch.Batch``.

The sensor noise of rollout r of a hole is the learner's draw for epoch r of
that hole (its generator seeded by (seed, hole, r)), so the r-th rollout and
the r-th ILC epoch of a hole see the same noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cmpx.execution import execute
from cmpx.learner import Setup


@dataclass
class Rollouts:
    """What a batch of R rollouts produced.

    Attributes
    ----------
    e_p : ndarray, shape (R,)
        eq 21 [m, summed over the steps of the execution]; NaN where the
        simulation failed.
    failed : ndarray of bool, shape (R,)
    reason : list of str, length R
    """

    e_p: np.ndarray
    failed: np.ndarray
    reason: list[str]


def run_rollouts(setup: Setup, holes: list[int], weights: np.ndarray,
                 numbers: list[int]) -> Rollouts:
    """Execute R fixed TPs, each at its hole, in one batch.

    Parameters
    ----------
    setup : Setup
        The learner's scene, references, gains and noise.
    holes : list of int, length R
        Indices into ``task.holes`` (repeated: a population per hole).
    weights : ndarray, shape (R, N, M)
        The TP of each rollout [Nm].
    numbers : list of int, length R
        Each rollout's number (1-based) among its hole's rollouts: the epoch
        of its sensor-noise draw.

    Returns
    -------
    Rollouts
    """
    holes = [int(h) for h in holes]
    if not (len(holes) == len(weights) == len(numbers)):
        raise ValueError(f"{len(holes)} holes, {len(weights)} TPs and {len(numbers)} numbers")
    sim = setup.scene_batch(holes)
    tp = setup.torque_primitive(len(holes))
    tp.weights = np.asarray(weights, dtype=float)
    ref = setup.reference.take(holes)
    draws = [setup.sensor_noise([h], r) for h, r in zip(holes, numbers, strict=True)]
    noise = None if draws[0] is None else tuple(
        np.concatenate([d[k] for d in draws], axis=1) for k in (0, 1))
    # learning=None: the TP is fixed; one log sample per execution (only e_p is used)
    ex = execute(sim, ref, setup.gains, tp, None, log_stride=ref.n_steps, noise=noise,
                 engine=setup.engine)
    e_p = np.where(ex.failed, np.nan, ex.e_p)
    return Rollouts(e_p=e_p, failed=ex.failed.copy(), reason=list(ex.reason))
