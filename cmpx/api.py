"""The Python API: ``compose``, ``run`` and ``load_run``, as the command line does them.

A run's config is composed and checked as the command line does it, a protocol
or ``rl`` is run in memory or into a directory, and a run directory is read back.

>>> import cmpx
>>> learned = cmpx.run("learn", ["experiment=quick"])           # nothing written
>>> seeded = cmpx.run("loo", ["experiment=quick"], database=learned.database)
>>> seeded.summary[["hole", "epochs", "e_p_first"]]

The tables are the files' own: ``Run.epochs`` and ``Run.summary`` are what
``pandas.read_csv`` gives of ``epochs.csv`` and ``summary.csv`` (same columns,
dtypes and values), whether or not a directory was written.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from pathlib import Path

from cmpx.config import CmpxConf
from cmpx.errors import InputError
from cmpx.result import Run

log = logging.getLogger("cmpx")

#: The commands :func:`run` runs.
RUNNABLE = ("learn", "loo", "expand", "rl")


def compose(command: str = "learn", overrides: Sequence[str] = (), *,
            check: bool = True) -> CmpxConf:
    """The validated config of ``cmpx <command> <overrides>``.

    Composed from the package's configs as the command line composes it, then
    range-checked and checked on the model (reachable holes, torque limits, a
    readable database of this robot), as the command line checks it before a
    run.

    Parameters
    ----------
    command : str
        A command of ``cmpx --help`` (its primary config, ``configs/<command>.yaml``).
    overrides : sequence of str
        Hydra overrides, ``key=value`` or ``group=option``.
    check : bool
        Also the checks on the model and the files (:func:`cmpx.checks.check_run`);
        False leaves them out (the range checks stay), for an analysis that
        composes many variants of one task and checks it once.

    Returns
    -------
    CmpxConf
        Fresh dataclasses: changing them changes nothing cached.

    Raises
    ------
    cmpx.InputError
        The command line's one-line message for the same overrides.
    """
    from cmpx.checks import check_run
    from cmpx.config import default_conf
    from cmpx.errors import one_line

    try:
        conf = default_conf(list(overrides), command)
    except Exception as exc:  # Hydra's and OmegaConf's errors name the override
        raise InputError(one_line(exc)) from exc
    if check:
        check_run(command, conf)
    return conf


def run(command: str, overrides: Sequence[str] = (), *, conf: CmpxConf | None = None,
        database=None, out_dir: str | Path | None = None) -> Run:
    """Run ``learn``, ``loo``, ``expand`` or ``rl``, as ``cmpx <command>`` runs it.

    Parameters
    ----------
    command : str
        One of :data:`RUNNABLE`.
    overrides : sequence of str
        Hydra overrides, composed by :func:`compose` (not with ``conf``).
    conf : CmpxConf, optional
        A config made by :func:`compose` (and perhaps changed) instead of overrides.
    database : str, pathlib.Path or cmpx.Database, optional
        The database ``loo`` generalizes from, ``expand`` grows a copy of, or
        ``rl`` (with ``rl.init=database``) starts from; default
        ``database.path``. A ``Database`` in memory is checked as a file is
        (its robot, TP shape and queries).
    out_dir : str or pathlib.Path, optional
        Write the command line's files there (``epochs.csv``, ``summary.csv``,
        ``database.npz``, ``run.mcap``; ``rl``: ``rollouts.csv``, ...); with
        ``resume=true``, continue the interrupted run there. None: nothing is
        written.

    Returns
    -------
    Run

    Raises
    ------
    cmpx.InputError
        Bad input, with the command line's one-line message.
    """
    if command not in RUNNABLE:
        raise InputError(f"cmpx.run: unknown command {command!r} (valid: {', '.join(RUNNABLE)})")
    if conf is None:
        conf = compose(command, overrides)
    elif overrides:
        raise InputError("cmpx.run: give overrides or conf, not both")
    if out_dir is None and conf.resume:
        raise InputError("resume: resume=true continues a run directory; give out_dir")
    conf, given = _given_database(command, conf, database)
    directory = None if out_dir is None else Path(out_dir)
    if directory is not None:
        _record_conf(command, conf, directory)
    if command == "rl":
        from cmpx.rl.runs import run_rl

        return run_rl(conf, given, directory)
    return _run_protocol(command, conf, given, directory)


def _given_database(command: str, conf: CmpxConf, database):
    """The run's config and the database it is given, loaded and checked, or None."""
    from cmpx.database import Database
    from cmpx.seeding import load_database

    uses = command in ("loo", "expand") or (command == "rl" and conf.rl.init == "database")
    if database is not None and not uses:
        raise InputError(f"cmpx.run: {command} takes no database"
                         + (" (rl: with rl.init=database)" if command == "rl" else ""))
    if isinstance(database, Database):
        _check_database(conf, database)
        return conf, database
    if database is not None:
        conf = dataclasses.replace(conf, database=dataclasses.replace(conf.database,
                                                                      path=str(database)))
    if uses and conf.database.path is not None:
        return conf, load_database(conf)
    return conf, None


