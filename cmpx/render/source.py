"""What ``cmpx render`` draws: one execution of a finished (or stopped) run.

A run directory holds its composed config (``.hydra/config.yaml``), its
``epochs.csv`` and, with ``log.mcap``, its per-step log. :func:`open_run`
reads the first two (YAML parsed as data, nothing executed or unpickled) and
checks that the task instance (the hole, and the tool mass and the duration
when the run has several, :meth:`Run.instance`) and the epoch asked for are in
the run; :func:`load_execution` takes the execution from the MCAP log (the joint
positions, the desired and the actual tip path at ``log.rate_hz``) or, when
the log lacks it (``log.mcap=false``, a log cut short), simulates it again
(:func:`resimulate`).

Protocol. A ``loo`` run without ``database.path`` holds the ``learn`` epochs it
ran first and then its own; the protocol drawn is the last one in
``epochs.csv`` (the run's own), and in the MCAP log, whose messages carry the
instance and the epoch but not the protocol, the last execution of that
instance and epoch.

Instances. A run of several tool masses (``task.tool_masses``) or durations
(``task.durations``) learns every hole once per mass and duration; the MCAP
log's ``hole`` field is then the instance's index into the run's instances
(:meth:`Run.index_of`, the layout of :class:`cmpx.learner.Setup`), which is
the hole's index into ``task.positions`` (the peg-in-hole's ``task.holes``,
reach's goals) when the run has one of each.
"""

from __future__ import annotations

import csv
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from cmpx.config import CmpxConf, default_conf, to_conf
from cmpx.errors import InputError

CONFIG_FILE = Path(".hydra") / "config.yaml"
EPOCHS_FILE = "epochs.csv"
SUMMARY_FILE = "summary.csv"


@dataclass(frozen=True)
class Instance:
    """One task instance of a run: a hole at one tool mass and one duration.

    Attributes
    ----------
    hole : int
        Index into the run's ``task.positions`` (a hole, a goal).
    tool_mass : float
        [kg], one of the run's ``task.masses``.
    duration : float
        [s], the movement's total, one of the run's ``task.duration_list``.
    """

    hole: int
    tool_mass: float
    duration: float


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
    epochs : dict of Instance to dict of int to float
        That protocol's instance -> epoch -> e_p (eq 21) [m, summed over steps].
    """

    path: Path
    conf: CmpxConf
    protocol: str
    epochs: dict[Instance, dict[int, float]]

    @property
    def tool_masses(self) -> list[float]:
        """The run's tool masses [kg] (``task.masses``)."""
        return self.conf.task.masses

    @property
    def durations(self) -> list[float]:
        """The run's movement durations [s] (``task.duration_list``)."""
        return self.conf.task.duration_list

    def instance(self, hole: int, tool_mass: float | None = None,
                 duration: float | None = None) -> Instance:
        """The instance ``render.hole``, ``render.tool_mass``, ``render.duration`` name.

        Parameters
        ----------
        hole : int
            Index into ``task.positions``.
        tool_mass : float, optional
            [kg]; None: the run's only mass.
        duration : float, optional
            [s]; None: the run's only duration.

        Raises
        ------
        cmpx.commands.InputError
            A mass or a duration not among the run's, or None where the run
            has several; the hole is checked by :meth:`pick`.
        """
        return Instance(hole=hole,
                        tool_mass=_one_of("render.tool_mass", tool_mass, self.tool_masses,
                                          "kg", self.path),
                        duration=_one_of("render.duration", duration, self.durations, "s",
                                         self.path))

    def index_of(self, instance: Instance) -> int:
        """The instance's index into the run's instances, i = (d M + m) H + h, as
        :class:`cmpx.learner.Setup` lays them out (hole h of the H of
        ``task.positions``, the m-th of the M masses, the d-th duration): the
        ``hole`` field of the run's MCAP log."""
        from cmpx.layout import instance_index

        return instance_index(instance.hole, self.tool_masses.index(instance.tool_mass),
                              self.durations.index(instance.duration),
                              len(self.conf.task.positions), len(self.tool_masses))

    @property
    def several(self) -> tuple[bool, bool]:
        """Whether the run has several tool masses, and several durations."""
        return len(self.tool_masses) > 1, len(self.durations) > 1

    def pick(self, instance: Instance, epoch: str) -> int:
        """The epoch number of ``epoch`` (``"last"``: that instance's last, or a
        number) for ``instance``.

        Raises
        ------
        cmpx.commands.InputError
            The hole (at that mass and duration) or the epoch is not in the run.
        """
        hole = instance.hole
        if instance not in self.epochs:
            holes = sorted({i.hole for i in self.epochs})
            if hole in holes:  # the hole ran, but not at that mass or duration
                raise InputError(f"render.hole={hole}: not run{describe(self, instance)} in "
                                 f"{self.path}")
            raise InputError(f"render.hole={hole}: not in the run {self.path} "
                             f"(its {self.protocol} holes: {', '.join(map(str, holes))})")
        ran_epochs = self.epochs[instance]
        n = max(ran_epochs) if epoch == "last" else int(epoch)
        if n not in ran_epochs:
            raise InputError(f"render.epoch={epoch}: hole {hole}{describe(self, instance)} "
                             f"ran epochs {min(ran_epochs)}..{max(ran_epochs)} in {self.path}")
        return n


