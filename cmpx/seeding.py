"""The database a run starts from: database.path or a seeding option, resolved, loaded
and checked against the run.

A seeding option is a file of the ``database`` config group
(``configs/database/<option>.yaml``, or one of the user's own in ``--config-dir``)
that names a database file and its generalizer. The packaged ones name committed
databases of this repository as ``${cmpx_root:results/...}``, which the resolver
registered here (:func:`register_resolver`) turns into an absolute path in the
checkout, so that they work from any current directory; a ``database.path=``
given on the command line stays relative to the current directory.

:func:`load_database` reads ``database.path`` and checks it against the run's robot
(:func:`check_robot`), TP shape, task parameters (:func:`run_query_names`) and settings
(:func:`check_settings`); ``cmpx loo``, ``cmpx expand``, ``cmpx rl rl.init=database``
and ``cmpx render`` use it, and the CLI before making a run directory.
"""

from __future__ import annotations

import logging
import sys
from importlib import resources
from pathlib import Path

from cmpx.config import CONFIG_MODULE, CmpxConf
from cmpx.database import Database, DatabaseError
from cmpx.errors import InputError

log = logging.getLogger("cmpx")

#: The checkout a seeding option's file is resolved against: the folder holding
#: the ``cmpx`` package (the repository in the source tree or an editable
#: install; for a wheel, its site-packages, which holds no ``results/``).
CHECKOUT = Path(__file__).resolve().parent.parent

#: The OmegaConf resolver of a path in the checkout: ``${cmpx_root:results/x.npz}``.
RESOLVER = "cmpx_root"


def in_checkout(relative: str) -> str:
    """The resolver ``${cmpx_root:<relative>}``: ``relative`` in :data:`CHECKOUT`.

    Parameters
    ----------
    relative : str
        A path relative to the checkout, e.g. ``results/fig5/runs/learn/database.npz``.

    Returns
    -------
    str
        Its absolute path (whether or not the file exists: a missing seed is
        bad input only for a command that reads it, :func:`load_database`).
    """
    return str(CHECKOUT / relative)


def register_resolver() -> None:
    """Register :func:`in_checkout` as ``cmpx_root`` with OmegaConf, once.

    Called by :func:`cmpx.config.register`, so that every composition (the
    CLI, :func:`cmpx.config.default_conf`, a run's recorded config read again)
    resolves the seeding options' paths.
    """
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, in_checkout)


def seeding_options() -> dict[str, str | None]:
    """The packaged options of the ``database`` group and the file each names.

    Returns
    -------
    dict of str to (str or None)
        Option name to its ``path``, resolved (None: no file, the empty seed
        and its old name ``default``), in name order.
    """
    from omegaconf import OmegaConf

    register_resolver()
    folder = resources.files(CONFIG_MODULE).joinpath("database")
    files = sorted((f for f in folder.iterdir() if f.name.endswith(".yaml")),
                   key=lambda f: f.name)
    return {f.name[:-len(".yaml")]: OmegaConf.select(OmegaConf.create(f.read_text()), "path")
            for f in files}


def missing_seed(path: str) -> str | None:
    """The one-line reason when ``path`` is a packaged seeding option's file and
    is not there (e.g. a cmpx installed from its wheel, without ``results/``);
    None otherwise (a path of the user's own is told by :func:`load_database`)."""
    if Path(path).exists():
        return None
    named = [name for name, file in seeding_options().items()
             if file is not None and Path(file) == Path(path)]
    if not named:
        return None
    return (f"database={named[0]}: its database {path} is missing: a seeding option's "
            f"file is resolved against the folder holding the cmpx package ({CHECKOUT}), "
            "the repository's checkout, and a cmpx installed from its wheel has no results/ "
            "there; run from a clone of the repository, or give database.path=<a "
            "database.npz>")


def load_database(conf: CmpxConf, n_dofs: int | None = None, *, quiet: bool = False) -> Database:
    """The database at ``database.path``, checked against this run.

    Its robot first (:func:`check_robot`: another arm's TPs are bad input), then
    its TP shape (``learner.n_kernels`` kernels, one column per joint) and its
    task parameters (:func:`run_query_names`); another controller or e_c is a
    warning line only (:func:`check_settings`).

    Parameters
    ----------
    conf : CmpxConf
        The run's config (``database.path`` set).
    n_dofs : int, optional
        The TPs' columns M; default the robot's joints.
    quiet : bool
        No warning lines: the CLI's check before the run, which loads the
        database again and says them then.

    Returns
    -------
    Database

    Raises
    ------
    InputError
        One line: a seeding option's file is missing (:func:`missing_seed`),
        the file cannot be read, it was learned on another robot, its TPs have
        another shape, or its queries do not cover the task's.
    """
    from cmpx.sim.fingerprint import robot_identity

    missing = missing_seed(str(conf.database.path))
    if missing is not None:
        raise InputError(missing)
    try:
        db = Database.load(conf.database.path, n_kernels=conf.learner.n_kernels)
    except DatabaseError as exc:
        raise InputError(f"database.path: {exc}") from None
    robot = robot_identity(conf.robot)
    # Before the shape: another arm with as many joints passes that check, and one
    # with fewer is better told by its name than by a column count.
    say = (lambda message: None) if quiet else warn
    check_robot(conf, db, robot, say)
    n_dofs = robot["n_joints"] if n_dofs is None else n_dofs
    if db.n_dofs != n_dofs:
        raise InputError(f"database.path: database {str(conf.database.path)!r}: its TPs have "
                         f"{db.n_dofs} joint columns, this run's robot {robot['name']!r} has "
                         f"{n_dofs} joints")
    check_settings(conf, db, say)
    run_query_names(conf, db)
    return db