def _check_database(conf: CmpxConf, db) -> None:
    """A database given in memory, checked as a file is (cmpx.seeding.load_database):
    its TP shape, its robot, its queries; another controller or e_c is a warning."""
    from cmpx.seeding import check_robot, check_settings, run_query_names
    from cmpx.sim.fingerprint import robot_identity

    # The messages name the key a file would have come through.
    named = dataclasses.replace(conf, database=dataclasses.replace(
        conf.database, path="<the Database given to cmpx.run>"))
    if db.n_kernels != conf.learner.n_kernels:
        raise InputError(f"database: its TPs have {db.n_kernels} kernels, this run's "
                         f"learner.n_kernels is {conf.learner.n_kernels}")
    robot = robot_identity(conf.robot)
    check_robot(named, db, robot)
    if db.n_dofs != robot["n_joints"]:
        raise InputError(f"database: its TPs have {db.n_dofs} joint columns, this run's robot "
                         f"{robot['name']!r} has {robot['n_joints']} joints")
    check_settings(named, db)
    run_query_names(named, db)


def _run_protocol(protocol: str, conf: CmpxConf, given, directory: Path | None) -> Run:
    """Protocol (a), (b) or (c) with its recorder: in memory, or writing ``directory``."""
    import pandas as pd

    from cmpx import protocols, stability
    from cmpx.learner import Setup
    from cmpx.output.recorder import RunRecorder, TableRecorder
    from cmpx.output.rows import Instances
    from cmpx.seeding import run_query_names

    start = time.perf_counter()
    # The criterion of eq 19 for these gains as `cmpx stability` cached it: one line
    # on the console and in the run's log file, never an identification.
    stability.log_cached_check(conf, log)
    setup = Setup.from_conf(conf, query_names=run_query_names(conf, given))
    previous = _previous(directory) if conf.resume else None

    def done(name: str) -> dict:
        if previous is None:
            return {}
        return previous.results(name, conf.learner.n_kernels, setup.model.nu,
                                instance_of=setup.instance_of)

    # The database of the interrupted run holds exactly its finished holes' TPs.
    db = previous.database if previous is not None else None
    tables: dict[str, list] = {}
    if directory is None:
        recorder = TableRecorder(Instances.of(setup), conf.learner.e_c, conf.log.progress)
    else:
        recorder = RunRecorder.of(directory, setup, previous, scene=_log_scene(conf))
    with recorder:
        if protocol == "learn":
            tables["learn"], _ = protocols.learn(setup, recorder, done("learn"), db)
        elif protocol == "loo":
            if given is None:
                tables["learn"], given = protocols.learn(setup, recorder, done("learn"), db)
            tables["loo"] = protocols.loo(setup, recorder, given, done("loo"))
        else:
            seed = db if db is not None else (
                protocols.seeded_database(setup, given, str(conf.database.path))
                if given is not None else None)
            tables["expand"], _ = protocols.expand(setup, recorder, done("expand"), seed)
    if directory is None:
        epochs, summary = recorder.epochs_frame(), recorder.summary_frame()
    else:  # a resumed run's tables hold the earlier process's rows too
        epochs = pd.read_csv(directory / "epochs.csv")
        summary = pd.read_csv(directory / "summary.csv")
    return Run(protocol, conf, summary, epochs=epochs,
               database=recorder.db if recorder.db is not None else given,
               directory=directory, results=tables, instances=Instances.of(setup),
               info={"wall": time.perf_counter() - start,
                     "logging": recorder.logging_seconds})


