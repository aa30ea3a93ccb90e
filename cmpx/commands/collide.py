"""``cmpx collide``: the compliant CMP and stiff impedance control meet an unforeseen obstacle.

Section V of the paper: "If CMPs are combined with low-gain impedance control,
the interaction forces in case of collision with unforeseen objects will be
significantly smaller compared to high-gain impedance control with similar
tracking performance."

1. The TP of hole ``collide.hole`` is learned as in protocol (a), from zero,
   under the compliant ``controller`` and WITHOUT the obstacle (learn_holes).
2. Free motion (no obstacle): the learned CMP (compliant gains + that TP,
   learning off) and, without a TP, every stiff gain of
   ``collide.stiff_kp_pos`` (kp_rot scaled with kp_pos as the compliant
   controller's ratio) and the compliant gains alone. The stiff gain whose
   mean tracking error is nearest the CMP's is the one compared.
3. The same executions once more with the obstacle of
   :mod:`cmpx.tasks.collision` on the path; the forces on it are measured.

Writes ``collide.csv`` (one row per controller; ``role`` says which are the
compared pair) and ``collide.png`` (contact force over time for the pair, the
impact zoomed, and the tracking error with and without the obstacle) into the
run directory, prints the table and the figure's path.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cmpx.commands import InputError
from cmpx.config import CmpxConf
from cmpx.control import ImpedanceGains
from cmpx.execution import Execution, execute
from cmpx.learner import HoleResult, Setup, learn_holes
from cmpx.output.atomic import atomic_open
from cmpx.primitives import TorquePrimitive
from cmpx.sim.batch import SceneBatch
from cmpx.tasks import collision

COLUMNS = (
    "role", "controller", "kp_pos", "kp_rot", "torque_primitive", "tp_epochs", "tp_converged",
    "free_mean_error_mm", "free_max_error_mm", "obstacle_mean_error_mm",
    "onset_s", "contact_duration_s", "peak_force_n", "impact_peak_n", "mean_force_n",
    "impulse_ns", "peak_tool_touch_n", "peak_resultant_n", "peak_arm_n",
    "max_penetration_mm", "contact_stiffness_n_per_m", "saturated_steps", "failed", "reason",
)
#: Roles: the two compared, the other stiff gains searched, the compliant gains alone.
CMP, STIFF, CANDIDATE, BARE = "cmp", "stiff", "stiff candidate", "compliant, no TP"


@dataclass
class Run:
    """One controller, executed without and with the obstacle.

    Attributes
    ----------
    role : str
        One of ``CMP``, ``STIFF``, ``CANDIDATE``, ``BARE``.
    name : str
        The controller's name in the table.
    gains : ImpedanceGains
        Its gains of eq 11.
    weights : ndarray, shape (N, M), or None
        Its torque primitive's weights (eq 12) [Nm], or None for none.
    free : Execution or None
        The execution without the obstacle (one simulation).
    hit : Execution or None
        The execution with the obstacle.
    forces : ObstacleForces or None
        What the obstacle's sensors recorded during ``hit``, shape (1, T).
    """

    role: str
    name: str
    gains: ImpedanceGains
    weights: np.ndarray | None  # the TP (N, M), or None
    free: Execution | None = None
    hit: Execution | None = None
    forces: collision.ObstacleForces | None = None

    @property
    def failed(self) -> bool:
        """Whether either execution diverged."""
        return bool(self.free.failed[0] or self.hit.failed[0])

    @property
    def reason(self) -> str:
        """Why the first diverged execution diverged ("" if none did)."""
        return self.free.reason[0] or self.hit.reason[0]


@dataclass
class CollideReport:
    """What ``cmpx collide`` measured.

    Attributes
    ----------
    conf : CmpxConf
        The config of the run (``learner.max_epochs`` set to ``collide.max_epochs``).
    obstacle : Obstacle
        The obstacle placed on the path.
    learned : HoleResult
        The learning of the CMP's torque primitive.
    runs : list of Run
        Every controller executed, the CMP first.
    stiff : Run
        The stiff gain compared with the CMP (nearest in free-motion error).
    rows : list of dict
        The rows of ``collide.csv`` (keys ``COLUMNS``), the compared pair first.
    t : ndarray, shape (T,)
        Times of the reference [s].
    """

    conf: CmpxConf
    obstacle: collision.Obstacle
    learned: HoleResult
    runs: list[Run]
    stiff: Run
    rows: list[dict]
    t: np.ndarray

    @property
    def failed(self) -> list[Run]:
        """The controllers whose execution diverged."""
        return [r for r in self.runs if r.failed]


def run(conf: CmpxConf, out_dir: Path) -> None:
    """Run ``cmpx collide``: learn the TP, execute every controller, write the CSV and figure.

    Parameters
    ----------
    conf : CmpxConf
        The composed config; ``conf.collide`` describes the obstacle and the
        stiff gains.
    out_dir : Path
        The run directory; ``collide.csv`` and ``collide.png`` go there.

    Raises
    ------
    InputError
        If ``collide.hole`` is out of range or the obstacle cannot be placed.
    RuntimeError
        If learning diverges, the obstacle's sensors missed steps, or an
        execution diverged (after the outputs are written, with the failed
        rows marked).
    """
    start = time.perf_counter()
    report = compute(conf)
    figure = write(report, out_dir)
    wall = time.perf_counter() - start
    print(format(report))
    print(f"figure: {figure}  (docs/collide.md shows the committed copy, results/collide.png)")
    print(f"wall time {wall:.1f} s; outputs in {out_dir}")
    failed = report.failed
    if failed:
        raise RuntimeError(f"{len(failed)} simulation(s) diverged ({failed[0].name} "
                           f"kp_pos={failed[0].gains.kp_pos:g}): {failed[0].reason}; "
                           "their rows are marked failed in collide.csv")


def compute(conf: CmpxConf) -> CollideReport:
    """Learn the TP without the obstacle, then execute every controller without and with it.

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    CollideReport

    Raises
    ------
    InputError
        If ``collide.hole`` is out of range or the obstacle cannot be placed.
    RuntimeError
        If learning diverges or the obstacle's sensors missed steps.
    """
    cc = conf.collide
    if cc.hole >= len(conf.task.holes):
        raise InputError(f"collide.hole: index {cc.hole} out of range for "
                         f"{len(conf.task.holes)} holes (0..{len(conf.task.holes) - 1})")
    conf = dataclasses.replace(conf, learner=dataclasses.replace(conf.learner,
                                                                 max_epochs=cc.max_epochs))
    setup = Setup.from_conf(conf)
    try:
        obstacle = collision.place_obstacle(
            conf.task, setup.holes[cc.hole], cc.at, cc.thickness, cc.width, cc.above_path,
            solref=cc.solref, solimp=cc.solimp, friction=cc.friction)
    except ValueError as exc:
        raise InputError(f"collide: {exc}") from None
    obstacle_model = collision.compile_with_obstacle(conf.robot, conf.task, obstacle)
    learned = learn_holes(setup, [cc.hole], np.zeros((1, conf.learner.n_kernels,
                                                      setup.model.nu)), "zero")[0]
    if learned.failed:
        raise RuntimeError(f"learning hole {cc.hole} diverged: {learned.reason}")
    runs = [Run(CMP, "compliant CMP", setup.gains, learned.weights)]
    ratio = conf.controller.kp_rot / conf.controller.kp_pos
    for kp in cc.stiff_kp_pos:
        gains = dataclasses.replace(setup.gains, kp_pos=float(kp), kp_rot=float(kp) * ratio)
        runs.append(Run(CANDIDATE, "stiff", gains, None))
    runs.append(Run(BARE, "compliant", setup.gains, None))
    _execute(setup, runs, obstacle_model)
    cmp_error = runs[0].free.mean_error[0]
    candidates = [r for r in runs if r.role == CANDIDATE]
    chosen = min(candidates, key=lambda r: abs(r.free.mean_error[0] - cmp_error))
    chosen.role = STIFF
    rows = [_row(r, learned, conf.robot.timestep, cc.impact_window) for r in runs]
    rows.sort(key=lambda row: (CMP, STIFF, CANDIDATE, BARE).index(row["role"]))
    return CollideReport(conf, obstacle, learned, runs, chosen, rows, setup.reference.t)


def _execute(setup: Setup, runs: list[Run], obstacle_model) -> None:
    """Each controller of ``runs`` without and with the obstacle (fills free, hit, forces)."""
    conf = setup.conf
    hole = conf.collide.hole
    ref = setup.reference.take([hole])
    holes = setup.holes[[hole]]
    # The robot the TP was learned on (this seed's friction), with sensor noise
    # of an execution after learning: the same draw for every controller.
    friction = setup.friction[None, :]
    noise = setup.sensor_noise([hole], epoch=0)
    for r in runs:  # the TP is executed as learned: learning=None
        r.free = execute(SceneBatch(setup.model, holes, nthread=conf.nthread,
                                    frictionloss=friction),
                         ref, r.gains, _torque_primitive(setup, r.weights), noise=noise,
                         engine=conf.engine)
        sim = collision.ObstacleBatch(obstacle_model, holes, nthread=conf.nthread,
                                      frictionloss=friction)
        # the obstacle's forces are recorded step by step in Python: its own loop
        r.hit = execute(sim, ref, r.gains, _torque_primitive(setup, r.weights), noise=noise,
                        engine="numpy" if conf.engine == "numpy" else "auto")
        r.forces = sim.forces()
        if r.forces.normal.shape[1] != ref.n_steps:  # the hook: execute() steps sim.step
            raise RuntimeError(f"the obstacle's sensors recorded {r.forces.normal.shape[1]} "
                               f"steps of {ref.n_steps}: execute() bypassed SceneBatch.step")


def write(report: CollideReport, out_dir: Path) -> Path:
    """``collide.csv`` and ``collide.png`` into ``out_dir``; the figure's path.

    Parameters
    ----------
    report : CollideReport
    out_dir : Path
        The run directory.

    Returns
    -------
    Path
        ``collide.png``.
    """
    out_dir = Path(out_dir)
    _write_csv(out_dir / "collide.csv", report.rows)
    figure = out_dir / "collide.png"
    plot(figure, report.runs[0], report.stiff, report.t, report.conf.robot.timestep,
         report.obstacle, report.conf)
    return figure


def format(report: CollideReport) -> str:
    """The table ``cmpx collide`` prints (:func:`format_table` of the report).

    Parameters
    ----------
    report : CollideReport

    Returns
    -------
    str
    """
    return format_table(report.rows, report.conf, report.obstacle, report.learned)


def _torque_primitive(setup: Setup, weights: np.ndarray | None) -> TorquePrimitive | None:
    if weights is None:
        return None
    tp = setup.torque_primitive(1)
    tp.weights = weights[None]
    return tp


def _row(r: Run, learned: HoleResult, dt: float, window: float) -> dict:
    f = r.forces
    m = collision.collision_metrics(f.normal[0], dt, window)
    has_tp = r.weights is not None
    return {
        "role": r.role, "controller": r.name, "kp_pos": r.gains.kp_pos, "kp_rot": r.gains.kp_rot,
        "torque_primitive": has_tp,
        "tp_epochs": learned.epochs if has_tp else 0,
        "tp_converged": learned.converged if has_tp else "",
        "free_mean_error_mm": 1e3 * r.free.mean_error[0],
        "free_max_error_mm": 1e3 * r.free.max_error[0],
        "obstacle_mean_error_mm": 1e3 * r.hit.mean_error[0],
        "onset_s": m.onset, "contact_duration_s": m.duration,
        "peak_force_n": m.peak, "impact_peak_n": m.impact_peak, "mean_force_n": m.mean,
        "impulse_ns": m.impulse,
        "peak_tool_touch_n": float(f.tool_touch[0].max(initial=0.0)),
        "peak_resultant_n": float(f.total[0].max(initial=0.0)),
        "peak_arm_n": float(f.arm[0].max(initial=0.0)),
        "max_penetration_mm": 1e3 * float(f.depth[0].max(initial=0.0)),
        "contact_stiffness_n_per_m": collision.contact_stiffness(f.normal[0], f.depth[0]),
        "saturated_steps": int(r.hit.saturated_steps[0]),
        "failed": r.failed, "reason": r.reason,
    }


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: repr(float(v)) if isinstance(v, float) else v
                             for k, v in row.items()})


def format_table(rows: list[dict], conf: CmpxConf, obstacle: collision.Obstacle,
                 learned: HoleResult) -> str:
    """The table ``cmpx collide`` prints.

    Parameters
    ----------
    rows : list of dict
        The rows of ``collide.csv`` (keys ``COLUMNS``), the compared CMP and
        stiff pair first.
    conf : CmpxConf
        The config of the run.
    obstacle : Obstacle
        The obstacle.
    learned : HoleResult
        The learning of the CMP's torque primitive.

    Returns
    -------
    str
        The table, lines joined by newlines; forces in [N], impulse in
        [N s], errors in [mm].
    """
    cc = conf.collide
    x, y = conf.task.holes[cc.hole]
    hx, hy, hz = obstacle.half_size
    tp = (f"learned in {learned.epochs} epochs" if learned.converged
          else f"NOT converged in {learned.epochs} epochs (its last weights used)")
    lines = [
        f"collide: hole {cc.hole} ({x:.3f}, {y:.3f}); obstacle {200 * hx:.1f} x {200 * hy:.1f} x "
        f"{200 * hz:.1f} cm on the table at {100 * cc.at:.0f}% of the approach, top "
        f"{100 * cc.above_path:.0f} cm above the path; contact solref {cc.solref}; TP {tp}",
        "  force: sum of the normal forces of every contact on the obstacle (tool and links)",
        f"  {'role':<17} {'kp_pos':>6}  {'TP':>3}  {'free err mean/max mm':>20}  "
        f"{'peak N':>7} {'impact N':>8} {'mean N':>7} {'impulse Ns':>10}  {'links N':>7}  "
        f"{'sat':>5}",
    ]
    for r in rows:
        lines.append(
            f"  {r['role']:<17} {r['kp_pos']:6.0f}  {'yes' if r['torque_primitive'] else 'no':>3}  "
            f"{r['free_mean_error_mm']:9.2f} / {r['free_max_error_mm']:7.2f}  "
            f"{r['peak_force_n']:7.1f} {r['impact_peak_n']:8.1f} {r['mean_force_n']:7.1f} "
            f"{r['impulse_ns']:10.1f}  {r['peak_arm_n']:7.1f}  {r['saturated_steps']:5d}"
            + ("  FAILED" if r["failed"] else ""))
    a, b = rows[0], rows[1]
    if a["peak_force_n"] > 0 and a["impulse_ns"] > 0 and a["mean_force_n"] > 0:
        lines.append(
            f"  stiff / CMP: peak x{b['peak_force_n'] / a['peak_force_n']:.2f}, impact "
            f"x{b['impact_peak_n'] / a['impact_peak_n']:.2f}, mean "
            f"x{b['mean_force_n'] / a['mean_force_n']:.2f}, impulse "
            f"x{b['impulse_ns'] / a['impulse_ns']:.2f}; free-motion mean error "
            f"{b['free_mean_error_mm']:.2f} vs {a['free_mean_error_mm']:.2f} mm")
    return "\n".join(lines)


def plot(path: Path, cmp: Run, stiff: Run, t: np.ndarray, dt: float,
         obstacle: collision.Obstacle, conf: CmpxConf) -> None:
    """Plot the contact force over the run and zoomed on the impact, and the tracking error.

    Parameters
    ----------
    path : Path
        The PNG file to write.
    cmp, stiff : Run
        The compared pair, each executed without and with the obstacle.
    t : ndarray, shape (T,)
        Times of the reference [s].
    dt : float
        Timestep [s].
    obstacle : Obstacle
        The obstacle (for the title).
    conf : CmpxConf
        The config of the run (``collide.hole``, ``collide.impact_window``).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 7.5), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax_force = fig.add_subplot(grid[0, :])
    ax_zoom = fig.add_subplot(grid[1, 0])
    ax_err = fig.add_subplot(grid[1, 1])
    styles = ((cmp, "tab:blue", f"compliant CMP ({cmp.gains.kp_pos:g} N/m + learned TP)"),
              (stiff, "tab:red", f"stiff ({stiff.gains.kp_pos:g} N/m, no TP)"))
    onsets = []
    for r, color, label in styles:
        force = r.forces.normal[0]
        ts = np.arange(len(force)) * dt
        m = collision.collision_metrics(force, dt, conf.collide.impact_window)
        ax_force.plot(ts, force, color=color, lw=1.2,
                      label=f"{label}: peak {m.peak:.0f} N, mean {m.mean:.0f} N, "
                            f"impulse {m.impulse:.0f} N s")
        ax_zoom.plot(ts, force, color=color, lw=1.2)
        if np.isfinite(m.onset):
            onsets.append(m.onset)
        e_free = 1e3 * np.linalg.norm(r.free.log["e"][0], axis=1)
        e_hit = 1e3 * np.linalg.norm(r.hit.log["e"][0], axis=1)
        ax_err.plot(t, e_free, color=color, lw=1.2,
                    label=f"free motion (mean {1e3 * r.free.mean_error[0]:.1f} mm)")
        ax_err.plot(t, e_hit, color=color, lw=1.0, ls="--",
                    label="with the obstacle" if r is cmp else None)
    if onsets:
        t0 = min(onsets)
        ax_zoom.set_xlim(t0 - 0.02, t0 + 0.3)
        ax_zoom.axvspan(t0, t0 + conf.collide.impact_window, color="0.9", zorder=0,
                        label=f"impact window ({1e3 * conf.collide.impact_window:.0f} ms)")
        ax_zoom.legend(loc="lower right", fontsize=8)
    for ax in (ax_force, ax_zoom):
        ax.set_xlabel("t [s]")
        ax.set_ylabel("contact force on the obstacle [N]")
        ax.grid(alpha=0.3)
    hx, hy, hz = obstacle.half_size
    ax_force.set_title(f"hole {conf.collide.hole}: a {200 * hx:.1f} x {200 * hy:.0f} x "
                       f"{200 * hz:.0f} cm box across the approach (unforeseen: the TP was "
                       "learned without it)", fontsize=10)
    ax_force.legend(loc="upper left", fontsize=8)
    ax_zoom.set_title("the impact", fontsize=10)
    ax_err.set_yscale("log")
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("tracking error |p_d - p| [mm]")
    ax_err.set_title("tracking error", fontsize=10)
    ax_err.grid(alpha=0.3, which="both")
    ax_err.legend(fontsize=7, loc="lower right")
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=120)
