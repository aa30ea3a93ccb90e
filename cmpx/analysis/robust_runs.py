"""The robust law's in-process runs: where the peg enters the hole, and its TP held fixed.

Both learn with cmpx's own learner (:func:`cmpx.learner.learn_holes`) at all
13 holes, the robust law learning on past e_c for
:data:`cmpx.analysis.robust.EPOCHS` epochs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from cmpx.analysis.robust import EPOCHS, HELD_COLUMNS, HELD_SEEDS

#: The friction settings of ``entry.csv``: label -> Hydra overrides.
FRICTION = {"configured": [], "none": ["robot.frictionloss=0"]}
ENTRY_COLUMNS = ["friction", "hole", "epoch", "e_p", "max_contact_force_n", "entry_t",
                 "lateral_x_mm", "lateral_y_mm", "roll_mrad", "pitch_mrad", "yaw_mrad",
                 "corner_margin_mm"]


def entry_rows(report, task, label: str) -> list[dict]:
    """The peg at the first logged step with the tip below the hole's top.

    Parameters
    ----------
    report : EpochReport
        One epoch of :func:`cmpx.learner.learn_holes` (its ``on_epoch``), the
        log at every step.
    task : TaskConf
        The task (holes, peg size, clearance).
    label : str
        The friction setting, copied to ``friction``.

    Returns
    -------
    list of dict
        One row (ENTRY_COLUMNS) per simulation of the epoch: the tip's lateral
        error [mm], its orientation error (the rotation vector of eq 11's
        orientation error, about the world's x, y, z) [mrad] and the margin of
        the peg's bottom corners to the opening [mm] (the half-opening less
        the largest |x| or |y| of a corner from the hole's axis; below 0 the
        corner is over the chamfer); only e_p and the contact force when the
        peg never entered.
    """
    from cmpx.control.impedance import OrientationError
    from cmpx.sim.scene import PEG_DOWN_MAT

    ex = report.execution
    log = ex.log
    half = task.peg_size / 2
    opening = half + task.clearance
    corners = np.array([[sx * half, sy * half, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    rows = []
    for b, hole in enumerate(report.holes):
        inside = np.flatnonzero(log["depth"][b] > 0)
        row = {"friction": label, "hole": int(hole), "epoch": int(report.epochs[b]),
               "e_p": float(ex.e_p[b]), "max_contact_force_n": float(ex.max_contact_force[b])}
        if inside.size == 0:  # the peg never entered
            rows.append(row)
            continue
        j = int(inside[0])
        p, centre = log["p"][b, j], np.asarray(task.holes[int(hole)], dtype=float)
        # The tip's orientation from the logged error: R = exp(-e_rot) R_d.
        e_rot = log["e_rot"][b, j]
        R = _rotation(-e_rot) @ PEG_DOWN_MAT
        assert np.allclose(OrientationError(PEG_DOWN_MAT)(R[None])[0], e_rot, atol=1e-5)
        reach = np.abs((p + corners @ R.T)[:, :2] - centre).max()
        row.update({"entry_t": float(log["t"][b, j]),
                    "lateral_x_mm": 1e3 * float(p[0] - centre[0]),
                    "lateral_y_mm": 1e3 * float(p[1] - centre[1]),
                    "roll_mrad": 1e3 * float(e_rot[0]), "pitch_mrad": 1e3 * float(e_rot[1]),
                    "yaw_mrad": 1e3 * float(e_rot[2]),
                    "corner_margin_mm": 1e3 * float(opening - reach)})
        rows.append(row)
    return rows


def _rotation(v: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (axis times angle) [rad]."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v).as_matrix()


def entry_table() -> pd.DataFrame:
    """``entry.csv``: the robust law's long run at every hole with the log at 1 kHz,
    once per setting of FRICTION, one row per (friction, hole, epoch) of
    :func:`entry_rows`.

    Returns
    -------
    DataFrame
        Columns ENTRY_COLUMNS, sorted by friction, hole and epoch.
    """
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup, learn_holes
    from cmpx.protocols import zeros

    rows: list[dict] = []
    for label, overrides in FRICTION.items():
        conf = compose_conf(["learner=robust", "learner.stop_at_e_c=false",
                             f"learner.max_epochs={EPOCHS}", "log.rate_hz=1000", *overrides])
        setup = Setup.from_conf(conf)
        holes = list(range(len(conf.task.holes)))
        learn_holes(setup, holes, zeros(setup, len(holes)), "zero",
                    on_epoch=lambda r, c=conf, lb=label: rows.extend(entry_rows(r, c.task, lb)))
    return pd.DataFrame(rows, columns=ENTRY_COLUMNS).sort_values(
        ["friction", "hole", "epoch"], kind="stable")


def held_fixed_table() -> pd.DataFrame:
    """``held_fixed.csv``: what the sensor noise alone does at the floor.

    At each seed of HELD_SEEDS the robust law learns its EPOCHS epochs, and
    then its TP after the last is held fixed (no learning, no filter) and
    executed EPOCHS more times, each with that epoch's fresh draw of the
    sensor noise (epochs EPOCHS + 1 .. 2 EPOCHS of the seed's stream).

    Returns
    -------
    DataFrame
        Columns HELD_COLUMNS; ``phase`` ``learning`` or ``held fixed``.
    """
    from cmpx.analysis.compose import compose_conf
    from cmpx.execution import LearningGains
    from cmpx.learner import Setup, learn_holes
    from cmpx.protocols import zeros

    frames = []
    for seed in HELD_SEEDS:
        common = ["learner=robust", "learner.stop_at_e_c=false", f"learner.max_epochs={EPOCHS}",
                  f"seed={seed}"]
        setup = Setup.from_conf(compose_conf(common))
        holes = list(range(len(setup.holes)))
        learned = learn_holes(setup, holes, zeros(setup, len(holes)), "zero")
        held = Setup.from_conf(compose_conf([*common, "learner.q_filter_cutoff=null"]))
        # Epochs 51-100 of the seed's noise stream: draws the learning never saw.
        draw = held.sensor_noise
        held.sensor_noise = lambda h, epoch, draw=draw: draw(h, epoch + EPOCHS)
        fixed = learn_holes(held, holes, np.stack([r.last_weights for r in learned]),
                            "robust law, epoch 50", learning=LearningGains(0.0, 0.0, 0.0, 0.0))
        e_c = setup.e_c_of(holes)
        for phase, results, first in (("learning", learned, 1), ("held fixed", fixed, EPOCHS + 1)):
            for r in results:
                frames.append(pd.DataFrame({
                    "seed": seed, "phase": phase, "hole": r.hole,
                    "epoch": np.arange(first, first + len(r.e_p)), "e_p": r.e_p,
                    "e_c": e_c[r.hole]}))
    return pd.concat(frames)[HELD_COLUMNS]
