"""The ``cmpx`` console script: ``cmpx <command> [hydra overrides]``.

Hydra has no sub-commands, so this dispatcher reads the command from argv[1]
and hands the rest to one Hydra app per command (``configs/<command>.yaml``).
Before Hydra runs, the config of every job is composed once and validated
(:func:`preflight`): bad input, an output directory that cannot be written
included, exits 2 with one line naming the problem and no output directory is
created. ``HYDRA_FULL_ERROR=1`` shows tracebacks. Every run starts its log with
the versions of the libraries that decide its numbers
(:func:`cmpx.provenance.library_versions`).
"""

from __future__ import annotations

import argparse
import errno
import logging
import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from cmpx.blas import one_blas_thread
from cmpx.commands import COMMANDS, InputError
from cmpx.errors import one_line as _one_line
from cmpx.provenance import library_versions
from cmpx.registry import CONFIG_MODULE

# Hydra's own flags (hydra/_internal/utils.py get_args_parser), so that the
# overrides can be told apart from them; "-m" may sit first or last.
_FLAGS_WITH_VALUE = {
    "--cfg": "-c",
    "--package": "-p",
    "--config-path": "-cp",
    "--config-name": "-cn",
    "--config-dir": "-cd",
    "--experimental-rerun": None,
    "--shell-completion": "-sc",
}
_INFO_FLAGS = ("--help", "-h", "--hydra-help", "--version", "--info", "-i", "--shell-completion",
               "-sc")


