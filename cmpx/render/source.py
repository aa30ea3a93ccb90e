"""What ``cmpx render`` draws: one execution of a finished (or stopped) run.

A run directory holds its composed config (``.hydra/config.yaml``), its
``epochs.csv`` and, with ``log.mcap``, its per-step log. :func:`open_run`
reads the first two (YAML parsed as data, nothing executed or unpickled) and
checks that the hole and the epoch asked for are in the run;
:func:`load_execution` takes the execution from the MCAP log (the joint
positions, the desired and the actual tip path at ``log.rate_hz``) or, when
the log lacks it (``log.mcap=false``, a log cut short), simulates it again
(:func:`resimulate`).

Protocol. A ``loo`` run without ``database.path`` holds the ``learn`` epochs it
ran first and then its own; the protocol drawn is the last one in
``epochs.csv`` (the run's own), and in the MCAP log, whose messages carry the
hole and the epoch but not the protocol, the last execution of that hole and
epoch.
"""

from __future__ import annotations

import csv
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from cmpx.commands import InputError
from cmpx.config import CmpxConf, default_conf, to_conf

CONFIG_FILE = Path(".hydra") / "config.yaml"
EPOCHS_FILE = "epochs.csv"


@dataclass
class Run:
    """A run directory as :func:`open_run` read it.

    Attributes
    ----------
    path : Path
        The directory.
    conf : CmpxConf
        Its composed config (keys it predates at their current defaults).
    protocol : str
        The protocol drawn: the last in ``epochs.csv``.
    epochs : dict of int to dict of int to float
        That protocol's hole -> epoch -> e_p (eq 21) [m, summed over steps].
    """

    path: Path
    conf: CmpxConf
    protocol: str
    epochs: dict[int, dict[int, float]]

    def pick(self, hole: int, epoch: str) -> int:
        """The epoch number of ``epoch`` (``"last"`` or a number) for ``hole``.

        Raises
        ------
        cmpx.commands.InputError
            The hole or the epoch is not in the run.
        """
        if hole not in self.epochs:
            ran = ", ".join(str(h) for h in sorted(self.epochs))
            raise InputError(f"render.hole={hole}: not in the run {self.path} "
                             f"(its {self.protocol} holes: {ran})")
        ran_epochs = self.epochs[hole]
        n = max(ran_epochs) if epoch == "last" else int(epoch)
        if n not in ran_epochs:
            raise InputError(f"render.epoch={epoch}: hole {hole} ran epochs "
                             f"{min(ran_epochs)}..{max(ran_epochs)} in {self.path}")
        return n


def open_run(path: str | Path | None) -> Run:
    """Read a run directory's config and ``epochs.csv``.

    Parameters
    ----------
    path : str or Path or None
        ``render.run``.

    Returns
    -------
    Run

    Raises
    ------
    cmpx.commands.InputError
        No such directory, or it lacks its config or ``epochs.csv`` (not a
        protocol run), or they cannot be read.
    """
    if path is None:
        raise InputError("render.run: give the run directory, e.g. render.run=results/learn/<time>")
    run = Path(path)
    if not run.is_dir():
        raise InputError(f"render.run={path}: no such run directory")
    for name in (CONFIG_FILE, Path(EPOCHS_FILE)):
        if not (run / name).is_file():
            raise InputError(f"render.run={path}: no {name} there (not a learn, loo or expand "
                             "run directory)")
    try:
        conf = run_config(run / CONFIG_FILE)
    except Exception as exc:  # a YAML or schema error: name the file
        raise InputError(f"render.run={path}: cannot read {CONFIG_FILE}: "
                         f"{str(exc).splitlines()[0]}") from None
    rows_by_protocol: dict[str, dict[int, dict[int, float]]] = {}
    last = None
    with open(run / EPOCHS_FILE, newline="") as f:
        for row in csv.DictReader(f):
            try:
                hole, epoch, e_p = int(row["hole"]), int(row["epoch"]), float(row["e_p"])
            except (KeyError, TypeError, ValueError):
                raise InputError(f"render.run={path}: {EPOCHS_FILE} has a bad row: "
                                 f"{dict(row)}") from None
            last = row["protocol"]
            rows_by_protocol.setdefault(last, {}).setdefault(hole, {})[epoch] = e_p
    if last is None:
        raise InputError(f"render.run={path}: {EPOCHS_FILE} has no epoch yet")
    return Run(path=run, conf=conf, protocol=last, epochs=rows_by_protocol[last])


def run_config(path: Path) -> CmpxConf:
    """A run's composed config on today's schema.

    The YAML is read as data (OmegaConf's safe loader, interpolations left
    unresolved as Hydra wrote them resolved); keys a newer cmpx added (e.g.
    ``log.scene``, ``render``) take their current defaults.

    Parameters
    ----------
    path : Path
        ``<run>/.hydra/config.yaml``.

    Returns
    -------
    CmpxConf
        Validated.
    """
    saved = OmegaConf.load(path)
    base = OmegaConf.structured(default_conf())
    return to_conf(OmegaConf.merge(base, saved))


@dataclass
class Trajectory:
    """One execution at the logged steps.

    Attributes
    ----------
    t : numpy.ndarray, shape (K,)
        Time within the execution [s].
    q : numpy.ndarray, shape (K, 7)
        Joint positions [rad].
    desired, actual : numpy.ndarray, shape (K, 3)
        The tip's desired path p_d and its actual position p [m], world frame.
    source : str
        ``"mcap"`` or ``"simulated"``.
    """

    t: np.ndarray
    q: np.ndarray
    desired: np.ndarray
    actual: np.ndarray
    source: str