def describe(run: Run, instance: Instance) -> str:
    """`` at 2.5 kg``, `` of 1.2 s``, both, or nothing: the parts of the instance
    that tell it from the run's other instances of its hole."""
    masses, durations = run.several
    return ((f" at {instance.tool_mass:g} kg" if masses else "")
            + (f" of {instance.duration:g} s" if durations else ""))


def _one_of(key: str, value: float | None, values: list[float], unit: str,
            path: Path) -> float:
    """The run's own value (exactly as its config has it) that ``value`` names."""
    listed = ", ".join(f"{v:g}" for v in values)
    if value is None:
        if len(values) == 1:
            return values[0]
        raise InputError(f"{key}: the run {path} has several ({listed} {unit}); give one")
    match = _matching(value, values)
    if match is None:
        raise InputError(f"{key}={value:g}: not one of the run's ({listed} {unit}) in {path}")
    return match


def _matching(value: float, values: list[float]) -> float | None:
    """The one of ``values`` equal to ``value`` up to rounding, or None: a typed (or
    tabled) 0.6 names a duration summed to 0.6000000000000001."""
    return next((v for v in values if np.isclose(v, value, rtol=1e-9, atol=0.0)), None)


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
    rows_by_protocol: dict[str, dict[Instance, dict[int, float]]] = {}
    last = None
    masses, durations = conf.task.masses, conf.task.duration_list
    for row in csv.DictReader(_whole_rows(run / EPOCHS_FILE, path)):
        try:
            hole, epoch, e_p = int(row["hole"]), int(row["epoch"]), float(row["e_p"])
            # A table older than these columns: the run's one mass and duration.
            instance = Instance(hole, _as_run_value(row.get("tool_mass"), masses),
                                _as_run_value(row.get("duration"), durations))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"render.run={path}: {EPOCHS_FILE} has a bad row: "
                             f"{dict(row)}") from None
        last = row["protocol"]
        rows_by_protocol.setdefault(last, {}).setdefault(instance, {})[epoch] = e_p
    if last is None:
        raise InputError(f"render.run={path}: {EPOCHS_FILE} has no epoch yet")
    return Run(path=run, conf=conf, protocol=last, epochs=rows_by_protocol[last])


def _whole_rows(table: Path, path: str | Path) -> list[str]:
    """The lines of ``epochs.csv`` without a half-written last row.

    Every row the run wrote ends with its line break (a batch of rows is
    flushed whole, :class:`cmpx.output.tables.AppendCsv`); a last line without
    one is a row the writer was stopped in (a killed process, a copy taken
    mid-run). It is left out with one warning line: read as a row, its cut
    fields could parse (a protocol's first row making that protocol the
    run's, and ``render.epoch=last`` its epoch 1).
    """
    with open(table, newline="", encoding="utf-8") as f:
        lines = f.readlines()
    if lines and not lines[-1].endswith(("\n", "\r")):
        from cmpx.seeding import warn

        warn(f"render.run={path}: {EPOCHS_FILE} ends in a half-written row, left out: "
             f"{lines[-1].strip()!r}")
        lines.pop()
    return lines