def usage() -> str:
    """The text of ``cmpx --help``: the commands, one line each.

    Returns
    -------
    str
        Several lines, without a trailing newline.
    """
    width = max(len(name) for name in COMMANDS)
    lines = [
        "usage: cmpx <command> [hydra overrides] [-m] [--cfg job] [--help]",
        "",
        "Compliant movement primitives (Petrič et al.) learned in MuJoCo.",
        "",
        "commands:",
    ]
    lines += [f"  {name:<{width}}  {cmd.summary}" for name, cmd in COMMANDS.items()]
    lines += [
        "",
        "Every command is a Hydra app: key=value, group=option, -m for multirun,",
        "--cfg job to print the composed config, '<command> --help' for its options.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``cmpx`` command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The command and its Hydra overrides and flags (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 done, 1 a run-time fault, 2 bad input.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        valid = ", ".join(COMMANDS)
        print(f"cmpx: unknown command '{command}' (valid: {valid}); see cmpx --help",
              file=sys.stderr)
        return 2
    one_blas_thread()
    if command == "render":
        # Before anything imports mujoco (the config's validation does): MuJoCo
        # picks its OpenGL platform once, when first imported, and without a
        # MUJOCO_GL it picks GLFW, which needs a display.
        import cmpx.render  # noqa: F401
    if not any(flag in rest for flag in _INFO_FLAGS):
        try:
            rest = split_overrides(rest).hydra_argv()
            composed = preflight(command, rest)
        except BadInput as exc:
            print(f"cmpx {command}: {exc}", file=sys.stderr)
            return 2
        if composed is not None:
            return _run_composed(command, composed)
    return _run_hydra_app(command, rest)


class BadInput(Exception):
    """Bad input found before any run: exit 2 with this one-line message."""


class CommandLine(NamedTuple):
    """A command's argv with Hydra's flags told apart from the overrides."""

    multirun: bool
    overrides: list[str]
    config_dir: str | None
    cfg: str | None  # --cfg job|hydra|all: print the config, run nothing
    flags: list[str]  # every Hydra flag with its value, in the order given

    def hydra_argv(self) -> list[str]:
        """The flags first, then the overrides: Hydra's own parser takes the
        overrides only after its flags (``a=1 -m b=2`` would be an error there)."""
        return [*self.flags, *self.overrides]


def split_overrides(args: Sequence[str]) -> CommandLine:
    """Tell Hydra's flags apart from the overrides of a command's argv.

    Parameters
    ----------
    args : sequence of str
        The command line after the command's name.

    Returns
    -------
    CommandLine
        Multirun or not, the overrides, ``--config-dir`` and ``--cfg``.

    Raises
    ------
    BadInput
        An unknown flag, a flag missing its value, or two modes at once.
    """
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--multirun", "-m", action="store_true")
    parser.add_argument("--run", "-r", action="store_true")
    parser.add_argument("--resolve", action="store_true")
    for long, short in _FLAGS_WITH_VALUE.items():
        names = [long] + ([short] if short else [])
        parser.add_argument(*names)
    parser.add_argument("overrides", nargs="*")
    try:
        # intermixed: overrides may stand on both sides of -m (``a=1 -m b=0,1``)
        ns, unknown = parser.parse_known_intermixed_args(list(args))
    except SystemExit as exc:  # argparse exits on a flag missing its value
        raise BadInput(f"bad command line: {' '.join(args)}") from exc
    if unknown:
        raise BadInput(f"unknown flag '{unknown[0]}'")
    flags = [f for f, on in (("--multirun", ns.multirun), ("--run", ns.run),
                             ("--resolve", ns.resolve)) if on]
    for long in _FLAGS_WITH_VALUE:
        value = getattr(ns, long.lstrip("-").replace("-", "_"))
        if value is not None:
            flags += [long, value]
    modes = [flag for flag, on in (("--run", ns.run), ("--multirun", ns.multirun),
                                   ("--cfg", ns.cfg is not None)) if on]
    if len(modes) > 1:
        raise BadInput(f"{' and '.join(modes)} cannot be combined (Hydra runs one mode at a time)")
    return CommandLine(ns.multirun, list(ns.overrides), ns.config_dir, ns.cfg, flags)


def expand_sweeps(overrides: Sequence[str], multirun: bool) -> list[list[str]]:
    """The override lists to validate, one per job to compose.

    Without sweeps, the overrides as given; with sweeps (multirun), one list per
    value of each swept key with the other keys at their first value, so every
    value is composed once (linear in the values, not their product).

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides, e.g. ``["seed=0,1", "learner.e_c=5"]``.
    multirun : bool
        Whether ``-m`` was given; without it a sweep is left for Hydra to reject.

    Returns
    -------
    list of list of str
        The jobs' override lists, the first one with every key at its first value.

    Raises
    ------
    BadInput
        An override Hydra cannot parse.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception as exc:  # Hydra's parse error names the override
        raise BadInput(_one_line(exc)) from exc
    if not multirun or not any(o.is_sweep_override() for o in parsed):
        return [list(overrides)]
    from hydra.core.override_parser.types import ValueType

    choices: list[list[str]] = []
    for o in parsed:
        if not o.is_sweep_override():
            choices.append([o.input_line])
        elif o.is_discrete_sweep() and o.value_type != ValueType.GLOB_CHOICE_SWEEP:
            key = o.get_key_element()
            choices.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            choices.append([])  # group globs and intervals: left to Hydra and its sweeper
    first = [c[0] for c in choices if c]
    jobs = [first]
    for k, values in enumerate(choices):
        for value in values[1:]:
            job = [c[0] for c in choices[:k] if c] + [value] + [c[0] for c in choices[k + 1 :] if c]
            jobs.append(job)
    return jobs


class Composed(NamedTuple):
    """One run's config, composed and validated by :func:`preflight`."""

    cfg: Any  # DictConfig with its ``hydra`` node, as Hydra's run composes it
    conf: Any  # cmpx.config.CmpxConf of ``cfg``
    config_loader: Any  # the Hydra config loader that composed it


def preflight(command: str, args: Sequence[str]) -> Composed | None:
    """Compose and validate the config of every job of this command line.

    Parameters
    ----------
    command : str
        A key of :data:`cmpx.commands.COMMANDS`.
    args : sequence of str
        The command line after the command's name.

    Returns
    -------
    Composed or None
        For a single run given by overrides alone (no Hydra flag), its config
        composed as Hydra's run would compose it, so that :func:`_run_composed`
        runs it without composing again; None otherwise (multirun, ``--cfg``,
        ``--config-dir``, ...: Hydra's app handles those).

    Raises
    ------
    BadInput
        The first problem found, as one line: a key, a value, a file or the
        output directory.
    """
    from cmpx.config import to_conf
    from cmpx.config.hydra_compose import compose_hydra

    line = split_overrides(args)
    overrides = line.overrides
    if line.config_dir is not None:
        # Hydra adds --config-dir to its search path; the compose API takes it
        # as the equivalent override.
        path = Path(line.config_dir).resolve()
        if not path.is_dir():
            raise BadInput(f"--config-dir {line.config_dir}: not a directory")
        overrides = [*overrides, f"hydra.searchpath=[file://{path}]"]
    # Only overrides (or --run): one run, which Hydra would compose with
    # hydra.mode=RUN appended (hydra/_internal/utils.py _run_app).
    direct = all(a in ("--run", "-r") or not a.startswith(("-", "hydra.mode=")) for a in args)
    composed = None
    for k, job in enumerate(expand_sweeps(overrides, line.multirun)):
        try:
            if direct:
                job = [*job, "hydra.mode=RUN"]
            cfg, config_loader = compose_hydra(command, job)
            conf = to_conf(cfg)
            check_inputs(command, conf)
            if direct:
                composed = Composed(cfg, conf, config_loader)
            if k == 0 and line.cfg is None:  # --cfg prints and writes nothing
                key = "hydra.sweep.dir" if line.multirun else "hydra.run.dir"
                check_output_dir(key, str(cfg.hydra.sweep.dir if line.multirun
                                          else cfg.hydra.run.dir))
                if conf.resume and not line.multirun:
                    check_resume(command, cfg)
        except BadInput:
            raise
        except InputError as exc:  # the library's bad input: the same one line
            raise BadInput(str(exc)) from exc
        except Exception as exc:
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            raise BadInput(_one_line(exc)) from exc
    return composed


def check_resume(command: str, cfg) -> None:
    """Bad input unless ``resume=true`` names a run of this very config.

    Parameters
    ----------
    command : str
        The command about to run.
    cfg : omegaconf.DictConfig
        Its composed config, with the ``hydra`` node (``hydra.run.dir``).

    Raises
    ------
    BadInput
        The directory holds no run to resume, or its recorded config
        (``.hydra/config.yaml``) differs in a key that changes the numbers
        (all but :data:`cmpx.output.previous.RESUME_MAY_DIFFER`); the line
        names the keys.
    """
    from cmpx.output.previous import config_differences, no_run_to_resume

    directory = Path(str(cfg.hydra.run.dir))
    if command in ("learn", "loo", "expand"):
        missing = no_run_to_resume(directory)
    elif command == "rl":
        from cmpx.rl.runs import no_run_to_resume as no_rl_run

        missing = no_rl_run(directory)
    else:
        return  # resume means nothing to the other commands
    if missing is not None:
        raise BadInput(missing)
    differ = config_differences(cfg, directory)
    if isinstance(differ, str):
        raise BadInput(differ)
    if differ:
        from omegaconf import OmegaConf

        theirs = OmegaConf.load(directory / ".hydra" / "config.yaml")

        def shown(conf, key):
            value = OmegaConf.select(conf, key, default="<absent>")
            return value if not OmegaConf.is_config(value) else OmegaConf.to_container(value)

        first = differ[0]
        more = f" (and {len(differ) - 1} more: {', '.join(differ[1:])})" if len(differ) > 1 else ""
        raise BadInput(f"resume: {first}={shown(cfg, first)} but the run in {directory} has "
                       f"{first}={shown(theirs, first)}{more}; resume with the run's config, "
                       "or start a new run elsewhere")


def check_output_dir(key: str, directory: str) -> None:
    """Bad input, before any output, if the run directory cannot be made.

    The nearest existing folder on the way to ``directory`` (the directory
    itself if it exists) must be a folder this process can create entries in.
    That is tried by making and removing an empty temporary folder there:
    ``os.access`` answers yes for root on a read-only pseudo file system such as
    ``/proc``.

    Parameters
    ----------
    key : str
        The config key that sets the directory, for the message
        (``hydra.run.dir`` or ``hydra.sweep.dir``).
    directory : str
        The directory as composed, relative to the current directory or absolute.

    Raises
    ------
    BadInput
        The directory, or a part of its path, is a file; or the nearest
        existing folder cannot be written.
    """
    target = Path(directory).absolute()
    existing = target
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise BadInput(f"{key}={directory}: {existing} is a file, not a directory")
    made = "" if existing == target else "cannot be created, "
    try:
        probe = tempfile.mkdtemp(prefix=".cmpx-", dir=existing)
    except OSError as exc:
        # /proc answers ENOENT to a mkdir, which would only confuse here.
        why = "" if exc.errno == errno.ENOENT or not exc.strerror else f" ({exc.strerror})"
        raise BadInput(f"{key}={directory}: {made}{existing} is not writable{why}") from exc
    try:
        _write_probe(Path(probe) / "probe")
    except OSError as exc:
        full = exc.errno in (errno.ENOSPC, errno.EDQUOT)
        why = "the disk is full" if full else "is not writable"
        raise BadInput(f"{key}={directory}: {made}{existing}: {why} ({exc.strerror})") from exc
    finally:
        shutil.rmtree(probe, ignore_errors=True)


#: Bytes a run writes before its first epoch (Hydra's .hydra/ files and the
#: log's first lines: about 12 KB), tried before anything is made.
_PROBE_BYTES = 16 * 1024


def _write_probe(path: Path) -> None:
    """Write and sync :data:`_PROBE_BYTES` bytes to ``path`` (a full disk raises
    ENOSPC here, not in the middle of Hydra's config writing)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, b"\0" * _PROBE_BYTES)
        os.fsync(fd)
    finally:
        os.close(fd)


def check_inputs(command: str, conf) -> None:
    """What only the model or a file can tell, checked now so that it is bad
    input (exit 2) and not a run-time failure: ``render``'s run directory, hole
    and epoch (:func:`cmpx.commands.render.check`), the rest as the Python API
    checks it (:func:`cmpx.checks.check_run`).

    Raises
    ------
    cmpx.commands.InputError
        One line naming the key or file.
    """
    if command == "render":
        from cmpx.commands.render import check

        check(conf)  # the run directory, its hole and epoch
        return
    from cmpx.checks import check_run

    check_run(command, conf)


def _task(command: str, conf=None):
    """The task function of a command's Hydra app.

    Parameters
    ----------
    command : str
        A key of :data:`cmpx.commands.COMMANDS`.
    conf : cmpx.config.CmpxConf, optional
        The job's validated config, when :func:`preflight` has made it from the
        same composition; otherwise the task makes it from Hydra's config.
    """
    from hydra.core.hydra_config import HydraConfig

    from cmpx.config import to_conf

    spec = COMMANDS[command]

    def task(cfg) -> None:
        out_dir = Path(HydraConfig.get().runtime.output_dir)
        # A log file that cannot be written (a full disk) would print a traceback
        # per record; the fault that matters is reported once, below.
        logging.raiseExceptions = False
        # First line of every run's log: what its numbers depend on besides the config.
        versions = ", ".join(f"{name} {v or 'absent'}" for name, v in library_versions().items())
        logging.getLogger("cmpx").info("%s: library versions: %s", command, versions)
        try:
            spec.run(to_conf(cfg) if conf is None else conf, out_dir)
        except InputError as exc:
            _fail(command, exc, 2)
        except KeyboardInterrupt:
            # The writers' context managers have closed their files on the way out.
            _fail(command, f"interrupted; {spec.kept} {out_dir}", 1)
        except OSError as exc:
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            _fail(command, _write_fault(exc, spec.kept, out_dir), 1)
        except Exception as exc:  # a run-time fault: exit 1, the reason on stderr
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            _fail(command, exc, 1)

    return task


def _write_fault(exc: OSError, kept: str, out_dir: Path) -> str:
    """The one line for a file that could not be written: which, why, what is kept.

    Parameters
    ----------
    exc : OSError
        The error; its ``filename`` names the file where the writer knew it.
    kept : str
        What the command keeps of an unfinished run (:attr:`Command.kept`).
    out_dir : Path
        The run directory.
    """
    where = f" writing {exc.filename}" if exc.filename else ""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"the disk is full{where} ({exc.strerror}); {kept} {out_dir}"
    return f"{exc.strerror or exc}{where}; {kept} {out_dir}"


def _run_composed(command: str, composed: Composed) -> int:
    """Run one job from the config :func:`preflight` composed, as Hydra's run does.

    The steps of ``hydra._internal.hydra.Hydra.run`` (Hydra's logging, the
    callbacks, ``hydra.core.utils.run_job``: the run directory, ``.hydra/``,
    the job's log) on that config, instead of composing it twice more (Hydra's
    app composes once to find the mode and once to run): about 1 s less of
    every ``cmpx`` start.

    Parameters
    ----------
    command : str
        A key of :data:`cmpx.commands.COMMANDS`.
    composed : Composed
        The single run's config from :func:`preflight`.

    Returns
    -------
    int
        The exit code: 0, or that of :func:`_fail`.
    """
    from hydra._internal.callbacks import Callbacks
    from hydra.core.utils import configure_log, run_job
    from hydra.types import HydraContext

    cfg = composed.cfg
    configure_log(cfg.hydra.hydra_logging, cfg.hydra.verbose)
    callbacks = Callbacks(cfg)
    callbacks.on_run_start(config=cfg, config_name=command)
    signal.signal(signal.SIGTERM, _raise_interrupt)  # as in _run_hydra_app
    try:
        ret = run_job(hydra_context=HydraContext(config_loader=composed.config_loader,
                                                 callbacks=callbacks),
                      task_function=_task(command, composed.conf), config=cfg,
                      job_dir_key="hydra.run.dir", job_subdir_key=None)
        callbacks.on_run_end(config=cfg, config_name=command, job_return=ret)
        _ = ret.return_value  # raises what the task raised (HYDRA_FULL_ERROR=1)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    except OSError as exc:  # Hydra's own files (.hydra/, the log) could not be written
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        _fail_line(command, _write_fault(exc, "nothing is kept in", Path(str(cfg.hydra.run.dir))))
        return 1
    return 0


def _run_hydra_app(command: str, rest: list[str]) -> int:
    """Run the command's Hydra app on its argv (multirun, --cfg, --help, ...).

    Parameters
    ----------
    command : str
        A key of :data:`cmpx.commands.COMMANDS`.
    rest : list of str
        Its overrides and Hydra flags.

    Returns
    -------
    int
        The exit code (Hydra's own, or that of :func:`_fail`).
    """
    import hydra

    from cmpx.config import register

    register()
    saved = sys.argv
    sys.argv = [f"cmpx {command}", *rest]
    # SIGTERM (a cluster's scheduler, `kill`) stops a run as Ctrl-C does: files
    # are flushed and closed on the way out instead of being cut off.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        hydra.main(version_base="1.3", config_path=f"pkg://{CONFIG_MODULE}", config_name=command)(
            _task(command)
        )()
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = saved
    return 0


def _raise_interrupt(signum, frame) -> None:
    """SIGTERM handler: stop the run the way Ctrl-C does."""
    raise KeyboardInterrupt


def _fail(command: str, exc: BaseException | str, code: int) -> None:
    """Print ``cmpx <command>: <reason>`` on stderr and exit with ``code``."""
    _fail_line(command, exc)
    sys.exit(code)


def _fail_line(command: str, exc: BaseException | str) -> None:
    print(f"cmpx {command}: {exc}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