def load_execution(run: Run, hole: int, epoch: int) -> Trajectory:
    """The execution of ``hole`` at ``epoch``: from the MCAP log if it is there, else
    simulated again (:func:`resimulate`).

    Parameters
    ----------
    run : Run
    hole : int
        Index into the run's ``task.holes``.
    epoch : int
        1, 2, ...

    Returns
    -------
    Trajectory
    """
    found = from_mcap(run, hole, epoch)
    return found if found is not None else resimulate(run, hole, epoch)


def _mcap_files(run: Path) -> list[Path]:
    """The run's logs in the order they were written (a resumed run adds files)."""
    resumed = sorted(run.glob("run.resume-*.mcap"),
                     key=lambda p: int(p.stem.split("-")[-1]) if p.stem.split("-")[-1].isdigit()
                     else 0)
    return [p for p in [run / "run.mcap", *resumed] if p.is_file()]


def from_mcap(run: Run, hole: int, epoch: int) -> Trajectory | None:
    """The execution from the run's MCAP log, or None if no log holds all of it.

    All of it: as many logged steps as an execution has at the run's
    ``log.rate_hz``, in both ``/joint_state`` and ``/task_space``.
    """
    from cmpx.output.mcap_log import read_log

    conf = run.conf
    dt = conf.robot.timestep
    steps = int(round((conf.task.t_approach + conf.task.t_insert + conf.task.t_hold) / dt)) + 1
    stride = max(1, int(round(1.0 / (conf.log.rate_hz * dt))))
    expected = (steps + stride - 1) // stride
    best = None
    for path in _mcap_files(run.path):
        try:
            log = read_log(path, scene=False)
        except Exception:  # a killed run's file: read what it flushed
            try:
                log = read_log(path, recover=True, scene=False)
            except Exception:
                continue
        js, ts = log["/joint_state"], log["/task_space"]
        pick_j = np.flatnonzero((js["hole"] == hole) & (js["epoch"] == epoch))
        pick_t = np.flatnonzero((ts["hole"] == hole) & (ts["epoch"] == epoch))
        if len(pick_j) < expected or len(pick_t) < expected:
            continue
        # The last execution of this hole and epoch (a loo run logs learn's first).
        j, k = pick_j[-expected:], pick_t[-expected:]
        if not (np.all(np.diff(js["t"][j]) > 0) and np.array_equal(js["t"][j], ts["t"][k])):
            continue
        best = Trajectory(t=js["t"][j].copy(), q=js["position"][j].copy(),
                          desired=ts["desired"][k].copy(), actual=ts["actual"][k].copy(),
                          source="mcap")
    return best


def resimulate(run: Run, hole: int, epoch: int) -> Trajectory:
    """Simulate the hole's learning again, epochs 1 to ``epoch``, and keep the last.

    Each execution depends only on the config (seed, noise) and on the TP it
    starts from: zero for ``learn``; for ``loo`` and ``expand`` the estimate
    (eq 23) from the run's database (``database.npz``, or ``database.path``)
    the protocol used: the other holes' entries (loo), the entries learned
    before this hole in the learning order (expand).

    Parameters
    ----------
    run : Run
    hole : int
    epoch : int

    Returns
    -------
    Trajectory
        ``source`` ``"simulated"``.

    Raises
    ------
    cmpx.commands.InputError
        The run's database is needed and cannot be read.
    """
    from cmpx import protocols
    from cmpx.learner import Setup, learn_holes

    conf = dataclasses.replace(run.conf, learner=dataclasses.replace(
        run.conf.learner, max_epochs=epoch))
    setup = Setup.from_conf(conf)
    initial, name = protocols.zeros(setup, 1), "zero"
    if run.protocol in ("loo", "expand"):
        initial, name = _initial_from_database(run, setup, hole)
    reports = []
    learn_holes(setup, [hole], initial, name, on_epoch=reports.append)
    last = reports[-1]
    if int(last.epochs[0]) != epoch:
        raise RuntimeError(f"hole {hole} stopped at epoch {int(last.epochs[0])} when simulated "
                           f"again, not at {epoch}")
    log = last.execution.log
    return Trajectory(t=log["t"][0], q=log["q"][0], desired=log["p_d"][0], actual=log["p"][0],
                      source="simulated")


def _initial_from_database(run: Run, setup, hole: int) -> tuple[np.ndarray, str]:
    """The initial TP (1, N, M) the run's protocol gave ``hole``, and its source."""
    from cmpx import protocols
    from cmpx.commands.protocols import load_database
    from cmpx.database.generalize import estimate_initial

    conf = run.conf
    if run.protocol == "loo" and conf.database.path is not None:
        db = load_database(conf)
    else:
        db = load_database(dataclasses.replace(conf, database=dataclasses.replace(
            conf.database, path=str(run.path / "database.npz"))))
    if run.protocol == "loo":
        keep = [j for j in range(len(db)) if not np.allclose(db.queries[j], setup.holes[hole])]
    else:  # expand: the entries of the holes learned before this one
        order = protocols.expansion_order(setup)
        before = set(order[:order.index(hole)]) if hole in order else set()
        keep = [j for j, meta in enumerate(db.entry_meta) if meta.get("hole") in before]
    if not keep:
        return protocols.zeros(setup, 1), "zero"
    estimate = estimate_initial(db.subset(keep), setup.holes[hole], protocols.generalizer(setup))
    return estimate.w_tau[None], conf.database.generalizer
