"""The range checks across sections and of list items, run on a whole typed config."""

from __future__ import annotations

import dataclasses
import functools
import typing
from typing import Any

from cmpx.config.schema import ENGINES, SECTIONS, CmpxConf, RobotConf, TaskConf
from cmpx.errors import ConfigError

#: The most steps one execution may have (both ends included): 30 s at 1 kHz,
#: 7.5 times the nominal 4 s movement (``task.durations`` and the nominal
#: t_approach + t_insert + t_hold are held to it). Every per-step buffer of an
#: epoch is a numpy array allocated for the epoch's steps up front (none grows
#: by appending), so its memory is its steps times the bytes per step:
#:
#: * per simulation of the batch, 0.46 KB per step at ``log.rate_hz`` 100:
#:   the batch's reference p, dp, ddp (9 x 8 B), the sensor noise (48 B), the
#:   pose errors (48 B), the contact force (8 B), the native loop's reference
#:   copies (48 B), e_p's norms (16 B), the 10 ms peak's sums (16 B), the log,
#:   (4 n + 15) x 8 B per logged step (34 B per step at a stride of 10), and the
#:   MCAP messages built per execution (0.17 KB, measured); 3.4 KB at 1000 Hz,
#:   the log and ``/tf`` at every step;
#: * per step of the run, 2.5 KB: the DMP's rollout of every hole and the
#:   instances' references (13 x 72 B each at one tool mass), the TP's
#:   kernels, activations and gain schedule on the phase (3 x 25 x 8 B).
#:
#: Measured (tracemalloc's peak over one epoch of ``cmpx learn``, 8 to 30 s):
#: 0.41 KB per simulation and 2.6 KB per step (not every buffer is alive at
#: the peak). At 30,001 steps: 13 holes 264 MB (RSS 367 MB); 13 holes x 3
#: tool masses 640 MB; 13 holes at 1000 Hz 1.43 GB; ``task.durations=[1e4]``,
#: 10^7 steps, would need ~79 GB for 13 holes.
MAX_EXECUTION_STEPS = 30_001


def validate(conf: CmpxConf) -> None:
    """Range checks no type can express.

    Parameters
    ----------
    conf : CmpxConf
        A config whose every value is typed (as :func:`to_conf` returns it).

    Raises
    ------
    ConfigError
        The first value out of range; its message starts with the full key.
    """
    if conf.seed < 0:  # numpy's generators take non-negative seeds only
        raise ConfigError("seed", f"must be >= 0, got {conf.seed}")
    if conf.nthread < 0:
        raise ConfigError("nthread", f"must be >= 0, got {conf.nthread}")
    if conf.engine not in ENGINES:
        raise ConfigError("engine", f"must be one of {', '.join(ENGINES)}, got {conf.engine!r}")
    _check_item_types(conf)
    for name in SECTIONS:
        section = getattr(conf, name)
        section.check(f"{name}.")
    _check_payload(conf.task, conf.robot)
    _check_steps(conf.task, conf.robot.timestep)
    conf.learner.check_sampling("learner.", conf.robot.timestep, conf.task.duration_list)


def _check_item_types(obj: Any, prefix: str = "") -> None:
    """Every list item of the type its field declares, e.g. ``task.tool_masses[0]``
    a number, not ``[1.0, 2.0]``.

    OmegaConf 2.3 merges a nested list into an optional list of scalars
    (``list[float] | None``) without validating its items (it does validate
    them in a list that is not optional, such as ``task.holes``), so
    ``task.tool_masses=[[1.0,2.0]]`` reaches the range checks, whose
    ``math.isfinite`` then fails with "must be real number, not list" and no
    key. Checked here, each item is named.
    """
    hints = _type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            _check_item_types(value, f"{key}.")
        elif isinstance(value, list):
            _check_items(key, value, _item_type(hints[f.name]))


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _item_type(hint: Any) -> Any:
    """The item type of a ``list[X]`` or ``list[X] | None`` hint; Any otherwise."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is list:
        return args[0]
    if len(args) == 1 and typing.get_origin(args[0]) is list:  # list[X] | None
        return typing.get_args(args[0])[0]
    return Any


def _check_items(key: str, values: list, item: Any) -> None:
    if item is Any:
        return
    for k, v in enumerate(values):
        if typing.get_origin(item) is list:
            if not isinstance(v, list):
                raise ConfigError(f"{key}[{k}]", f"must be a list, got {v!r}")
            _check_items(f"{key}[{k}]", v, typing.get_args(item)[0])
            continue
        # bool is an int to Python, not to the schema
        accepted = {float: (int, float), int: (int,)}.get(item, (item,))
        if isinstance(v, bool) and item is not bool or not isinstance(v, accepted):
            what = {float: "a number", int: "an integer"}.get(item, item.__name__)
            raise ConfigError(f"{key}[{k}]", f"must be {what}, got {v!r}")


def _check_payload(task: TaskConf, robot: RobotConf) -> None:
    """Every tool mass of the task's instances within the arm's rated payload."""
    keys = ([f"task.tool_masses[{k}]" for k in range(len(task.tool_masses))]
            if task.tool_masses is not None else ["task.tool_mass"])
    for key, mass in zip(keys, task.masses, strict=True):
        if mass > robot.rated_payload:
            raise ConfigError(key, f"{mass:g} kg is more than the {robot.name}'s rated payload, "
                                   f"robot.rated_payload={robot.rated_payload:g} kg")


def _check_steps(task: TaskConf, timestep: float) -> None:
    """Every instance's execution at most :data:`MAX_EXECUTION_STEPS` steps, so
    that an epoch's per-step buffers stay bounded (the arithmetic there)."""
    if task.durations is not None:
        keys = [f"task.durations[{k}]" for k in range(len(task.durations))]
        what = ["" for _ in keys]
    else:  # the nominal duration: name its longest phase, the one to shorten
        phases = task.phases
        keys = [f"task.{max(phases, key=phases.get)}"]
        what = [f" (the nominal {' + '.join(phases)})"]
    longest = (MAX_EXECUTION_STEPS - 1) * timestep
    for key, duration, note in zip(keys, task.duration_list, what, strict=True):
        steps = int(round(duration / timestep)) + 1  # cmpx.learner.steps_of
        if steps > MAX_EXECUTION_STEPS:
            raise ConfigError(key, f"a movement of {duration:g} s{note} is {steps} steps at "
                              f"robot.timestep {timestep:g} s; an execution has at most "
                              f"{MAX_EXECUTION_STEPS} ({longest:g} s), so that an epoch's "
                              "per-step buffers stay bounded")