def _as_run_value(text: str | None, values: list[float]) -> float:
    """A ``tool_mass`` or ``duration`` cell as the run's own value it was written
    from (the table's text may round it); the first value for an empty cell."""
    if text is None or text == "":
        return values[0]
    value = float(text)
    match = _matching(value, values)
    return value if match is None else match


def run_config(path: Path) -> CmpxConf:
    """A run's composed config on today's schema.

    The YAML is read as data (OmegaConf's safe loader, interpolations left
    unresolved as Hydra wrote them resolved); keys a newer cmpx added (e.g.
    ``log.scene``, ``render``) take their current defaults, the task's those
    of the run's own task.

    Parameters
    ----------
    path : Path
        ``<run>/.hydra/config.yaml``.

    Returns
    -------
    CmpxConf
        Validated.
    """
    from cmpx.registry import TASKS

    saved = OmegaConf.load(path)
    # today's defaults of the run's own task (task=reach's, not the peg-in-hole's);
    # a task of one's own (module:attribute) has no group file here: its keys as saved
    name = OmegaConf.select(saved, "task.name")
    shipped = isinstance(name, str) and name in TASKS.names()
    base = OmegaConf.to_container(OmegaConf.structured(
        default_conf([f"task={name}"] if shipped else [])))
    if not shipped:
        base["task"] = {}
    return to_conf(OmegaConf.merge(OmegaConf.create(base), saved))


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


def load_execution(run: Run, instance: Instance, epoch: int) -> Trajectory:
    """The execution of ``instance`` at ``epoch``: from the MCAP log if it is there,
    else simulated again (:func:`resimulate`).

    Parameters
    ----------
    run : Run
    instance : Instance
        :meth:`Run.instance`.
    epoch : int
        1, 2, ...

    Returns
    -------
    Trajectory
    """
    found = from_mcap(run, instance, epoch)
    return found if found is not None else resimulate(run, instance, epoch)


def _mcap_files(run: Path) -> list[Path]:
    """The run's logs in the order they were written (a resumed run adds files)."""
    resumed = sorted(run.glob("run.resume-*.mcap"),
                     key=lambda p: int(p.stem.split("-")[-1]) if p.stem.split("-")[-1].isdigit()
                     else 0)
    return [p for p in [run / "run.mcap", *resumed] if p.is_file()]


def from_mcap(run: Run, instance: Instance, epoch: int) -> Trajectory | None:
    """The execution from the run's MCAP log, or None if no log holds all of it.

    All of it: as many logged steps as an execution of the instance's
    duration has at the run's ``log.rate_hz``, in both ``/joint_state`` and
    ``/task_space``, under the instance's index (:meth:`Run.index_of`).
    """
    from cmpx.layout import steps_of
    from cmpx.output.mcap_log import read_log

    conf = run.conf
    dt = conf.robot.timestep
    steps = steps_of(instance.duration, dt)
    stride = max(1, int(round(1.0 / (conf.log.rate_hz * dt))))
    expected = (steps + stride - 1) // stride
    index = run.index_of(instance)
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
        pick_j = np.flatnonzero((js["hole"] == index) & (js["epoch"] == epoch))
        pick_t = np.flatnonzero((ts["hole"] == index) & (ts["epoch"] == epoch))
        if len(pick_j) < expected or len(pick_t) < expected:
            continue
        # The last execution of this instance and epoch (a loo run logs learn's first).
        j, k = pick_j[-expected:], pick_t[-expected:]
        if not (np.all(np.diff(js["t"][j]) > 0) and np.array_equal(js["t"][j], ts["t"][k])):
            continue
        best = Trajectory(t=js["t"][j].copy(), q=js["position"][j].copy(),
                          desired=ts["desired"][k].copy(), actual=ts["actual"][k].copy(),
                          source="mcap")
    return best


