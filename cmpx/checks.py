"""The checks of a run's config that only the model or a file can make, before it starts.

What fails them is bad input, not a run-time failure.

The command line (:func:`cmpx.cli.preflight`) and the Python API
(:func:`cmpx.api.compose`) both call :func:`check_run`, after the config's own
range checks (:func:`cmpx.config.validate`).
"""

from __future__ import annotations

from cmpx.errors import InputError

#: The commands that learn or search TPs on the task's instances.
LEARNING_COMMANDS = ("learn", "loo", "expand", "rl")


def check_run(command: str, conf) -> None:
    """Raise :class:`InputError` (one line) for a config the model or a file rejects.

    Parameters
    ----------
    command : str
        The command about to run (``learn``, ``loo``, ``expand``, ``rl``,
        ``collide``, ...; ``render``'s own checks are its command's).
    conf : cmpx.config.CmpxConf
        Its validated config.

    Raises
    ------
    InputError
        ``cmpx collide`` of a task other than the peg-in-hole, or
        ``collide.hole`` out of range; ``engine=native`` where the native loop
        cannot be built; a selected instance of the task the arm cannot work
        at (the task's own check, :attr:`cmpx.task_model.TaskModel.unreachable`:
        for the peg-in-hole a hole out of reach); a duration of
        ``task.durations`` too short for the motors' torque limits
        (:mod:`cmpx.tasks.torque_demand`); ``rl.init=database`` without a
        database; a database ``loo``, ``expand`` (or ``rl`` from a database)
        would read that cannot be read, was learned on another robot, or whose
        queries do not cover the task's (:func:`cmpx.seeding.load_database`).
    """
    if command == "export-robot":  # before its run directory, ${export.dir}, is resolved
        from cmpx.sim.model_file.export import export_name

        export_name(conf.export, conf.robot)
    if command == "collide":
        from cmpx.tasks.peg_in_hole import PegInHoleConf

        if not isinstance(conf.task, PegInHoleConf):  # its obstacle stands on a hole's approach
            raise InputError(f"task.name: cmpx collide runs the peg-in-hole "
                             f"(task=peg_in_hole), got {conf.task.name}")
        n = len(conf.task.holes)
        if not 0 <= conf.collide.hole < n:
            raise InputError(f"collide.hole: index {conf.collide.hole} out of range for {n} "
                             f"holes (0..{n - 1})")
    if conf.engine == "native":
        from cmpx import native

        if native.load() is None:  # e.g. a cache directory others can write
            raise InputError(f"engine=native: the native loop is unavailable: "
                             f"{native.unavailable()}")
    if command not in LEARNING_COMMANDS:
        return
    _check_task(command, conf)
    if command == "rl" and conf.rl.init == "database" and conf.database.path is None:
        raise InputError("rl.init=database: no database given (database.path=<a database.npz>)")
    if conf.database.path is not None and (
            command in ("loo", "expand") or (command == "rl" and conf.rl.init == "database")):
        from cmpx.seeding import load_database

        load_database(conf, quiet=True)  # its warnings: in the run's log, once


def _check_task(command: str, conf) -> None:
    """The selected instances on the model, by the task's own check (e.g.
    reachable), and their movements within the motors' torque limits."""
    from cmpx.task_model import find_task

    task = find_task(conf.task)
    bad = task.unreachable(conf.robot, conf.task) if task.unreachable is not None else []
    if bad:
        k, reason = bad[0]
        more = f" (and {len(bad) - 1} more: {[b[0] for b in bad[1:]]})" if len(bad) > 1 else ""
        raise InputError(f"task.{conf.task.positions_key}[{k}] {reason}{more}")
    if conf.task.durations is not None:
        if command == "rl" and len(conf.task.durations) > 1:
            raise InputError(f"task.durations={conf.task.durations}: cmpx rl runs one duration; "
                             "give one, or null for the nominal")
        from cmpx.tasks.torque_demand import too_fast

        fast = too_fast(conf)  # inverse dynamics along each hole's path
        if fast is not None:
            raise InputError(fast)