def check_robot(conf: CmpxConf, db: Database, robot: dict, say=None) -> None:
    """Whether ``db`` was learned on this run's robot.

    The name, the number of joints and the model fingerprint
    (:mod:`cmpx.sim.fingerprint`) are compared; the dynamics keys recorded
    with them (damping, friction, armature, gravcomp, time step) are not. A
    database that predates the record, or whose fingerprint is of another
    recipe, is one warning line (:func:`warn`) and what could be compared is.

    Parameters
    ----------
    conf : CmpxConf
        The run's config (``database.path``, for the messages).
    db : Database
        As loaded.
    robot : dict
        This run's :func:`cmpx.sim.fingerprint.robot_identity`.
    say : callable (str) -> None, optional
        Where a warning line goes; default :func:`warn`.

    Raises
    ------
    InputError
        One line naming ``robot``: another robot, or the same name with
        another number of joints or (same recipe) another model.
    """
    say = warn if say is None else say
    path = conf.database.path
    had = db.robot
    if had is None:
        _check_declared_robot(conf, robot, say)
        return
    same_recipe = had.get("fingerprint_version") == robot["fingerprint_version"]
    same_model = not same_recipe or had["fingerprint"] == robot["fingerprint"]
    if had["name"] == robot["name"] and had["n_joints"] == robot["n_joints"] and same_model:
        if not same_recipe:
            say(f"database.path={path}: its robot fingerprint is of version "
                 f"{had.get('fingerprint_version')!r}, this cmpx's of version "
                 f"{robot['fingerprint_version']}; only the robot's name and joints "
                 "were checked")
        return
    why = ("its kinematic or inertial model differs; learn the database again on this "
           "model" if had["name"] == robot["name"] else
           f"learn a database with robot={robot['name']}, or run with robot={had['name']}")
    raise InputError(
        f"robot: database.path={path} was learned on robot {had['name']!r} "
        f"({had['n_joints']} joints, model {had['fingerprint'][:12]}), this run's robot is "
        f"{robot['name']!r} ({robot['n_joints']} joints, model {robot['fingerprint'][:12]}); "
        f"{why}")


def _check_declared_robot(conf: CmpxConf, robot: dict, say) -> None:
    """A database without a robot record: checked by the name its seeding option
    declares (``database.learned_on``), else not at all (one line either way)."""
    path, declared = conf.database.path, conf.database.learned_on
    if declared is None:
        say(f"database.path={path}: written before databases recorded their robot; "
            "the robot could not be checked")
        return
    if declared != robot["name"]:
        raise InputError(
            f"robot: database.path={path} was learned on robot {declared!r} "
            f"(database.learned_on; the file predates the robot record), this run's robot "
            f"is {robot['name']!r}; run with that robot (its experiment= file), or learn a "
            f"database with robot={robot['name']}")
    say(f"database.path={path}: written before databases recorded their robot; checked by "
        f"name only (database.learned_on={declared})")


def check_settings(conf: CmpxConf, db: Database, say=None) -> None:
    """One warning line when ``db`` was learned with another controller or e_c.

    Not an error: seeding a run from a database learned at another threshold
    or with other gains is an experiment (how much does the seed help there?).
    The TPs are used as they are; the line says they were learned elsewhere.
    Databases that do not record them (``metadata`` without ``controller`` or
    ``e_c``) are not compared.
    """
    meta = db.metadata
    theirs, ours = [], []
    if "controller" in meta and meta["controller"] != conf.controller.name:
        theirs.append(f"controller {meta['controller']!r}")
        ours.append(f"controller {conf.controller.name!r}")
    if "e_c" in meta and meta["e_c"] != conf.learner.e_c:
        e_c = meta["e_c"]
        number = isinstance(e_c, (int, float)) and not isinstance(e_c, bool)
        theirs.append(f"e_c {e_c:g}" if number else f"e_c {e_c!r}")
        ours.append(f"e_c {conf.learner.e_c:g}")
    if theirs:
        (warn if say is None else say)(
            f"database.path={conf.database.path}: learned with {', '.join(theirs)}, this "
            f"run has {', '.join(ours)}; its TPs seed this run as they are")


def warn(message: str) -> None:
    """One warning line for the user.

    Through the ``cmpx`` logger once logging is configured (a run's console and
    its log file); on stderr where nothing configured it (a notebook, a script),
    so that the line shows there too.
    """
    if log.hasHandlers():
        log.warning(message)
    else:
        print(f"cmpx: warning: {message}", file=sys.stderr)


def run_query_names(conf: CmpxConf, db: Database | None = None) -> tuple[str, ...]:
    """The run's database query: the task's (:func:`cmpx.learner.task_query_names`),
    widened to the given database's when that has more components (a database
    learned at several masses, asked about one).

    Raises
    ------
    InputError
        The database's query does not cover the task's, e.g. a database of
        (x, y) learned at one mass asked about several.
    """
    from cmpx.learner import task_query_names  # MuJoCo: only once a run is set up

    task = task_query_names(conf)
    if db is None or (len(db) == 0 and db.query_names is None):
        return task
    have = db.query_names
    # the task's own position components (the peg-in-hole's x, y; reach's x, y, z)
    known = {*conf.task.position_names, "tool_mass", "duration"}
    if have is None or not set(task) <= set(have) or not set(have) <= known:
        shown = "unnamed" if have is None else f"({', '.join(have)})"
        raise InputError(f"database.path: {conf.database.path}: its queries are {shown}, "
                         f"the task's are ({', '.join(task)}); learn a database over the "
                         "task's parameters")
    return tuple(have)