def resimulate(run: Run, instance: Instance, epoch: int) -> Trajectory:
    """Simulate the instance's learning again, epochs 1 to ``epoch``, and keep the last.

    Each execution depends only on the config (seed, noise; the instance's
    tool mass and duration) and on the TP it starts from: zero for
    ``learn``; for ``loo`` and ``expand`` the estimate (eq 23) from the run's
    database (``database.npz``, or ``database.path``) at the query the
    protocol used: the other instances' entries (loo), the entries the
    database held when this instance's turn came (expand).

    Parameters
    ----------
    run : Run
    instance : Instance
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
    from cmpx.seeding import load_database, run_query_names

    conf = dataclasses.replace(run.conf, learner=dataclasses.replace(
        run.conf.learner, max_epochs=epoch))
    # The setup the protocol built: every instance, the scene compiled at the
    # first mass, and the query widened to a given database's.
    given = (load_database(conf) if run.protocol in ("loo", "expand") and conf.database.path
             else None)
    setup = Setup.from_conf(conf, query_names=run_query_names(conf, given))
    k = setup.instance_of(instance.hole, instance.tool_mass, instance.duration)
    initial, name = protocols.zeros(setup, 1), "zero"
    if run.protocol in ("loo", "expand"):
        initial, name = _initial_from_database(run, setup, k, given)
    reports = []
    learn_holes(setup, [k], initial, name, on_epoch=reports.append)
    last = reports[-1]
    if int(last.epochs[0]) != epoch:
        raise RuntimeError(f"hole {instance.hole}{describe(run, instance)} stopped at epoch "
                           f"{int(last.epochs[0])} when simulated again, not at {epoch}")
    log = last.execution.log
    return Trajectory(t=log["t"][0], q=log["q"][0], desired=log["p_d"][0], actual=log["p"][0],
                      source="simulated")


def _initial_from_database(run: Run, setup, k: int, given) -> tuple[np.ndarray, str]:
    """The initial TP (1, N, M) the run's protocol gave instance ``k`` (an index
    into ``setup``'s instances), and its source.

    ``loo``: :func:`cmpx.protocols.leave_one_out_initial` on the database it
    used (``given``, else the run's own, which its ``learn`` rows wrote).
    ``expand``: the run's ``database.npz`` holds ``given``'s entries first,
    then the converged instances' in learning order (``summary.csv``'s
    ``order``); the instance started from the estimate of those before it.
    """
    from cmpx import protocols
    from cmpx.database.generalize import estimate_initial
    from cmpx.seeding import load_database

    conf = run.conf
    if run.protocol == "loo" and given is not None:
        db = given
    else:
        db = load_database(dataclasses.replace(conf, database=dataclasses.replace(
            conf.database, path=str(run.path / "database.npz"))))
    if run.protocol == "loo":
        return (protocols.leave_one_out_initial(setup, db, [k]),
                conf.database.generalizer if len(db) > 1 else "zero")
    keep = list(range(min(len(db), (len(given) if given is not None else 0)
                          + _learned_before(run, setup, k))))
    if not keep:
        return protocols.zeros(setup, 1), "zero"
    before = db.subset(keep)
    estimate = estimate_initial(before, setup.queries[k], protocols.generalizer(setup, before),
                                parts=("w_tau",))
    return estimate.w_tau[None], conf.database.generalizer


def _learned_before(run: Run, setup, k: int) -> int:
    """How many instances ``expand`` learned, and added to its database, before
    instance ``k``: the converged rows of ``summary.csv`` earlier in ``order``
    (all of them when ``k`` has no row, e.g. a run stopped during it)."""
    path = run.path / SUMMARY_FILE
    rows = []
    if path.is_file():
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("protocol") == "expand"]
    added, position = [], None
    for r in rows:
        try:
            mass = _as_run_value(r.get("tool_mass"), run.tool_masses)
            duration = _as_run_value(r.get("duration"), run.durations)
            order = int(r["order"])
            mine = setup.instance_of(int(r["hole"]), mass, duration) == k
        except (KeyError, TypeError, ValueError):
            raise InputError(f"render.run={run.path}: {SUMMARY_FILE} has a bad row: "
                             f"{dict(r)}") from None
        if mine:
            position = order
        if r.get("converged") == "True" and r.get("failed") != "True":
            added.append(order)
    return len(added) if position is None else sum(1 for o in added if o < position)