def _log_scene(conf: CmpxConf):
    """The scene model the MCAP log draws in Foxglove's 3D panel, or None
    (``log.mcap`` or ``log.scene`` off)."""
    if not (conf.log.mcap and conf.log.scene):
        return None
    from cmpx.sim.scene import compile_scene

    return compile_scene(conf.robot, conf.task, start_keyframe=False)


def _previous(directory: Path):
    """The interrupted run in ``directory``, read back to resume it."""
    from cmpx.database import DatabaseError
    from cmpx.output.previous import Previous, no_run_to_resume

    missing = no_run_to_resume(directory)
    if missing is not None:
        raise InputError(missing)
    try:
        return Previous.load(directory)
    except (DatabaseError, KeyError, ValueError) as exc:
        raise InputError(f"resume: cannot read the run in {directory}: {exc}") from None


def _record_conf(command: str, conf: CmpxConf, directory: Path) -> None:
    """``.hydra/config.yaml`` as Hydra writes it for the command line, so that
    :func:`load_run`, ``cmpx render`` and ``resume=true`` read a run made here
    as one made there; a resumed run must be the recorded one's config."""
    from omegaconf import OmegaConf

    from cmpx.output.atomic import atomic_write
    from cmpx.output.previous import config_differences

    recorded = directory / ".hydra" / "config.yaml"
    if recorded.exists():  # the command line's Hydra wrote it, or an earlier run
        if conf.resume:
            differ = config_differences(OmegaConf.structured(conf), directory)
            if isinstance(differ, str):
                raise InputError(differ)
            if differ:
                raise InputError(f"resume: the run in {directory} has another config: "
                                 f"{', '.join(differ)} differ")
        return
    if conf.resume:
        raise InputError(f"resume: {directory} has no .hydra/config.yaml, so its config cannot "
                         "be compared with this one")
    recorded.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(recorded, OmegaConf.to_yaml(OmegaConf.structured(conf)))
    log.debug("%s: config recorded in %s", command, recorded)


def load_run(path: str | Path) -> Run:
    """A run directory written by the command line or by :func:`run`, read back.

    Parameters
    ----------
    path : str or pathlib.Path
        The run directory (``hydra.run.dir``, or ``out_dir``).

    Returns
    -------
    Run
        Its config (``.hydra/config.yaml``), tables and database; ``results``
        is empty.

    Raises
    ------
    cmpx.InputError
        No run there, or its config or files cannot be read.
    """
    import pandas as pd

    from cmpx.database import Database, DatabaseError

    directory = Path(path)
    summary_file = directory / "summary.csv"
    if not summary_file.exists():
        raise InputError(f"cmpx.load_run: {directory}: no summary.csv (not a run directory, "
                         "or a run stopped before any instance finished)")
    conf = _recorded_conf(directory)
    read = {name: pd.read_csv(directory / f"{name}.csv") if (directory / f"{name}.csv").exists()
            else None for name in ("summary", "epochs", "rollouts")}
    command = "rl" if read["rollouts"] is not None else _protocol_of(read["summary"])
    database = None
    if (directory / "database.npz").exists():
        try:
            database = Database.load(directory / "database.npz")
        except DatabaseError as exc:
            raise InputError(f"cmpx.load_run: {exc}") from None
    return Run(command, conf, read["summary"], epochs=read["epochs"],
               rollouts=read["rollouts"], database=database, directory=directory)


def _recorded_conf(directory: Path) -> CmpxConf:
    """The run's config as Hydra (or :func:`run`) recorded it."""
    from omegaconf import OmegaConf

    from cmpx.config import to_conf
    from cmpx.errors import one_line

    recorded = directory / ".hydra" / "config.yaml"
    if not recorded.exists():
        raise InputError(f"cmpx.load_run: {directory}: no .hydra/config.yaml")
    try:
        return to_conf(OmegaConf.load(recorded))
    except Exception as exc:  # a config of another cmpx version, or edited by hand
        raise InputError(f"cmpx.load_run: {recorded}: {one_line(exc)}") from exc


def _protocol_of(summary) -> str:
    """The command of a protocol run from its summary's protocols (loo's run may
    hold learn's rows too)."""
    protocols = set(summary["protocol"]) if len(summary) else set()
    for name in ("loo", "expand", "learn"):
        if name in protocols:
            return name
    return "learn"
