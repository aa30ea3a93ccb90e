"""The ``cmpx`` console script: ``cmpx <command> [hydra overrides]``.

Hydra has no sub-commands, so this dispatcher reads the command from argv[1]
and hands the rest to one Hydra app per command (``configs/<command>.yaml``).
Before Hydra runs, the config of every job is composed once and validated
(:func:`preflight`): bad input exits 2 with one line naming the problem and no
output directory is created. ``HYDRA_FULL_ERROR=1`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from cmpx.commands import COMMANDS, InputError

CONFIG_MODULE = "cmpx.configs"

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
    if not any(flag in rest for flag in _INFO_FLAGS):
        try:
            preflight(command, rest)
        except BadInput as exc:
            print(f"cmpx {command}: {exc}", file=sys.stderr)
            return 2
    return _run_hydra_app(command, rest)


class BadInput(Exception):
    """Bad input found before any run: exit 2 with this one-line message."""


def split_overrides(args: Sequence[str]) -> tuple[bool, list[str], str | None]:
    """(multirun?, overrides, config dir) from a command's argv, Hydra's flags removed."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--multirun", "-m", action="store_true")
    parser.add_argument("--run", "-r", action="store_true")
    parser.add_argument("--resolve", action="store_true")
    for long, short in _FLAGS_WITH_VALUE.items():
        names = [long] + ([short] if short else [])
        parser.add_argument(*names)
    parser.add_argument("overrides", nargs="*")
    try:
        ns, unknown = parser.parse_known_args(list(args))
    except SystemExit as exc:  # argparse exits on a flag missing its value
        raise BadInput(f"bad command line: {' '.join(args)}") from exc
    if unknown:
        raise BadInput(f"unknown flag '{unknown[0]}'")
    modes = [flag for flag, on in (("--run", ns.run), ("--multirun", ns.multirun),
                                   ("--cfg", ns.cfg is not None)) if on]
    if len(modes) > 1:
        raise BadInput(f"{' and '.join(modes)} cannot be combined (Hydra runs one mode at a time)")
    return ns.multirun, list(ns.overrides), ns.config_dir


def expand_sweeps(overrides: Sequence[str], multirun: bool) -> list[list[str]]:
    """The override lists to validate: without sweeps, the overrides as given;
    with sweeps (multirun), one list per value of each swept key with the other
    keys at their first value, so every value is composed once (linear, not the
    full product)."""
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


def preflight(command: str, args: Sequence[str]) -> None:
    """Compose and validate the config of every job of this command line."""
    from hydra import compose, initialize_config_module

    from cmpx.config import register, to_conf

    multirun, overrides, config_dir = split_overrides(args)
    if config_dir is not None:
        # Hydra adds --config-dir to its search path; the compose API takes it
        # as the equivalent override.
        path = Path(config_dir).resolve()
        if not path.is_dir():
            raise BadInput(f"--config-dir {config_dir}: not a directory")
        overrides = [*overrides, f"hydra.searchpath=[file://{path}]"]
    register()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3", job_name=command):
        for job in expand_sweeps(overrides, multirun):
            try:
                cfg = compose(command, overrides=job, return_hydra_config=True)
                check_inputs(command, to_conf(cfg))
            except Exception as exc:
                if os.environ.get("HYDRA_FULL_ERROR") == "1":
                    raise
                raise BadInput(_one_line(exc)) from exc


def check_inputs(command: str, conf) -> None:
    """What only the model or a file can tell, checked now so that it is bad
    input (exit 2) and not a run-time failure: the database the command will
    read, and that the arm can reach every selected hole."""
    if command == "collide":
        n = len(conf.task.holes)
        if not 0 <= conf.collide.hole < n:
            raise BadInput(f"collide.hole: index {conf.collide.hole} out of range for {n} "
                           f"holes (0..{n - 1})")
    if command not in ("learn", "loo", "expand"):
        return
    from cmpx.tasks.peg_in_hole import unreachable_holes

    bad = unreachable_holes(conf)
    if bad:
        k, reason = bad[0]
        more = f" (and {len(bad) - 1} more: {[b[0] for b in bad[1:]]})" if len(bad) > 1 else ""
        raise BadInput(f"task.holes[{k}] {reason}{more}")
    if command == "loo" and conf.database.path is not None:
        from cmpx.commands.protocols import load_database

        load_database(conf)


def _one_line(exc: BaseException) -> str:
    """Fold Hydra's and OmegaConf's multi-line messages into one line, keeping
    the innermost cause (the one that names the key) and the full key."""
    inner = exc
    while inner.__cause__ is not None:
        inner = inner.__cause__
    text = str(inner)
    key = getattr(inner, "full_key", None)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    # OmegaConf appends "full_key: ...", "object_type=..." lines; the key goes first.
    noise = ("full_key:", "object_type=", "reference_type=")
    lines = [ln for ln in lines if not ln.startswith(noise)]
    message = " ".join(lines) or type(inner).__name__
    # Hydra lists a group's options one per line and then its whole search path.
    message = message.split(" Config search path:")[0]
    if message.startswith("In '"):
        message = message.split(": ", 1)[-1]
    if key and key not in message:
        message = f"{key}: {message}"
    return message


def _run_hydra_app(command: str, rest: list[str]) -> int:
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

    from cmpx.config import register, to_conf

    register()
    spec = COMMANDS[command]

    def task(cfg: DictConfig) -> None:
        out_dir = Path(HydraConfig.get().runtime.output_dir)
        try:
            conf = to_conf(cfg)
            spec.run(conf, out_dir)
        except InputError as exc:
            _fail(command, exc, 2)
        except KeyboardInterrupt:
            # The writers' context managers have closed their files on the way out.
            _fail(command, f"interrupted; every finished epoch is kept in {out_dir}", 1)
        except Exception as exc:  # a run-time fault: exit 1, the reason on stderr
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            _fail(command, exc, 1)

    saved = sys.argv
    sys.argv = [f"cmpx {command}", *rest]
    # SIGTERM (a cluster's scheduler, `kill`) stops a run as Ctrl-C does: files
    # are flushed and closed on the way out instead of being cut off.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        hydra.main(version_base="1.3", config_path=f"pkg://{CONFIG_MODULE}", config_name=command)(
            task
        )()
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = saved
    return 0


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _fail(command: str, exc: BaseException | str, code: int) -> None:
    print(f"cmpx {command}: {exc}", file=sys.stderr)
    sys.exit(code)


if __name__ == "__main__":
    sys.exit(main())
